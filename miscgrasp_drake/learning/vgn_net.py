"""VGN's ConvNet baseline (Breyer et al. 2020): a small fully convolutional encoder-decoder.

Encoder convs 1→16 (5³, stride 2), 16→32, 32→64 (3³, stride 2); decoder convs 64→64, 64→32,
32→16 (5³), each followed by ×2 nearest upsampling; three 5³ heads. 313k parameters.
The quality head returns logits (VGN applies the sigmoid inside the network).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from miscgrasp_drake.learning.base import GraspNetwork, conv3d, conv3d_at_voxels
from miscgrasp_drake.learning.config import NetConfig


class VGNNet(GraspNetwork):
    def __init__(self, config: NetConfig):
        super().__init__(config)
        self.enc = nn.ModuleList([conv3d(1, 16, 5, 2), conv3d(16, 32, 3, 2), conv3d(32, 64, 3, 2)])
        self.dec = nn.ModuleList([conv3d(64, 64, 3), conv3d(64, 32, 3), conv3d(32, 16, 5)])
        self.quality = conv3d(16, 1, 5)
        self.rotation = conv3d(16, 4, 5)
        self.width = conv3d(16, 1, 5)
        self.feature_channels = [16, 32, 64]

    def trunk(self, tsdf: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The head input (B, 16, N, N, N) and the encoder features."""
        x = tsdf
        features = []
        for conv in self.enc:
            x = F.relu(conv(x))
            features.append(x)
        for conv in self.dec:
            x = F.interpolate(F.relu(conv(x)), scale_factor=2, mode="nearest")
        return x, features

    def heads_at(self, x: torch.Tensor, points: torch.Tensor) -> dict[str, torch.Tensor]:
        return {name: conv3d_at_voxels(x, getattr(self, name), points)
                for name in ("quality", "rotation", "width")}

    def forward(self, tsdf: torch.Tensor) -> dict:
        x, features = self.trunk(tsdf)
        return {
            "quality": self.quality(x),
            "rotation": F.normalize(self.rotation(x), dim=1, eps=1e-6),
            "width": self.width(x),
            "features": features,
        }
