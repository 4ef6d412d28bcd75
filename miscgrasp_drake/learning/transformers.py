"""MISCGrasp's Insight Transformer (IT) and Empower Transformer (ET), paper §III-C."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from miscgrasp_drake.learning.base import ConvNormAct, conv3d, norm


class InsightTransformer(nn.Module):
    """IT(Q, K=V): a high-level volume Q queries a finer, low-level volume K = V.

    ``A_c = MLP(AvgPool(K))`` is a channel attention (sigmoid gate) that modulates a smoothing
    conv of Q; V, brought to Q's resolution by stride-2 convs, is added; a refine conv follows:
    ``X_I = F_refine(Conv(A_c ⊙ Conv(Q)) + Conv_stride(V))``.

    Args:
        channels: channels of Q and of the output.
        low_channels: channels of K = V.
        scale: resolution ratio K / Q (a power of two).
        groups: GroupNorm groups.
    """

    def __init__(self, channels: int, low_channels: int, scale: int, groups: int = 8):
        super().__init__()
        steps = int(round(math.log2(scale)))
        if 2**steps != scale or steps < 1:
            raise ValueError(f"IT scale must be a power of two ≥ 2, got {scale}")
        self.mlp = nn.Sequential(
            nn.Conv3d(low_channels, channels, 1), norm(channels, groups), nn.ReLU(inplace=True),
            nn.Conv3d(channels, channels, 1),
        )
        self.smooth = conv3d(channels, channels, 3)
        self.modulated = conv3d(channels, channels, 3)
        layers: list[nn.Module] = []
        cin = low_channels
        for _ in range(steps):
            layers.append(ConvNormAct(cin, channels, 3, stride=2, groups=groups))
            cin = channels
        self.down = nn.Sequential(*layers)
        self.refine = ConvNormAct(channels, channels, 3, groups=groups)

    def forward(self, q: torch.Tensor, kv: torch.Tensor) -> torch.Tensor:
        return self.combine(q, F.adaptive_avg_pool3d(kv, 1), self.down[0][0](kv))

    def combine(self, q: torch.Tensor, kv_mean: torch.Tensor, kv_conv: torch.Tensor
                ) -> torch.Tensor:
        """The output from the two things IT reads of K = V: its spatial mean (B, C_low, 1,
        1, 1) and its first stride-2 conv before that conv's norm. ``forward`` computes both
        from V; ``MISCGraspNet`` computes them without building V where V is a lateral conv
        plus an upsampled coarser level."""
        a_c = torch.sigmoid(self.mlp(kv_mean))  # (B, C, 1, 1, 1)
        _, first_norm, first_act = self.down[0]
        v = self.down[1:](first_act(first_norm(kv_conv)))
        return self.refine(self.modulated(a_c * self.smooth(q)) + v)


class EmpowerTransformer(nn.Module):
    """ET: constrained self-attention on the highest level with a Mixture of Softmax (MoS).

    Q and K come from one shared 1×1 conv (``shared_qk``; the ablation uses two), V from its
    own. The channels are split into 𝒩 parts; ``π = softmax(W · mean(Q))`` weighs the 𝒩
    softmax attention maps (temperature √d with d the channels per part); the mixed map
    attends V, then ``X_E = Conv(A_s V) + X``.
    """

    def __init__(self, channels: int, mixtures: int = 2, shared_qk: bool = True,
                 dropout: float = 0.1, groups: int = 8):
        super().__init__()
        if channels % mixtures:
            raise ValueError("ET channels must be divisible by the number of mixtures")
        self.mixtures = mixtures
        self.shared_qk = shared_qk
        self.query = nn.Conv3d(channels, channels, 1)
        # With shared_qk there is no separate key module at all (one set of parameters).
        self.key = None if shared_qk else nn.Conv3d(channels, channels, 1)
        self.value = nn.Conv3d(channels, channels, 1)
        self.mix = nn.Linear(channels, mixtures, bias=False)  # W ∈ R^{𝒩×d_q}
        self.attn_drop = nn.Dropout(dropout)
        self.out = nn.Sequential(nn.Conv3d(channels, channels, 1), norm(channels, groups))

    @property
    def key_proj(self) -> nn.Conv3d:
        return self.query if self.key is None else self.key

    def mixture_coefficients(self, q: torch.Tensor) -> torch.Tensor:
        """π (B, 𝒩) from the queries (B, C, L): softmax of W · spatial mean."""
        return torch.softmax(self.mix(q.mean(dim=-1)), dim=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, C = x.shape[:2]
        q = self.query(x).flatten(2)  # (B, C, L)
        k = q if self.key is None else self.key(x).flatten(2)
        v = self.value(x).flatten(2)
        pi = self.mixture_coefficients(q)
        d = C // self.mixtures
        qh = q.reshape(B, self.mixtures, d, -1)
        kh = k.reshape(B, self.mixtures, d, -1)
        logits = torch.einsum("bndl,bndm->bnlm", qh, kh) / math.sqrt(d)
        attn = (pi[:, :, None, None] * logits.softmax(dim=-1)).sum(dim=1)  # (B, L, L)
        attn = self.attn_drop(attn)
        y = torch.bmm(v, attn.transpose(1, 2))  # y[:, :, l] = Σ_m A[l, m] v[:, :, m]
        return x + self.out(y.reshape_as(x))
