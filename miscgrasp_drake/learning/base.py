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
        out = self.forward(tsdf)
        return {
            "quality": gather_at_voxels(out["quality"], points)[..., 0],
            "rotation": gather_at_voxels(out["rotation"], points),
            "width": gather_at_voxels(out["width"], points)[..., 0],
            "features": out["features"],
        }


def conv3d(cin: int, cout: int, k: int = 3, stride: int = 1) -> nn.Conv3d:
    return nn.Conv3d(cin, cout, k, stride=stride, padding=k // 2)


def norm(channels: int, groups: int) -> nn.GroupNorm:
    """GroupNorm (batches hold only four scenes, too few for BatchNorm statistics)."""
    return nn.GroupNorm(min(groups, channels), channels)


class ConvNormAct(nn.Sequential):
    def __init__(self, cin: int, cout: int, k: int = 3, stride: int = 1, groups: int = 8):
        super().__init__(conv3d(cin, cout, k, stride), norm(cout, groups), nn.ReLU(inplace=True))


class ResidualStage(nn.Module):
    """One FPN stage: stride-2 conv, then a residual block of two 3×3 convs."""

    def __init__(self, cin: int, cout: int, groups: int):
        super().__init__()
        self.down = ConvNormAct(cin, cout, 3, stride=2, groups=groups)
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

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "quality": self.quality(x),
            "rotation": F.normalize(self.rotation(x), dim=1, eps=1e-6),
            "width": self.width(x),
        }
