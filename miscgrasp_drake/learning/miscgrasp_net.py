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
    conv3d_one_volume,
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

    #: In eval mode, IT(p4, p2) reads p2 through ``_insight_on_p2`` (the same values, a
    #: quarter of the arithmetic); False keeps the dense path, for comparison.
    fold_finest_lateral: bool = True

    def trunk(self, tsdf: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The heads' input (B, 32, N, N, N) and the FPN features (finest first)."""
        x0 = self.stem(tsdf)
        f2 = self.stage2(x0)
        f3 = self.stage3(f2)
        f4 = self.stage4(f3)
        p4 = self.lat4(f4)
        p3 = self.lat3(f3)
        if self.config.fpn_top_down:
            p3 = p3 + F.interpolate(p4, scale_factor=2, mode="nearest")
        skip = self.config.fusion == "skip"
        # p2 feeds only IT(p4, p2) unless the skip connections add it to the decoder.
        fold = (self.fold_finest_lateral and not self.training and self.it2 is not None
                and not skip and self.config.fpn_top_down)
        p2 = None
        if not fold:
            p2 = self.lat2(f2)
            if self.config.fpn_top_down:
                p2 = p2 + F.interpolate(p3, scale_factor=2, mode="nearest")

        branches = []
        if self.et is not None:
            branches.append(self.et(p4))
        if self.it3 is not None:
            branches += [self.it3(p4, p3),
                         self._insight_on_p2(p4, f2, p3) if fold else self.it2(p4, p2)]
        branches.append(p4)
        x = self.fuse(torch.cat(branches, dim=1))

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

    def _insight_on_p2(self, p4: torch.Tensor, f2: torch.Tensor, p3: torch.Tensor
                       ) -> torch.Tensor:
        """``it2(p4, p2)`` without building p2 = lat2(f2) + up(p3), the network's largest
        volume (128 channels at the finest level; its stride-2 conv was a quarter of a
        detection).

        IT reads p2 through its mean and its first stride-2 3³ conv (``combine``), both
        linear in p2. The conv of lat2(f2) is one stride-2 conv of f2 with the two kernels
        composed, plus lat2's bias through the kernel (a constant map except on the low
        border, where a tap falls in the zero padding). The conv of a nearest ×2 upsample of
        p3 reads, per axis, p3 at offsets −1, 0, 0: a 2³ stride-1 conv of p3 with the taps
        summed. The mean of the upsample is the mean of p3.
        """
        conv = self.it2.down[0][0]
        if conv.kernel_size != (3, 3, 3) or conv.stride != (2, 2, 2) or f2.shape[-1] % 2:
            raise ValueError("_insight_on_p2 needs a 3³ stride-2 conv on an even grid")
        w = conv.weight  # (C, C, 3, 3, 3)
        lat_w = self.lat2.weight[:, :, 0, 0, 0]  # (C, C2)
        lat_b = self.lat2.bias
        from_f2 = conv3d_one_volume(f2, torch.einsum("oixyz,ic->ocxyz", w, lat_w), None,
                                    stride=2, padding=1)
        # lat2's bias through the kernel: output index 0 of an axis misses tap 0 there.
        corner = F.conv3d(lat_b.reshape(1, -1, 1, 1, 1).expand(1, -1, 4, 4, 4), w, conv.bias,
                          stride=2, padding=1)  # (1, C, 2, 2, 2): border and interior
        n = from_f2.shape[-1]
        i = torch.ones(n, dtype=torch.long, device=f2.device)
        i[0] = 0
        bias_map = corner[:, :, i][:, :, :, i][:, :, :, :, i]

        def sum_taps(k: torch.Tensor, dim: int) -> torch.Tensor:
            return torch.stack([k.select(dim, 0), k.select(dim, 1) + k.select(dim, 2)], dim)

        w2 = sum_taps(sum_taps(sum_taps(w, 2), 3), 4)  # (C, C, 2, 2, 2)
        from_p3 = F.conv3d(F.pad(p3, (1, 0, 1, 0, 1, 0)), w2)
        mean = (f2.mean(dim=(2, 3, 4)) @ lat_w.T + lat_b + p3.mean(dim=(2, 3, 4)))
        return self.it2.combine(p4, mean[..., None, None, None], from_f2 + bias_map + from_p3)
