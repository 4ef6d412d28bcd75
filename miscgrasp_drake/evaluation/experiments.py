"""The paper's simulated experiments (§IV) as typed configs, plus custom ones.

============== ================================= ====== ======== ============ =========
name           objects                           scene  per scene scale       max fails
============== ================================= ====== ======== ============ =========
egad-single    egad-eval, each of 147 once       single 1        fixed (size) 1
pile-pile      vgn-pile-test                     pile   10       vgn-pile     2
packed-packed  vgn-packed-test                   packed 10       vgn-packed   2
egad-adv-pile  49 EGAD + Berkeley adversarial    pile   10       paper        2
============== ================================= ====== ======== ============ =========

Choices where the paper is silent:

* Pile-Pile / Packed-Packed keep VGN's test-time scaling ("all other settings remain the same
  as in VGN"); EGAD+Adv-Pile scales "consistent with the training set", i.e. the paper's
  U(0.65, 1.7) × max opening on each object's largest extent.
* EGAD+Adv-Pile draws uniformly from the 49 EGAD shapes (one entry per shape, the size variant
  is irrelevant under paper scaling) and the 13 Berkeley adversarial meshes held here (the
  paper counts 14: 11 workpieces + 3 irregular objects).
* ``per scene`` is the number of objects *dropped*; objects that roll out of the workspace
  while settling are removed and not counted in the declutter rate (VGN does the same).

Evaluation protocols (``EvaluationProtocol``, ``EVALUATION_PROTOCOLS``,
``protocol_experiment``): the same experiment under another paper's evaluation settings (the
cameras, noise and object count; how a grasp is executed is the grasp protocol,
``ExperimentConfig.trial``).

* ``paper`` (the default): MISCGrasp's — 10 objects, six noise-free views on a circle
  (polar π/4, D435-like 386 px camera), the table above.
* ``giga``: GIGA's (Jiang et al. 2021, also used by Edge-Grasp and OrbitGrasp) for Pile and
  Packed with the VGN test sets — 5 objects, VGN's object scaling (pile U(0.8, 1.0), packed
  U(0.7, 0.9) × the set's size), **one** side view at GIGA's pose (polar π/3, azimuth −π/2,
  looking at a point one third of the way up the workspace's centre line), VGN's 540 px
  camera, and GIGA's "dex" depth noise on that view (``perception.depth_noise.DexNoise.giga``).
  The workspace stays 0.4 m (the networks' size; GIGA's is 0.3 m); the camera stays at GIGA's
  0.6 m, where its noise has GIGA's size in metres (``perception.rigs.GIGA_SIDE_VIEW``).
  Experiment names get a ``-giga`` suffix so their runs sit beside the paper protocol's.
"""

from __future__ import annotations

import dataclasses as dc
import logging
from pathlib import Path

from miscgrasp_drake.grasp_protocol import (  # noqa: F401  (benchmark_grasp_protocol: re-exported)
    GraspProtocol,
    benchmark_grasp_protocol,
)
from miscgrasp_drake.objects.registry import ObjectSet, load_object_set
from miscgrasp_drake.perception.rigs import (  # noqa: F401  (GIGA_SIDE_VIEW: re-exported)
    GIGA_SIDE_VIEW,
    PROTOCOL_CAMERAS,
    CameraIntrinsics,
    EvalRig,
)
from miscgrasp_drake.sim.scene_builders import ScaleConfig, SceneConfig
from miscgrasp_drake.sim.world import WorldConfig

logger = logging.getLogger(__name__)

PAPER_EXPERIMENTS = ("egad-single", "pile-pile", "packed-packed", "egad-adv-pile")
EGAD_ADV_SET = "egad+adv"  # a merged set built by ``resolve_object_set``


@dc.dataclass
class ExperimentConfig:
    """One clutter-removal experiment.

    Args:
        name: used in output paths and tables.
        objects: registry set names or folder paths; several are merged (``egad+adv``).
        scene_type: ``single``, ``pile`` or ``packed``.
        object_count: objects dropped per scene (ignored for ``single``).
        scale: object scaling (``sim.scene_builders.ScaleConfig``).
        max_consecutive_failures: a round ends after this many failed grasps in a row (sets
            ``trial.max_consecutive_failures``, the protocol's rule, which is read there).
        rounds: number of rounds (scenes).
        one_object_per_round: round ``i`` holds entry ``i mod len(set)`` instead of a random
            draw (EGAD-Single: every size variant exactly once).
        max_attempts: safety cap on grasps per round (None: ``2·object_count + 2``).
        settle_time: physics time after each grasp for disturbed objects to come to rest (s).
        rig: the evaluation camera rig (six views, polar π/4).
        intrinsics: the rig's depth camera.
        truncation_voxels: TSDF truncation; None takes the planner's (else 4 voxels).
        scene_retries: seeds tried (derived from the round seed) when a scene fails to build.
        world: physics settings.
        trial: the grasp protocol (``grasp_protocol.GraspProtocol``: trial and stop rule);
            by default ``benchmark_grasp_protocol()``, VGN's clutter-removal rule.
        depth_noise: ``perception.depth_noise.make_depth_noise`` name (None: noise-free).
        protocol: the name of the evaluation protocol this config was built under
            (``EVALUATION_PROTOCOLS``).
        rescan: when detection finds nothing, observe again with the rig turned by half its
            camera spacing, fuse both rigs' views and detect once more before the round
            ends with no grasp (not in the paper's protocol; off by default).
    """

    name: str
    objects: tuple[str, ...]
    scene_type: str = "pile"
    object_count: int = 10
    scale: ScaleConfig = dc.field(default_factory=ScaleConfig)
    max_consecutive_failures: dc.InitVar[int | None] = None
    rounds: int = 100
    one_object_per_round: bool = False
    max_attempts: int | None = None
    settle_time: float = 1.0
    rig: EvalRig = dc.field(default_factory=EvalRig)
    intrinsics: CameraIntrinsics = dc.field(default_factory=CameraIntrinsics.d435)
    truncation_voxels: float | None = None
    scene_retries: int = 5
    world: WorldConfig = dc.field(default_factory=WorldConfig)
    trial: GraspProtocol = dc.field(default_factory=benchmark_grasp_protocol)
    depth_noise: str | None = None
    protocol: str = "paper"
    rescan: bool = False

    def __post_init__(self, max_consecutive_failures):
        if max_consecutive_failures is not None:
            if max_consecutive_failures < 1:
                raise ValueError("max_consecutive_failures must be ≥ 1")
            self.trial = dc.replace(self.trial, max_consecutive_failures=max_consecutive_failures)
        if self.depth_noise is not None:
            from miscgrasp_drake.perception.depth_noise import make_depth_noise

            make_depth_noise(self.depth_noise)  # raises on an unknown name
        if self.scene_type not in ("single", "pile", "packed"):
            raise ValueError(f"unknown scene type {self.scene_type!r} (single, pile, packed)")
        if isinstance(self.objects, str):
            self.objects = (self.objects,)
        self.objects = tuple(str(o) for o in self.objects)

    @property
    def attempt_cap(self) -> int:
        n = 1 if self.scene_type == "single" else self.object_count
        return self.max_attempts if self.max_attempts is not None else 2 * n + 2

    def scene_config(self) -> SceneConfig:
        return SceneConfig(scene_type=self.scene_type, fixed_count=self.object_count,
                           max_objects=max(12, self.object_count), scale=self.scale,
                           world=self.world)

    def replace(self, **changes) -> ExperimentConfig:
        return dc.replace(self, **changes)

    def to_dict(self) -> dict:
        return dc.asdict(self)


def paper_experiment(name: str, **overrides) -> ExperimentConfig:
    """One of ``PAPER_EXPERIMENTS`` with fields replaced by ``overrides`` (e.g. ``rounds=2``)."""
    if name == "egad-single":
        cfg = ExperimentConfig(name, ("egad-eval",), scene_type="single", object_count=1,
                               scale=ScaleConfig(mode="fixed"), max_consecutive_failures=1,
                               rounds=147, one_object_per_round=True)
    elif name == "pile-pile":
        cfg = ExperimentConfig(name, ("vgn-pile-test",), scene_type="pile", object_count=10,
                               scale=ScaleConfig(mode="vgn-pile"), rounds=100)
    elif name == "packed-packed":
        cfg = ExperimentConfig(name, ("vgn-packed-test",), scene_type="packed", object_count=10,
                               scale=ScaleConfig(mode="vgn-packed"), rounds=100)
    elif name == "egad-adv-pile":
        cfg = ExperimentConfig(name, ("egad-eval", "berkeley-adversarial"), scene_type="pile",
                               object_count=10, scale=ScaleConfig(mode="paper"), rounds=100)
    else:
        raise KeyError(f"unknown experiment {name!r}; paper experiments: "
                       f"{', '.join(PAPER_EXPERIMENTS)} (or use custom_experiment)")
    return cfg.replace(**overrides) if overrides else cfg


@dc.dataclass(frozen=True)
class EvaluationProtocol:
    """An evaluation protocol: how many objects, which cameras, which depth noise (the
    grasp protocol, how each grasp is executed, is ``ExperimentConfig.trial``).

    Args:
        name: ``paper`` or ``giga`` (``EVALUATION_PROTOCOLS``).
        object_count: objects dropped per multi-object scene.
        rig: the evaluation camera rig.
        intrinsics: its depth camera.
        depth_noise: noise model name, None for noise-free depth.
        scale: object scaling per scene type (``sim.scene_builders.ScaleConfig.mode``); types not
            named keep the experiment's.
        experiments: the paper experiments this protocol defines.
        suffix: appended to experiment names ("" for the paper's).
        source: where the settings come from.
    """

    name: str
    object_count: int
    rig: EvalRig
    intrinsics: CameraIntrinsics
    depth_noise: str | None
    scale: tuple[tuple[str, str], ...] = ()
    experiments: tuple[str, ...] = PAPER_EXPERIMENTS
    suffix: str = ""
    source: str = ""

    def apply(self, experiment: ExperimentConfig) -> ExperimentConfig:
        """``experiment`` under this protocol (single-object scenes keep one object)."""
        scale = dict(self.scale).get(experiment.scene_type)
        count = experiment.object_count if experiment.scene_type == "single" \
            else self.object_count
        return experiment.replace(
            name=experiment.name + self.suffix, object_count=count, rig=self.rig,
            intrinsics=self.intrinsics, depth_noise=self.depth_noise, protocol=self.name,
            scale=ScaleConfig(mode=scale) if scale else experiment.scale)


_PAPER, _GIGA = PROTOCOL_CAMERAS["paper"], PROTOCOL_CAMERAS["giga"]

EVALUATION_PROTOCOLS: dict[str, EvaluationProtocol] = {
    "paper": EvaluationProtocol(
        "paper", 10, _PAPER.rig, _PAPER.intrinsics, _PAPER.depth_noise,
        source="MISCGrasp §IV: 10 objects, six views on a circle, no noise"),
    "giga": EvaluationProtocol(
        "giga", 5, _GIGA.rig, _GIGA.intrinsics, _GIGA.depth_noise,
        scale=(("pile", "vgn-pile"), ("packed", "vgn-packed")),
        experiments=("pile-pile", "packed-packed"), suffix="-giga",
        source="GIGA (Jiang et al., RSS 2021) clutter removal: 5 objects, one side view, dex "
               "depth noise, VGN scaling"),
}


def protocol_experiment(name: str, protocol: str = "paper", **overrides) -> ExperimentConfig:
    """Paper experiment ``name`` under evaluation protocol ``protocol``
    (``EVALUATION_PROTOCOLS``), then ``overrides``."""
    if protocol not in EVALUATION_PROTOCOLS:
        raise KeyError(f"unknown protocol {protocol!r}; protocols: "
                       f"{', '.join(EVALUATION_PROTOCOLS)}")
    p = EVALUATION_PROTOCOLS[protocol]
    if name not in p.experiments:
        raise KeyError(f"protocol {protocol!r} defines {', '.join(p.experiments)}, "
                       f"not {name!r}")
    cfg = p.apply(paper_experiment(name))
    return cfg.replace(**overrides) if overrides else cfg


#: The training objects of each multi-object experiment: the validation rounds of the seed
#: discipline (``seeds.VALIDATION_SEED``) draw from them, never from the test objects.
TRAINING_OBJECTS = {"pile-pile": ("vgn-pile-train",), "packed-packed": ("vgn-packed-train",)}


def validation_experiment(name: str, protocol: str = "paper", **overrides) -> ExperimentConfig:
    """``protocol_experiment(name)`` on the training objects (``TRAINING_OBJECTS``), named
    ``<name>-val``: the experiment every choice is scored on (with ``seeds.VALIDATION_SEED``)."""
    if name not in TRAINING_OBJECTS:
        raise KeyError(f"no training objects for {name!r}; validation experiments: "
                       f"{', '.join(TRAINING_OBJECTS)}")
    cfg = protocol_experiment(name, protocol)
    cfg = cfg.replace(name=cfg.name + "-val", objects=TRAINING_OBJECTS[name])
    return cfg.replace(**overrides) if overrides else cfg


def custom_experiment(scene: str, objects: str | Path, *, count: int = 5,
                      scale: str = "fixed", rounds: int = 100,
                      max_consecutive_failures: int | None = None,
                      name: str | None = None, **overrides) -> ExperimentConfig:
    """``--scene {single,pile,packed} --objects SET|PATH`` with count and scale options.

    The failure limit defaults to the paper's: 1 for single-object scenes, 2 otherwise;
    ``overrides`` replace other ``ExperimentConfig`` fields.
    """
    if max_consecutive_failures is None:
        max_consecutive_failures = 1 if scene == "single" else 2
    label = name or f"{scene}-{Path(str(objects)).name}"
    return ExperimentConfig(label, (str(objects),), scene_type=scene,
                            object_count=1 if scene == "single" else count,
                            scale=ScaleConfig(mode=scale), rounds=rounds,
                            max_consecutive_failures=max_consecutive_failures,
                            one_object_per_round=False, **overrides)


def resolve_object_set(experiment: ExperimentConfig, root: str | Path | None = None) -> ObjectSet:
    """The experiment's objects as one ``ObjectSet`` (merging several sets).

    EGAD's 147 size variants collapse to one entry per shape when merged with other sets
    (the experiment rescales them anyway), so every shape is equally likely.
    """
    sets = [load_object_set(name, root=root) for name in experiment.objects]
    if len(sets) == 1:
        return sets[0]
    entries = []
    for s in sets:
        if s.name == "egad-eval":
            entries += [e for e in s if e.size_variant == "medium"]
        else:
            entries += list(s)
    name = EGAD_ADV_SET if [s.name for s in sets] == ["egad-eval", "berkeley-adversarial"] \
        else "+".join(s.name for s in sets)
    return ObjectSet(name, tuple(entries), sets[0].root, sets[0].cache_dir)
