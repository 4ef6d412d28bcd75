"""Typed network configuration shared by the networks, the trainer and the checkpoints.

A :class:`NetConfig` fully describes a network: ``build_network(config)`` needs nothing else,
and checkpoints store it as JSON so that ``load_network(path)`` can rebuild the model.

Input convention (``input_convention``):

* ``"unit"`` (default): the TSDF grid holds values in [0, 1] (0.5 on the surface, 0 in unseen
  or far space, as VGN's Open3D grid). The network sees ``2·tsdf − 1`` (MISCGrasp).
* ``"signed"``: the grid already holds values in [−1, 1]; it is passed through unchanged.

The rescale is applied by :func:`to_network_input`, which both the trainer and
``inference.predict_volumes`` call, so the two can never disagree.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

import torch

Architecture = Literal["miscgrasp", "vgn", "giga"]
Fusion = Literal["transformer", "skip", "none"]
ContrastMode = Literal["none", "nnclr", "nn", "infonce", "intra-scene"]
ContrastLevels = Literal["all", "top"]
InputConvention = Literal["unit", "signed"]


@dataclass(frozen=True)
class NetConfig:
    """Everything needed to build one grasp network.

    Args:
        name: registry name (``miscgrasp``, ``vgn``, ``giga``, or an ablation name).
        architecture: which network family to build.
        resolution: voxels per side of the input TSDF; must be divisible by the product of
            ``stage_strides``.
        workspace_size: side of the workspace cube (m); converts widths to metres.
        input_convention: how the stored TSDF grid maps to the network input (module doc).
        stem_channels: MISCGrasp stem width at full resolution.
        fpn_channels: channels of the three residual stages (p2, p3, p4).
        stage_strides: stride of each residual stage. (2, 2, 2) is the paper's pyramid at
            80³ (40³/20³/10³ levels, 1/2/4 cm cells over 0.4 m); at 40³ it ends at 5³ (8 cm
            cells). (1, 2, 2) keeps the paper's cell sizes on a 40³ grid: the levels are
            40³/20³/10³, IT and ET see the 10³ level as at 80³, and the decoder has two
            upsampling steps instead of three.
        lateral_channels: width of the FPN lateral 1×1 convs and of the fused volume.
        up_kernel: kernel of the decoder's stride-2 transposed convs: 4 (overlapping, default)
            or 2 (non-overlapping: each top-level cell decodes to an independent 8³ block).
        fpn_top_down: add the upsampled coarser lateral to each finer one (standard FPN).
        use_it: apply the Insight Transformers IT(p4, p3) and IT(p4, p2).
        use_et: apply the Empower Transformer on p4.
        fusion: ``transformer`` (IT/ET as selected), ``skip`` (U-Net skip connections from
            p3, p2 into the decoder instead of IT/ET), ``none`` (p4 only).
        shared_qk: ET computes Q and K with one shared 1×1 conv (paper) or two.
        mos_mixtures: number 𝒩 of softmax mixtures in ET.
        attn_dropout: dropout on the ET attention map.
        norm_groups: GroupNorm groups in MISCGrasp blocks.
        head_channels: hidden width of the per-voxel output heads.
        contrast: contrastive feature enhancement: ``nnclr`` (the memory bank as NNCLR
            reads it: the bank's nearest neighbour of each positive is the positive key of
            an InfoNCE loss over every grasp of the batch), ``nn`` (the paper's written
            form, ``−cos(z, NN(z))``, no negatives: it can collapse), ``infonce`` (the
            paper's "w/ negative samples": the step's negative grasps are the negatives),
            ``intra-scene`` (no bank), ``none``.
        contrast_levels: embeddings from all FPN levels (paper) or the top level only.
        embed_dim: projection-head hidden and output width.
        bank_size: entries in the NN memory bank.
        infonce_temperature: temperature of the ``nnclr`` and ``infonce`` losses.
        giga_channels: GIGA feature width (encoder, planes and decoder conditioning).
        giga_hidden: hidden width of GIGA's implicit decoders.
        giga_blocks: residual blocks per GIGA decoder.
        giga_query_chunk: points per decoder call when querying all voxel centres.
    """

    name: str = "miscgrasp"
    architecture: Architecture = "miscgrasp"
    resolution: int = 40
    workspace_size: float = 0.4
    input_convention: InputConvention = "unit"
    # MISCGrasp
    stem_channels: int = 16
    fpn_channels: tuple[int, int, int] = (32, 64, 128)
    stage_strides: tuple[int, int, int] = (2, 2, 2)
    lateral_channels: int = 128
    fpn_top_down: bool = True
    up_kernel: int = 4
    use_it: bool = True
    use_et: bool = True
    fusion: Fusion = "transformer"
    shared_qk: bool = True
    mos_mixtures: int = 2
    attn_dropout: float = 0.1
    norm_groups: int = 8
    head_channels: int = 16
    # contrastive feature enhancement
    contrast: ContrastMode = "nn"
    contrast_levels: ContrastLevels = "all"
    embed_dim: int = 128
    bank_size: int = 32768
    infonce_temperature: float = 0.1
    # GIGA
    giga_channels: int = 32
    giga_hidden: int = 32
    giga_blocks: int = 5
    giga_query_chunk: int = 65536
    extras: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "stage_strides", tuple(int(s) for s in self.stage_strides))
        if len(self.stage_strides) != 3 or any(s not in (1, 2) for s in self.stage_strides):
            raise ValueError(f"NetConfig.stage_strides must be three strides of 1 or 2, got "
                             f"{list(self.stage_strides)}")
        if self.stage_strides[1:] != (2, 2):
            raise ValueError("NetConfig.stage_strides: only the first stage may keep its "
                             "input's resolution (IT needs p3 and p4 below p2)")
        if self.resolution % self.top_stride != 0 or self.resolution < self.top_stride:
            raise ValueError(
                f"NetConfig.resolution must be a positive multiple of {self.top_stride} "
                f"(stage strides {list(self.stage_strides)}), got {self.resolution}"
            )
        if self.up_kernel not in (2, 4):
            raise ValueError(f"NetConfig.up_kernel must be 2 or 4, got {self.up_kernel}")
        if self.architecture not in ("miscgrasp", "vgn", "giga"):
            raise ValueError(f"unknown architecture {self.architecture!r}")
        if self.fusion not in ("transformer", "skip", "none"):
            raise ValueError(f"unknown fusion {self.fusion!r}")
        if self.contrast not in ("none", "nnclr", "nn", "infonce", "intra-scene"):
            raise ValueError(f"unknown contrast mode {self.contrast!r}")
        if self.contrast_levels not in ("all", "top"):
            raise ValueError(f"unknown contrast_levels {self.contrast_levels!r}")
        if self.input_convention not in ("unit", "signed"):
            raise ValueError(f"unknown input_convention {self.input_convention!r}")
        if self.lateral_channels % self.mos_mixtures != 0:
            raise ValueError("lateral_channels must be divisible by mos_mixtures")
        # JSON round trips turn tuples into lists; keep the dataclass hashable and comparable.
        object.__setattr__(self, "fpn_channels", tuple(int(c) for c in self.fpn_channels))
        # Fields the architecture does not read take their defaults, so that two configs of
        # the same weights compare equal (a skip-connection network has no IT or ET).
        defaults = _defaults()
        if self.architecture == "miscgrasp" and self.fusion != "transformer":
            object.__setattr__(self, "use_it", False)
            object.__setattr__(self, "use_et", False)
        used = self.used_fields() | {"use_it", "use_et"}
        for name, value in defaults.items():
            if name not in used:
                object.__setattr__(self, name, value)

    @property
    def top_stride(self) -> int:
        """Voxels of the input grid per cell of the top pyramid level."""
        return self.stage_strides[0] * self.stage_strides[1] * self.stage_strides[2]

    @property
    def voxel_size(self) -> float:
        return self.workspace_size / self.resolution

    def replace(self, **changes) -> NetConfig:
        return dataclasses.replace(self, **changes)

    def used_fields(self) -> set[str]:
        """The fields this network's architecture and training read (``to_dict`` writes only
        these: a checkpoint's ``net_config`` says what its weights are)."""
        used = set(_COMMON_FIELDS)
        if self.architecture == "miscgrasp":
            used |= _MISCGRASP_FIELDS
            if self.fusion == "transformer":
                used |= {"use_it", "use_et"}
                if self.use_et:
                    used |= _ET_FIELDS
        elif self.architecture == "giga":
            used |= _GIGA_FIELDS
        if self.contrast != "none":
            used |= {"contrast_levels", "embed_dim"}
            if self.contrast in ("nnclr", "nn", "infonce"):
                used.add("bank_size")
            if self.contrast in ("nnclr", "infonce"):
                used.add("infonce_temperature")
        return used

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["fpn_channels"] = list(self.fpn_channels)
        d["stage_strides"] = list(self.stage_strides)
        used = self.used_fields()
        return {k: v for k, v in d.items() if k in used}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> NetConfig:
        """Build from a mapping; unknown keys raise (a checkpoint from another version)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown NetConfig keys: {sorted(unknown)}")
        return cls(**d)


_COMMON_FIELDS = {"name", "architecture", "resolution", "workspace_size", "input_convention",
                  "contrast", "extras"}
_MISCGRASP_FIELDS = {"stem_channels", "fpn_channels", "stage_strides", "lateral_channels",
                     "fpn_top_down", "up_kernel", "fusion", "norm_groups", "head_channels"}
_ET_FIELDS = {"shared_qk", "mos_mixtures", "attn_dropout"}
_GIGA_FIELDS = {"giga_channels", "giga_hidden", "giga_blocks", "giga_query_chunk"}


def _defaults() -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(NetConfig)
            if f.default is not dataclasses.MISSING}


def to_network_input(tsdf: torch.Tensor, convention: InputConvention) -> torch.Tensor:
    """Map a stored TSDF grid to the network's input range [−1, 1] (see module doc)."""
    if convention == "unit":
        return 2.0 * tsdf - 1.0
    if convention == "signed":
        return tsdf
    raise ValueError(f"unknown input_convention {convention!r}")
