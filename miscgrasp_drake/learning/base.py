"""The interface every grasp network implements, and small shared building blocks.

Volumes are ``(B, C, N, N, N)`` with axes ``[i, j, k] = [x, y, z]`` of the workspace frame.
Point coordinates are continuous voxel coordinates of the full-resolution grid with voxel
centres at integers (``Workspace.world_to_voxel`` of ``geometry.types``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from miscgrasp_drake.learning.config import NetConfig


def gather_at_voxels(volume: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Values of ``volume`` (B, C, N, N, N) at the nearest voxels of ``points`` (B, M, 3).

    Returns (B, M, C). Points outside the grid are clamped to its border.
    """
    B, C, nx, ny, nz = volume.shape
    idx = torch.round(points).long()
    i = idx[..., 0].clamp(0, nx - 1)
    j = idx[..., 1].clamp(0, ny - 1)
    k = idx[..., 2].clamp(0, nz - 1)
    flat = (i * ny + j) * nz + k  # (B, M)
    v = volume.reshape(B, C, -1)
    out = torch.gather(v, 2, flat.unsqueeze(1).expand(B, C, flat.shape[1]))
    return out.transpose(1, 2)


def conv3d_at_voxels(volume: torch.Tensor, conv: nn.Conv3d, points: torch.Tensor
                     ) -> torch.Tensor:
    """``conv(volume)`` evaluated only at the nearest voxels of ``points`` (B, M, 3).

    Returns (B, M, C_out), equal to ``gather_at_voxels(conv(volume), points)`` for a stride-1
    ``conv`` with zero padding ``k // 2`` (the heads of every dense network here): each
    point's k³ neighbourhood is gathered and multiplied by the flattened kernel. Training
    needs the heads at a few hundred labelled voxels, not at all N³ of them, and at 40³ the
    full-resolution heads are most of a step's arithmetic.
    """
    B, C, nx, ny, nz = volume.shape
    k = conv.kernel_size[0]
    r = k // 2
    idx = torch.round(points).long()
    i = idx[..., 0].clamp(0, nx - 1)
    j = idx[..., 1].clamp(0, ny - 1)
    kk = idx[..., 2].clamp(0, nz - 1)
    padded = F.pad(volume, (r, r, r, r, r, r))
    py, pz = ny + 2 * r, nz + 2 * r
    off = torch.arange(k, device=volume.device)
    # Flat indices of the k³ taps in (x, y, z) order, matching the weight's (kx, ky, kz).
    taps = ((off[:, None, None] * py + off[None, :, None]) * pz + off[None, None, :]).reshape(-1)
    base = (i * py + j) * pz + kk  # index of the patch's corner in the padded volume
    flat = (base[..., None] + taps).reshape(B, -1)  # (B, M·k³)
    patches = torch.gather(padded.reshape(B, C, -1), 2,
                           flat[:, None, :].expand(B, C, flat.shape[1]))
    patches = patches.reshape(B, C, -1, k ** 3).permute(0, 2, 1, 3).reshape(B, -1, C * k ** 3)
    out = patches @ conv.weight.reshape(conv.out_channels, -1).T
    return out + conv.bias if conv.bias is not None else out


def sample_trilinear(volume: torch.Tensor, points: torch.Tensor, resolution: int) -> torch.Tensor:
    """Trilinear interpolation of ``volume`` (B, C, n, n, n) at ``points`` (B, M, 3).

    ``points`` are voxel coordinates of the *full-resolution* grid (``resolution`` per side),
    so every pyramid level is sampled at the same physical position: with
    ``align_corners=False`` the normalised coordinate of a physical point does not depend on
    the level's own size. Returns (B, M, C).
    """
    g = (points + 0.5) / resolution * 2.0 - 1.0
    # grid_sample's last grid dimension is ordered (W, H, D) = (k, j, i) = (z, y, x).
    g = g.flip(-1)[:, :, None, None, :]  # (B, M, 1, 1, 3)
    out = F.grid_sample(volume, g.to(volume.dtype), mode="bilinear", padding_mode="border",
                        align_corners=False)
    return out[:, :, :, 0, 0].transpose(1, 2)


class GraspNetwork(nn.Module):
    """Base class: a dense per-voxel grasp predictor built from a :class:`NetConfig`.

    ``forward(tsdf)`` takes the network input (already mapped by ``to_network_input``) of shape
    (B, 1, N, N, N) and returns a dict with ``quality`` logits (B, 1, N, N, N), ``rotation``
    unit quaternions xyzw (B, 4, N, N, N), ``width`` in voxels (B, 1, N, N, N) and
    ``features``, a list of feature volumes (finest first) for the contrastive module.
    """

    #: channels of the ``features`` volumes, finest first (set by subclasses).
    feature_channels: list[int]
    #: ``forward_at`` runs the heads only at the query voxels when the network has a
    #: ``trunk`` (same values as the dense pass; False keeps the dense pass, for comparison).
    sparse_heads: bool = True

    def __init__(self, config: NetConfig):
        super().__init__()
        self.config = config

    def forward_at(
        self,
        tsdf: torch.Tensor,
        points: torch.Tensor,
        occupancy_points: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor | list[torch.Tensor]]:
        """Predictions at grasp points (B, M, 3), as used for training.

        Returns ``quality`` (B, M) logits, ``rotation`` (B, M, 4), ``width`` (B, M) voxels and
        ``features``. Dense networks read the nearest voxel (VGN's rounding of grasp
        positions to voxel indices); implicit ones (GIGA) query the exact points.
        """
        if self.sparse_heads and hasattr(self, "trunk"):  # heads at the points only
            x, features = self.trunk(tsdf)
            out = self.heads_at(x, points)
            return {"quality": out["quality"][..., 0],
                    "rotation": F.normalize(out["rotation"], dim=-1, eps=1e-6),
                    "width": out["width"][..., 0], "features": features}
        out = self.forward(tsdf)
        return {
            "quality": gather_at_voxels(out["quality"], points)[..., 0],
            "rotation": gather_at_voxels(out["rotation"], points),
            "width": gather_at_voxels(out["width"], points)[..., 0],
            "features": out["features"],
        }


def _takes_onednn(x: torch.Tensor) -> bool:
    """Whether ``conv3d_one_volume`` sends a k³ conv of ``x`` to oneDNN: one CPU float32
    volume, no gradients, not traced for a compiler (``torch.export`` for ``runtimes``'
    OpenVINO, ``torch.compile``: they know ``conv3d``, not PyTorch's oneDNN op)."""
    return (x.shape[0] == 1 and x.device.type == "cpu" and x.dtype == torch.float32
            and not torch.is_grad_enabled() and not torch.compiler.is_compiling())


def conv3d_one_volume(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None,
                      stride: int | tuple[int, ...] = 1, padding: int | tuple[int, ...] = 0
                      ) -> torch.Tensor:
    """``F.conv3d`` (zero padding), with oneDNN's convolution for one CPU volume without
    gradients.

    PyTorch sends a batch of one small volume (``N·C·D·H ≤ 20480``, e.g. 128 channels at 10³)
    and some strided ones to its unfold-and-GEMM ``slow_conv3d``; oneDNN computes the same
    convolution up to 2–3× faster there, and detection runs one volume at a time. Training
    batches already take oneDNN; 1×1 kernels keep PyTorch's choice (its own kernel is the
    faster one for them on one thread).
    """
    def three(v: int | tuple[int, ...]) -> tuple[int, ...]:
        return (v,) * 3 if isinstance(v, int) else tuple(v)

    if _takes_onednn(x) and tuple(weight.shape[2:]) != (1, 1, 1):
        return torch.mkldnn_convolution(x.contiguous(), weight, bias, three(padding),
                                        three(stride), (1, 1, 1), 1)
    if _cpu_bf16_weight_grad_is_wrong(x, weight):
        with torch.autocast("cpu", enabled=False):
            return F.conv3d(x.float(), weight.float(), None if bias is None else bias.float(),
                            stride=stride, padding=padding)
    return F.conv3d(x, weight, bias, stride=stride, padding=padding)


def _cpu_bf16_weight_grad_is_wrong(x: torch.Tensor, weight: torch.Tensor) -> bool:
    """Whether PyTorch's CPU bfloat16 ``conv3d`` would return a wrong weight gradient.

    Measured on PyTorch 2.13 (oneDNN, AVX512_BF16): where the input's depth D lies strictly
    between 1 and the kernel's depth (D = 2 for a 3³ kernel, 2–4 for 5³), the weight gradient
    reads memory it never wrote, a different wrong value each call (now and then inf or NaN,
    which ends a training run; ``tests/test_learning_networks.py`` holds the measurement).
    Such layers see a handful of voxels, so they run in float32 for the cost of nothing.
    """
    if x.device.type != "cpu" or not torch.is_grad_enabled() or not 1 < x.shape[2] < weight.shape[2]:
        return False
    return x.dtype == torch.bfloat16 or (torch.is_autocast_enabled("cpu")
                                         and torch.get_autocast_dtype("cpu") == torch.bfloat16)


class Conv3d(nn.Conv3d):
    """``nn.Conv3d`` (the same parameters and state dict) through :func:`conv3d_one_volume`:
    zero padding, no groups or dilation."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return conv3d_one_volume(x, self.weight, self.bias, self.stride, self.padding)


def conv3d(cin: int, cout: int, k: int = 3, stride: int = 1) -> nn.Conv3d:
    """A k³ conv with ``k // 2`` zero padding (``Conv3d``)."""
    return Conv3d(cin, cout, k, stride=stride, padding=k // 2)


def norm(channels: int, groups: int) -> nn.GroupNorm:
    """GroupNorm (batches hold only four scenes, too few for BatchNorm statistics)."""
    return nn.GroupNorm(min(groups, channels), channels)


class ConvNormAct(nn.Sequential):
    def __init__(self, cin: int, cout: int, k: int = 3, stride: int = 1, groups: int = 8):
        super().__init__(conv3d(cin, cout, k, stride), norm(cout, groups), nn.ReLU(inplace=True))


class ResidualStage(nn.Module):
    """One FPN stage: a strided conv (2 halves the resolution), then a residual block of two
    3×3 convs."""

    def __init__(self, cin: int, cout: int, groups: int, stride: int = 2):
        super().__init__()
        self.down = ConvNormAct(cin, cout, 3, stride=stride, groups=groups)
        self.conv1 = ConvNormAct(cout, cout, 3, groups=groups)
        self.conv2 = nn.Sequential(conv3d(cout, cout, 3), norm(cout, groups))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.down(x)
        return F.relu(x + self.conv2(self.conv1(x)))


class GraspHeads(nn.Module):
    """Per-voxel heads: conv(→hidden) + ReLU + conv for quality (1), rotation (4), width (1)."""

    def __init__(self, cin: int, hidden: int):
        super().__init__()

        def head(cout: int) -> nn.Sequential:
            return nn.Sequential(conv3d(cin, hidden, 3), nn.ReLU(inplace=True),
                                 nn.Conv3d(hidden, cout, 1))

        self.quality = head(1)
        self.rotation = head(4)
        self.width = head(1)
        self.active_fraction: dict[str, torch.Tensor] = {}

    #: Detection (one CPU volume, no gradients) runs the three heads' first convs as one conv
    #: of their stacked kernels: oneDNN gives each output channel the same bits either way,
    #: and one wide conv is ≈ 30 % faster at 40³ than three narrow ones. False keeps three.
    stack_first_convs: bool = True

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        if self.stack_first_convs and _takes_onednn(x):
            firsts = [getattr(self, name)[0] for name in ("quality", "rotation", "width")]
            hidden = torch.relu_(conv3d_one_volume(
                x, torch.cat([c.weight for c in firsts]), torch.cat([c.bias for c in firsts]),
                padding=firsts[0].padding))
            q, r, w = (getattr(self, name)[2](part.contiguous()) for name, part in zip(
                ("quality", "rotation", "width"), hidden.split(firsts[0].out_channels, dim=1),
                strict=True))
        else:
            q, r, w = self.quality(x), self.rotation(x), self.width(x)
        return {"quality": q, "rotation": F.normalize(r, dim=1, eps=1e-6), "width": w}

    def at_voxels(self, x: torch.Tensor, points: torch.Tensor) -> dict[str, torch.Tensor]:
        """The heads at the nearest voxels of ``points`` (B, M, 3): (B, M, C) each, the
        rotation not yet normalised."""
        out = {}
        for name in ("quality", "rotation", "width"):
            conv, act, last = getattr(self, name)
            h = act(conv3d_at_voxels(x, conv, points))
            # The share of hidden units a query activates: a head whose ReLU layer died
            # (≈ 0) predicts a constant and never recovers (training logs it).
            self.active_fraction[name] = (h > 0).float().mean().detach()
            out[name] = h @ last.weight.reshape(last.out_channels, -1).T + last.bias
        return out
