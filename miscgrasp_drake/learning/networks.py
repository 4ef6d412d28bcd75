"""The network registry: every model and ablation of paper Tables I–II by name.

``net_config(name, **overrides)`` gives the registered :class:`NetConfig`;
``build_network(config)`` builds it. In Tables I–II the architecture ablations (skip
connections, w/o ET, w/o IT, w/o both, unshared ET) are all trained without contrastive
enhancement, so their registry entries disable it too.
"""

from __future__ import annotations

from dataclasses import dataclass

from miscgrasp_drake.learning.base import GraspNetwork
from miscgrasp_drake.learning.config import NetConfig
from miscgrasp_drake.learning.giga_net import GIGANet
from miscgrasp_drake.learning.miscgrasp_net import MISCGraspNet
from miscgrasp_drake.learning.vgn_net import VGNNet


@dataclass(frozen=True)
class RegistryEntry:
    config: NetConfig
    description: str  # the paper's row (contrastive enhancement / multi-scale utilisation)


def _entry(name: str, description: str, **kw) -> tuple[str, RegistryEntry]:
    return name, RegistryEntry(NetConfig(name=name, **kw), description)


#: The stage strides that keep the paper's cell sizes (1, 2, 4 cm levels over 0.4 m) on a 40³
#: grid; the default (2, 2, 2) is the paper's pyramid at its own 80³.
PAPER_CELLS_40 = (1, 2, 2)

NETWORKS: dict[str, RegistryEntry] = dict([
    _entry("miscgrasp", "MISCGrasp: contrast ours (bank read as NNCLR) / multi-scale ours",
           contrast="nnclr"),
    _entry("miscgrasp-cosine", "MISCGrasp with the paper's written contrast, −cos(z, NN(z))",
           contrast="nn"),
    # The paper's network at the paper's cell sizes on a 40³ grid (levels 40³/20³/10³).
    _entry("miscgrasp-paper-cells", "MISCGrasp at the paper's cell sizes on 40³: contrast "
           "ours (NNCLR) / multi-scale ours", contrast="nnclr", stage_strides=PAPER_CELLS_40),
    _entry("miscgrasp-paper-cells-cosine", "the same, the paper's −cos contrast",
           contrast="nn", stage_strides=PAPER_CELLS_40),
    _entry("miscgrasp-paper-cells-no-contrast", "the same, no contrast / multi-scale ours",
           contrast="none", stage_strides=PAPER_CELLS_40),
    _entry("miscgrasp-paper-cells-skip", "the same cell sizes, no contrast / skip connections",
           contrast="none", fusion="skip", stage_strides=PAPER_CELLS_40),
    _entry("miscgrasp-contrast-top-only", "contrast w/o multi-scale features / ours",
           contrast_levels="top"),
    _entry("miscgrasp-infonce", "contrast w/ negative samples (InfoNCE) / ours",
           contrast="infonce"),
    _entry("miscgrasp-intra-scene", "contrast w/ intra-scene similarity (no bank) / ours",
           contrast="intra-scene"),
    _entry("miscgrasp-skip", "no contrast / skip connections", contrast="none", fusion="skip"),
    _entry("miscgrasp-no-contrast", "no contrast / ours", contrast="none"),
    # Not paper rows: the released skip-connection network with each contrast term back on,
    # so that the contrast ablation runs on the architecture users get (model card).
    _entry("miscgrasp-skip-contrast", "contrast ours / skip connections", fusion="skip"),
    _entry("miscgrasp-skip-infonce", "contrast w/ negative samples (InfoNCE) / skip connections",
           contrast="infonce", fusion="skip"),
    _entry("miscgrasp-no-et", "no contrast / ours w/o ET", contrast="none", use_et=False),
    _entry("miscgrasp-no-it", "no contrast / ours w/o IT", contrast="none", use_it=False),
    _entry("miscgrasp-no-it-et", "no contrast / neither IT nor ET", contrast="none",
           fusion="none"),
    _entry("miscgrasp-unshared-qk", "no contrast / ours w/ unshared ET (separate Q, K)",
           contrast="none", shared_qk=False),
    _entry("vgn", "VGN ConvNet baseline", architecture="vgn", contrast="none"),
    _entry("giga", "GIGA tri-plane implicit baseline", architecture="giga", contrast="none"),
])

_BUILDERS = {"miscgrasp": MISCGraspNet, "vgn": VGNNet, "giga": GIGANet}


def available_networks() -> list[str]:
    return list(NETWORKS)


def net_config(name: str, **overrides) -> NetConfig:
    """The registered configuration ``name`` with fields replaced by ``overrides``."""
    if name not in NETWORKS:
        raise KeyError(f"unknown network {name!r}; available: {', '.join(NETWORKS)}")
    return NETWORKS[name].config.replace(**overrides)


def build_network(config: NetConfig | str, **overrides) -> GraspNetwork:
    """Build a network from a :class:`NetConfig` (or a registry name plus overrides)."""
    if isinstance(config, str):
        config = net_config(config, **overrides)
    elif overrides:
        config = config.replace(**overrides)
    return _BUILDERS[config.architecture](config)
