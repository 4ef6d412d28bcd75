"""MISCGrasp: FPN backbone, Insight/Empower Transformers, fusion, decoder, heads (§III-C).

Resolutions: a 16-channel stem at the input resolution N, then three residual stages (32, 64,
128 channels) of ``NetConfig.stage_strides``. With the default (2, 2, 2) they sit at N/2,
N/4, N/8: 40³/20³/10³ at 80³ as in the authors' design, 20³/10³/5³ at 40³. With (1, 2, 2) a
40³ grid keeps the paper's cell sizes (40³/20³/10³ levels of 1, 2 and 4 cm over 0.4 m).
The decoder inverts the stages: a stride-2 transposed conv for each stride-2 stage and a 3×3
conv for a stride-1 one, bringing the fused 128-channel top level back to N³.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from miscgrasp_drake.learning.base import (
    ConvNormAct,
    GraspHeads,
    GraspNetwork,
    ResidualStage,
    norm,
)
from miscgrasp_drake.learning.config import NetConfig
from miscgrasp_drake.learning.transformers import EmpowerTransformer, InsightTransformer


class _Up(nn.Sequential):
    """Stride-2 transposed conv + norm + ReLU (exact ×2 upsampling).

    ``kernel`` 4 (padding 1) overlaps neighbouring cells; kernel 2 maps each coarse cell to a
    fixed 2³ pattern, so three of them turn the top level into blocks that share one feature.
    """

    def __init__(self, cin: int, cout: int, groups: int, kernel: int = 4):
        pad = (kernel - 2) // 2
        super().__init__(nn.ConvTranspose3d(cin, cout, kernel, stride=2, padding=pad),
                         norm(cout, groups), nn.ReLU(inplace=True))


class MISCGraspNet(GraspNetwork):
    """The MISCGrasp network and its architecture ablations (``fusion``, ``use_it``, ...)."""

    def __init__(self, config: NetConfig):
        super().__init__(config)
        g = config.norm_groups
        c2, c3, c4 = config.fpn_channels
        lat = config.lateral_channels
        s2, s3, s4 = config.stage_strides
        self.stem = ConvNormAct(1, config.stem_channels, 3, groups=g)
        self.stage2 = ResidualStage(config.stem_channels, c2, g, s2)
        self.stage3 = ResidualStage(c2, c3, g, s3)
        self.stage4 = ResidualStage(c3, c4, g, s4)
        self.lat2 = nn.Conv3d(c2, lat, 1)
        self.lat3 = nn.Conv3d(c3, lat, 1)
        self.lat4 = nn.Conv3d(c4, lat, 1)

        transformer = config.fusion == "transformer"
        self.et = (EmpowerTransformer(lat, config.mos_mixtures, config.shared_qk,
                                      config.attn_dropout, g)
                   if transformer and config.use_et else None)
        use_it = transformer and config.use_it
        self.it3 = InsightTransformer(lat, lat, s4, g) if use_it else None
        self.it2 = InsightTransformer(lat, lat, s3 * s4, g) if use_it else None
        branches = 1 + (self.et is not None) + 2 * (self.it3 is not None)
        self.fuse = ConvNormAct(branches * lat, lat, 3, groups=g)

        d1, d2 = 64, 32
        k = config.up_kernel
        self.up1 = _Up(lat, d1, g, k)
        self.up2 = _Up(d1, d2, g, k)
        # A stride-1 first stage has no resolution to give back: a 3×3 conv takes its place.
        self.up3 = _Up(d2, d2, g, k) if s2 == 2 else ConvNormAct(d2, d2, 3, groups=g)
        if config.fusion == "skip":
            # "Skip connection" ablation: U-Net style additions of the finer levels.
            self.skip3 = nn.Conv3d(lat, d1, 1)
            self.skip2 = nn.Conv3d(lat, d2, 1)
            self.skip1 = nn.Conv3d(config.stem_channels, d2, 1)
        self.heads = GraspHeads(d2, config.head_channels)
        self.feature_channels = [c2, c3, c4]

    def forward(self, tsdf: torch.Tensor) -> dict:
        x, features = self.trunk(tsdf)
        out = self.heads(x)
        out["features"] = features
        return out

    def heads_at(self, x: torch.Tensor, points: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.heads.at_voxels(x, points)

    def trunk(self, tsdf: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The heads' input (B, 32, N, N, N) and the FPN features (finest first)."""
        x0 = self.stem(tsdf)
        f2 = self.stage2(x0)
        f3 = self.stage3(f2)
        f4 = self.stage4(f3)
        p4 = self.lat4(f4)
        p3 = self.lat3(f3)
        p2 = self.lat2(f2)
        if self.config.fpn_top_down:
            p3 = p3 + F.interpolate(p4, scale_factor=2, mode="nearest")
            p2 = p2 + F.interpolate(p3, scale_factor=2, mode="nearest")

        branches = []
        if self.et is not None:
            branches.append(self.et(p4))
        if self.it3 is not None:
            branches += [self.it3(p4, p3), self.it2(p4, p2)]
        branches.append(p4)
        x = self.fuse(torch.cat(branches, dim=1))

        skip = self.config.fusion == "skip"
        x = self.up1(x)
        if skip:
            x = x + self.skip3(p3)
        x = self.up2(x)
        if skip:
            x = x + self.skip2(p2)
        x = self.up3(x)
        if skip:
            x = x + self.skip1(x0)
        return x, [f2, f3, f4]
