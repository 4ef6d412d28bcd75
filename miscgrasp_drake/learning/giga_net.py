"""GIGA baseline (Jiang et al. 2021): tri-plane features and implicit decoders.

A 3D conv encoder turns the TSDF into a feature volume, which is projected onto the xy, xz
and yz planes (mean over the collapsed axis: the scatter-mean of ConvONet when the plane
resolution equals the grid resolution); a shared 2D U-Net refines each plane. A query point's
feature is the sum of the bilinearly sampled plane features; residual MLP decoders map
(point, feature) to quality, rotation, width and occupancy. The dense interface queries every
voxel centre in chunks.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from miscgrasp_drake.learning.base import GraspNetwork, conv3d
from miscgrasp_drake.learning.config import NetConfig

# (H axis, W axis) of each plane in the (x, y, z) = (i, j, k) volume, and the axis averaged out.
_PLANES = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}


class _DoubleConv2d(nn.Sequential):
    def __init__(self, cin: int, cout: int):
        super().__init__(nn.Conv2d(cin, cout, 3, padding=1), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, padding=1), nn.ReLU(inplace=True))


class UNet2d(nn.Module):
    """A small 2D U-Net (depth 3, concatenating skips) that keeps the channel count."""

    def __init__(self, channels: int, base: int = 32, depth: int = 3):
        super().__init__()
        widths = [base * 2**i for i in range(depth)]
        self.downs = nn.ModuleList()
        cin = channels
        for w in widths:
            self.downs.append(_DoubleConv2d(cin, w))
            cin = w
        self.ups = nn.ModuleList()
        self.up_convs = nn.ModuleList()
        for w in reversed(widths[:-1]):
            self.ups.append(nn.ConvTranspose2d(cin, w, 2, stride=2))
            self.up_convs.append(_DoubleConv2d(2 * w, w))
            cin = w
        self.out = nn.Conv2d(cin, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for i, down in enumerate(self.downs):
            x = down(x)
            if i < len(self.downs) - 1:
                skips.append(x)
                x = F.max_pool2d(x, 2)
        for up, conv in zip(self.ups, self.up_convs, strict=True):
            x = conv(torch.cat([up(x), skips.pop()], dim=1))
        return self.out(x)


class _ResBlockFC(nn.Module):
    def __init__(self, size: int):
        super().__init__()
        self.fc0 = nn.Linear(size, size)
        self.fc1 = nn.Linear(size, size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.fc1(F.relu(self.fc0(F.relu(x))))


class ImplicitDecoder(nn.Module):
    """ConvONet-style decoder: point embedding plus the feature, added before each block."""

    def __init__(self, feature_dim: int, hidden: int, blocks: int, out_dim: int):
        super().__init__()
        self.fc_p = nn.Linear(3, hidden)
        self.fc_c = nn.ModuleList([nn.Linear(feature_dim, hidden) for _ in range(blocks)])
        self.blocks = nn.ModuleList([_ResBlockFC(hidden) for _ in range(blocks)])
        self.fc_out = nn.Linear(hidden, out_dim)

    def forward(self, p: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        x = self.fc_p(p)
        for fc_c, block in zip(self.fc_c, self.blocks, strict=True):
            x = block(x + fc_c(c))
        return self.fc_out(F.relu(x))


class GIGANet(GraspNetwork):
    def __init__(self, config: NetConfig):
        super().__init__(config)
        c = config.giga_channels
        self.encoder = nn.Sequential(conv3d(1, c, 3), nn.ReLU(inplace=True), conv3d(c, c, 3))
        self.unet = UNet2d(c)
        args = (c, config.giga_hidden, config.giga_blocks)
        self.dec_quality = ImplicitDecoder(*args, 1)
        self.dec_rotation = ImplicitDecoder(*args, 4)
        self.dec_width = ImplicitDecoder(*args, 1)
        self.dec_occupancy = ImplicitDecoder(*args, 1)
        self.feature_channels = [c]

    def encode(self, tsdf: torch.Tensor) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        volume = self.encoder(tsdf)
        planes = {}
        for name, (_, _, avg) in _PLANES.items():
            plane = volume.mean(dim=2 + avg)  # (B, C, n_a, n_b): remaining axes keep order
            planes[name] = self.unet(plane)
        return planes, volume

    def _point_features(self, planes: dict[str, torch.Tensor], points: torch.Tensor):
        n = self.config.resolution
        g = (points + 0.5) / n * 2.0 - 1.0  # (B, M, 3) in [−1, 1]
        c = 0.0
        for name, (a, b, _) in _PLANES.items():
            grid = torch.stack([g[..., b], g[..., a]], dim=-1)[:, :, None, :]  # (W, H) order
            s = F.grid_sample(planes[name], grid.to(planes[name].dtype), mode="bilinear",
                              padding_mode="border", align_corners=False)
            c = c + s[..., 0].transpose(1, 2)  # (B, M, C)
        return g / 2.0, c  # ConvONet feeds points in [−0.5, 0.5]

    def _decode_grasp(self, p: torch.Tensor, c: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "quality": self.dec_quality(p, c)[..., 0],
            "rotation": F.normalize(self.dec_rotation(p, c), dim=-1, eps=1e-6),
            "width": self.dec_width(p, c)[..., 0],
        }

    def forward_at(self, tsdf, points, occupancy_points=None):
        planes, volume = self.encode(tsdf)
        p, c = self._point_features(planes, points)
        out = self._decode_grasp(p, c)
        if occupancy_points is not None:
            po, co = self._point_features(planes, occupancy_points)
            out["occupancy"] = self.dec_occupancy(po, co)[..., 0]
        out["features"] = [volume]
        return out

    def forward(self, tsdf: torch.Tensor) -> dict:
        B, n = tsdf.shape[0], self.config.resolution
        planes, volume = self.encode(tsdf)
        r = torch.arange(n, device=tsdf.device, dtype=tsdf.dtype)
        centres = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(1, -1, 3)
        chunks: dict[str, list[torch.Tensor]] = {"quality": [], "rotation": [], "width": []}
        for start in range(0, centres.shape[1], self.config.giga_query_chunk):
            pts = centres[:, start:start + self.config.giga_query_chunk].expand(B, -1, -1)
            p, c = self._point_features(planes, pts)
            for key, value in self._decode_grasp(p, c).items():
                chunks[key].append(value)

        def dense(values: list[torch.Tensor]) -> torch.Tensor:
            v = torch.cat(values, dim=1)
            v = v.unsqueeze(-1) if v.dim() == 2 else v
            return v.transpose(1, 2).reshape(B, -1, n, n, n)

        return {**{k: dense(v) for k, v in chunks.items()}, "features": [volume]}
