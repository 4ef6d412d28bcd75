"""Contrastive feature enhancement (paper §III-D) and its ablations.

Embeddings of positive grasps, trilinearly interpolated from all FPN levels (32 + 64 + 128 =
224 channels) and projected by a 3-layer MLP to 128-D, meet a FIFO memory bank of past
positives; the bank is updated after each step with the step's positive embeddings (detached,
L2-normalised). The modes:

* ``nnclr`` (the default of the MISCGrasp entries): the bank as NNCLR, which the paper cites
  for it, uses it. The nearest neighbour ``NN(z_i)`` is the positive key of ``z_i`` in an
  InfoNCE loss whose other keys are the embeddings of every other grasp of the batch
  (positives and negatives): ``L = −mean_i log softmax_k(NN(z_i) · z_k / τ)[i]``. The other
  keys keep the embeddings apart, so the loss cannot be met by mapping every positive to one
  direction.
* ``nn`` (the paper's written form, kept as its named ablation): ``L = −mean cos(z, NN(z))``.
  With no negatives and no predictor it has a trivial minimum (every positive on one
  direction; ``embedding_spread`` → 0), which training warns about.
* ``infonce`` ("w/ negative samples"): InfoNCE with NN(z) as the positive key and the
  embeddings of the step's negative grasps as negatives.
* ``intra-scene`` ("w/ intra-scene similarity"): no bank; the nearest other positive of the
  same scene is the target.
* ``contrast_levels="top"`` ("w/o multi-scale features"): embeddings from the top level only.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from miscgrasp_drake.learning.base import sample_trilinear
from miscgrasp_drake.learning.config import NetConfig


class NNMemoryBank(nn.Module):
    """A FIFO bank of L2-normalised embeddings with exact cosine nearest-neighbour lookup.

    Starts from random unit vectors (as NNCLR), so lookups are defined from the first step;
    ``filled`` counts how many real embeddings have been written. Each entry keeps the id of
    the scene it came from (−1 for the random start), so a lookup can skip the query's own
    scene: with a few hundred training scenes the bank still holds each scene's earlier
    positives when it comes round again, and an embedding's nearest neighbour is then its
    own earlier copy (the loss reaches −1 within ≈ 20 steps and teaches nothing). Skipping
    the own scene gives any data size the paper's regime, where 5,000 scenes turn the bank
    over long before a scene returns.
    """

    def __init__(self, size: int, dim: int, seed: int = 0):
        super().__init__()
        g = torch.Generator().manual_seed(seed)
        self.register_buffer("bank", F.normalize(torch.randn(size, dim, generator=g), dim=1))
        self.register_buffer("ptr", torch.zeros((), dtype=torch.long))
        self.register_buffer("filled", torch.zeros((), dtype=torch.long))
        self.register_buffer("scene", torch.full((size,), -1, dtype=torch.long))

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # Banks saved before entries carried scene ids load with "unknown" (−1) ids.
        state_dict.setdefault(prefix + "scene", torch.full_like(self.scene, -1))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    @property
    def size(self) -> int:
        return self.bank.shape[0]

    @torch.no_grad()
    def update(self, z: torch.Tensor, scene: torch.Tensor | None = None) -> None:
        """Write ``z`` (M, D), from scenes ``scene`` (M,), over the oldest entries."""
        z = F.normalize(z.detach().to(self.bank.dtype), dim=1)
        scene = (torch.full((z.shape[0],), -1, dtype=torch.long, device=z.device)
                 if scene is None else scene.to(self.scene.device, torch.long))
        if z.shape[0] >= self.size:
            z, scene = z[-self.size:], scene[-self.size:]
        m = z.shape[0]
        idx = (self.ptr + torch.arange(m, device=self.bank.device)) % self.size
        self.bank[idx] = z
        self.scene[idx] = scene
        self.ptr.copy_((self.ptr + m) % self.size)
        self.filled.copy_(torch.clamp(self.filled + m, max=self.size))

    @torch.no_grad()
    def nearest(self, z: torch.Tensor, scene: torch.Tensor | None = None) -> torch.Tensor:
        """The bank entry most cosine-similar to each row of ``z`` (M, D).

        With ``scene`` (M,) given, entries of the row's own scene are skipped.
        """
        sim = F.normalize(z.detach().to(self.bank.dtype), dim=1) @ self.bank.T
        if scene is not None:
            same = scene.to(self.scene.device, torch.long)[:, None] == self.scene[None, :]
            sim = sim.masked_fill(same, -2.0)
        return self.bank[sim.argmax(dim=1)]


class ProjectionHead(nn.Sequential):
    """Three-layer MLP (hidden and output ``dim``); LayerNorm tolerates a single positive."""

    def __init__(self, cin: int, dim: int):
        super().__init__(
            nn.Linear(cin, dim), nn.LayerNorm(dim), nn.ReLU(inplace=True),
            nn.Linear(dim, dim), nn.LayerNorm(dim), nn.ReLU(inplace=True),
            nn.Linear(dim, dim),
        )


class ContrastiveModule(nn.Module):
    """Projection head, memory bank and loss for one :class:`NetConfig` contrast mode.

    Args:
        config: the network config (``contrast``, ``contrast_levels``, ``embed_dim`` ...).
        feature_channels: channels of the network's ``features`` list, finest first.
    """

    def __init__(self, config: NetConfig, feature_channels: list[int], seed: int = 0,
                 other_scenes_only: bool = False):
        super().__init__()
        #: neighbours come only from other scenes (see ``NNMemoryBank``); False = the paper
        self.other_scenes_only = other_scenes_only
        if config.contrast == "none":
            raise ValueError("ContrastiveModule built for a config without contrast")
        self.mode = config.contrast
        self.levels = list(range(len(feature_channels)))
        if config.contrast_levels == "top":
            self.levels = self.levels[-1:]
        self.resolution = config.resolution
        self.temperature = config.infonce_temperature
        cin = sum(feature_channels[i] for i in self.levels)
        self.head = ProjectionHead(cin, config.embed_dim)
        self.bank = (NNMemoryBank(config.bank_size, config.embed_dim, seed)
                     if self.mode in ("nnclr", "nn", "infonce") else None)

    def embed(self, features: list[torch.Tensor], points: torch.Tensor,
              input_size: int | None = None) -> torch.Tensor:
        """Projected embeddings (B, M, D) at points (B, M, 3) in voxels of the input grid,
        ``input_size`` per side (the network's resolution unless a crop is given)."""
        size = self.resolution if input_size is None else input_size
        x = torch.cat([sample_trilinear(features[i], points, size)
                       for i in self.levels], dim=-1)
        return self.head(x.float())

    def loss(self, features: list[torch.Tensor], points: torch.Tensor, labels: torch.Tensor,
             valid: torch.Tensor | None = None, scene: torch.Tensor | None = None,
             input_size: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The contrastive loss and the positive embeddings to enqueue after the step.

        Args:
            features: the network's feature volumes.
            points: grasp positions (B, M, 3), voxel coordinates.
            labels: (B, M), 1 for positive grasps.
            valid: optional (B, M) mask of real (not padding) grasps.
            scene: optional (B,) scene ids; with ``other_scenes_only`` the bank lookup skips
                entries of the same scene.
            input_size: voxels per side of the network input (a training crop).
        """
        mask_valid = torch.ones_like(labels, dtype=torch.bool) if valid is None else valid.bool()
        pos = (labels > 0.5) & mask_valid
        z_all = self.embed(features, points, input_size)  # (B, M, D)
        z = z_all[pos]
        z_scene = (scene[:, None].expand_as(pos)[pos] if scene is not None
                   and self.other_scenes_only else None)
        self.last_scene = None if scene is None else scene[:, None].expand_as(pos)[pos]
        zero = z_all.sum() * 0.0  # keeps the graph (and DDP) happy when there are no positives
        if z.shape[0] == 0:
            return zero, z.detach()
        if self.mode == "nnclr":
            # Keys: the batch's positives first (row i's own key is column i), then its
            # negatives; the bank supplies the query side (NNCLR's NN(z_i) · z_k).
            keys = F.normalize(torch.cat([z, z_all[~pos & mask_valid]]), dim=1)
            target = self.bank.nearest(z, z_scene)
            logits = target @ keys.T / self.temperature
            loss = F.cross_entropy(logits, torch.arange(len(z), device=z.device))
        elif self.mode == "nn":
            target = self.bank.nearest(z, z_scene)
            loss = -F.cosine_similarity(z, target, dim=1).mean()
        elif self.mode == "infonce":
            neg = F.normalize(z_all[~pos & mask_valid], dim=1)
            zn = F.normalize(z, dim=1)
            target = self.bank.nearest(z, z_scene)
            logits = torch.cat([(zn * target).sum(1, keepdim=True), zn @ neg.T], dim=1)
            logits = logits / self.temperature
            loss = F.cross_entropy(logits, torch.zeros(len(z), dtype=torch.long,
                                                       device=z.device))
        else:  # intra-scene: nearest other positive of the same scene
            losses = []
            for b in range(z_all.shape[0]):
                zb = F.normalize(z_all[b][pos[b]], dim=1)
                if zb.shape[0] < 2:
                    continue
                sim = zb @ zb.T
                sim.fill_diagonal_(-2.0)
                nn_idx = sim.detach().argmax(dim=1)
                losses.append(-(zb * zb[nn_idx].detach()).sum(1))
            loss = torch.cat(losses).mean() if losses else zero
        return loss, z.detach()

    @torch.no_grad()
    def update(self, z_pos: torch.Tensor, scene: torch.Tensor | None = None) -> None:
        """Enqueue the step's positive embeddings (call after the optimiser step)."""
        if self.bank is not None and z_pos.shape[0] > 0:
            self.bank.update(z_pos, scene)


#: Below this ``embedding_spread`` the projection head has collapsed (random unit vectors in
#: 128-D give ≈ 0.088; the −cos form's collapse measured 0.0003).
COLLAPSED_SPREAD = 0.005


def embedding_spread(z: torch.Tensor) -> torch.Tensor:
    """Mean per-dimension standard deviation of L2-normalised embeddings ``z`` (M, D).

    The NN loss ``−cos(z, NN(z))`` has no negatives and no predictor, so a projection head
    that maps every positive to one direction also reaches −1: then this falls to 0. Random
    unit vectors in D dimensions give ≈ 1/√D.
    """
    if z.shape[0] < 2:
        return torch.zeros((), device=z.device)
    return F.normalize(z.float(), dim=1).std(dim=0).mean()
