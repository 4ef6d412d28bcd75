"""Scene builders: single, pile and packed, deterministic from a seed.

Scaling (``ScaleConfig.mode``):

* ``paper`` — MISCGrasp: s ~ U(0.65, 1.7) × the gripper's maximum opening is the object's
  *largest* bounding-box extent, so small objects give pinch grasps and large ones
  power grasps across their narrow side.
* ``vgn-pile`` / ``vgn-packed`` — VGN: U(0.8, 1.0) / U(0.7, 0.9) × the object's native size.
* ``fixed`` — each entry's own default scale (EGAD size variants, benchmark test sets).
"""

from __future__ import annotations

import dataclasses as dc
import logging

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from miscgrasp_drake.errors import UserError
from miscgrasp_drake.geometry import GripperSpec
from miscgrasp_drake.sim.scene import SceneDescription, SceneObject
from miscgrasp_drake.sim.world import GraspWorld, WorldConfig

logger = logging.getLogger(__name__)


class SceneError(RuntimeError):
    """A scene could not be built (physics misbehaved, nothing stayed in the workspace)."""


class SceneCapacityError(UserError, SceneError):
    """More objects than the workspace holds (``WORKSPACE_FILL``): refused before the world
    is built (a pile of 999 objects would settle for hours)."""


#: The share of the workspace cube that a scene's objects' bounding boxes may fill. The
#: 5,026 scenes of the shipped datasets (``datasets/``, up to 12 objects) fill at most 15 %
#: (median 3 %); the paper's 10-object piles about as much.
WORKSPACE_FILL = 0.5
#: Scenes of up to this many objects are not checked before the first round
#: (``check_object_count``): no shipped set comes near the fill with so few.
UNCHECKED_COUNT = 12


@dc.dataclass
class ScaleConfig:
    mode: str = "paper"  # "paper", "vgn-pile", "vgn-packed" or "fixed"
    paper_range: tuple[float, float] = (0.65, 1.7)

    def sample(self, asset, entry_scale: float, rng: np.random.Generator,
               gripper: GripperSpec) -> float:
        if self.mode == "fixed":
            return float(entry_scale)
        if self.mode == "vgn-pile":
            return float(entry_scale * rng.uniform(0.8, 1.0))
        if self.mode == "vgn-packed":
            return float(entry_scale * rng.uniform(0.7, 0.9))
        if self.mode == "paper":
            target = rng.uniform(*self.paper_range) * gripper.max_opening
            return float(target / max(asset.extents))
        raise ValueError(f"unknown scale mode '{self.mode}' (paper, vgn-pile, vgn-packed, fixed)")

    def smallest(self, asset, entry_scale: float, gripper: GripperSpec) -> float:
        """The smallest scale :meth:`sample` can give ``asset``."""
        if self.mode == "vgn-pile":
            return float(entry_scale * 0.8)
        if self.mode == "vgn-packed":
            return float(entry_scale * 0.7)
        if self.mode == "paper":
            return float(self.paper_range[0] * gripper.max_opening / max(asset.extents))
        return float(entry_scale)


@dc.dataclass
class SceneConfig:
    """How scenes are sampled."""

    scene_type: str = "pile"  # "single", "pile" or "packed"
    # Objects per scene: Poisson(mean)+1, clipped to [min, max]; or exactly `fixed_count`.
    poisson_mean: float = 4.0
    min_objects: int = 1
    max_objects: int = 12
    fixed_count: int | None = None
    scale: ScaleConfig = dc.field(default_factory=ScaleConfig)
    settle_time: float = 1.5
    packed_tries: int = 12  # placement attempts per object (VGN)
    world: WorldConfig = dc.field(default_factory=WorldConfig)

    def object_count(self, rng: np.random.Generator) -> int:
        if self.scene_type == "single":
            return 1
        if self.fixed_count is not None:
            return int(self.fixed_count)
        return int(np.clip(rng.poisson(self.poisson_mean) + 1, self.min_objects,
                           self.max_objects))


def _random_rotation(rng: np.random.Generator) -> RotationMatrix:
    return RotationMatrix(Rotation.random(random_state=rng.integers(2**31)).as_matrix())


def _quat_wxyz(R: RotationMatrix) -> tuple:
    return tuple(R.ToQuaternion().wxyz())


def _box_volume(asset, scale: float) -> float:
    return float(np.prod(np.asarray(asset.extents, dtype=float) * scale))


def _capacity(config: SceneConfig) -> float:
    return WORKSPACE_FILL * config.world.workspace_size ** 3


def _too_many(n: int, filled: float, config: SceneConfig, fits: int, what: str) -> str:
    size = config.world.workspace_size
    return (f"{n} objects{what} fill {filled:.3g} m³ with their bounding boxes, more than the "
            f"{_capacity(config):.3g} m³ a {size:g} m workspace holds ({WORKSPACE_FILL:.0%} of "
            f"its volume): about {fits} objects of this set fit; ask for fewer")


def check_object_count(object_set, config: SceneConfig) -> None:
    """Refuses, before any scene is built, an object count that no scene of ``object_set``
    can hold: even its smallest objects at their smallest scale fill more than
    ``WORKSPACE_FILL`` of the workspace (``SceneCapacityError``, one line). Counts up to
    ``UNCHECKED_COUNT`` pass without loading the objects."""
    n = 1 if config.scene_type == "single" else (
        config.fixed_count if config.fixed_count is not None else config.min_objects)
    entries = list(object_set)
    if n <= UNCHECKED_COUNT or not entries:
        return
    spec = config.world.gripper_spec
    volumes = []
    for e in entries:
        a = e.load()
        volumes.append(_box_volume(a, config.scale.smallest(a, e.default_scale, spec)))
    smallest = min(volumes)
    if n * smallest > _capacity(config):
        fits = int(_capacity(config) / float(np.mean(volumes)))
        raise SceneCapacityError(f"object set '{object_set.name}': " + _too_many(
            n, n * smallest, config, fits, " even of its smallest at their smallest scale"))


def build_scene(object_set, config: SceneConfig, seed: int, *, scene_id: str = "") -> tuple[
        SceneDescription, list]:
    """Samples and settles a scene; returns (description with settled poses, assets).

    ``object_set`` is a ``miscgrasp_drake.objects.registry.ObjectSet``. The result depends only
    on ``seed`` (and the set and config), never on the process or worker that builds it.
    """
    rng = np.random.default_rng(seed)
    n = config.object_count(rng)
    entries = list(object_set)
    if not entries:
        raise SceneError(f"object set '{object_set.name}' is empty")
    indices = rng.integers(len(entries), size=n)
    picks = [entries[i] for i in indices]
    loaded = {int(i): entries[i].load() for i in sorted(set(indices.tolist()))}
    assets = [loaded[int(i)] for i in indices]
    spec = config.world.gripper_spec
    scales = [config.scale.sample(a, e.default_scale, rng, spec) for a, e in zip(assets, picks,
                                                                                  strict=True)]
    filled = sum(_box_volume(a, s) for a, s in zip(assets, scales, strict=True))
    if filled > _capacity(config):  # before the world: n bodies would settle for hours
        mean = filled / n
        raise SceneCapacityError(f"scene seed {seed}: " + _too_many(
            n, filled, config, int(_capacity(config) / mean), ""))
    size = config.world.workspace_size
    objects = [SceneObject(object_set.name, e.name, s, (size / 2, size / 2, 0.5 + 0.3 * i))
               for i, (e, s) in enumerate(zip(picks, scales, strict=True))]
    scene = SceneDescription(config.scene_type, seed, objects, size, scene_id)
    world = GraspWorld(scene, assets, config.world, renderer=False)
    for i in range(n):  # objects wait, locked, until their turn to be placed
        world.remove_object(i)
    builders = {"single": _place_single, "pile": _place_pile, "packed": _place_packed}
    if config.scene_type not in builders:
        raise ValueError(f"unknown scene type '{config.scene_type}' (single, pile, packed)")
    try:
        builders[config.scene_type](world, assets, scales, config, rng)
    except RuntimeError as e:  # Drake reports a diverged state as a non-finite pose
        raise SceneError(f"scene seed {seed}: physics failed while settling ({e})") from e
    _check_physics(world)
    inside = set(world.objects_in_workspace())
    removed = [i for i in range(n) if world.is_removed(i) or i not in inside]
    for i in removed:
        world.remove_object(i)
    if len(removed) == n:
        raise SceneError(f"scene seed {seed}: no object stayed in the workspace")
    settled = scene.with_poses(world.object_poses())
    for i in removed:
        settled.objects[i] = dc.replace(settled.objects[i], removed=True)
    return settled, assets


def build_scene_retrying(object_set, config: SceneConfig, seed: int, *, retries: int = 5,
                         scene_id: str = "") -> tuple[SceneDescription, list, int]:
    """``build_scene``, retried with seeds derived from ``seed`` (``seeds.derive_seed(seed,
    k)``, k = 1, 2, …) when the physics fails to settle a pile; returns (scene, assets, seed
    used). The same seed gives the same scene, retries included; the benchmark's rounds and
    the demo share this rule."""
    from miscgrasp_drake.seeds import derive_seed

    check_object_count(object_set, config)
    last, errors = None, []
    for k in range(max(1, retries)):
        used = seed if k == 0 else derive_seed(seed, k)
        try:
            scene, assets = build_scene(object_set, config, used, scene_id=scene_id)
            return scene, assets, used
        except SceneError as e:  # too many objects is said once, at the end
            logger.log(logging.DEBUG if isinstance(e, SceneCapacityError) else logging.WARNING,
                       "%s; retrying with a derived seed", e)
            last = e
            errors.append(e)
    # Every try held too many objects: the user's count, one line (not a physics failure).
    kind = SceneCapacityError if all(isinstance(e, SceneCapacityError) for e in errors) \
        else SceneError
    raise kind(f"no valid scene from seed {seed} in {retries} tries ({last})")


def _half_height(asset, scale: float, R: RotationMatrix) -> float:
    """Half the vertical extent of the asset's bounding box after rotation R (approx.)."""
    ext = np.asarray(asset.extents) * scale / 2
    return float(np.abs(R.matrix()) @ ext @ np.array([0, 0, 1.0]))


def _advance_removing_fallen(world, duration: float, chunk: float = 0.2) -> None:
    """Advances in chunks, parking objects that roll off the table before they fall far."""
    t_end = world.time + duration
    while world.time < t_end - 1e-9:
        world.advance(min(chunk, t_end - world.time))
        world.remove_fallen()


def _place_single(world, assets, scales, config, rng):
    size = config.world.workspace_size
    R = RotationMatrix.MakeZRotation(rng.uniform(0, 2 * np.pi))
    z = _half_height(assets[0], scales[0], R) + 0.002
    world.place_object(0, RigidTransform(R, [size / 2, size / 2, z]))
    world.advance(config.settle_time)


def _place_pile(world, assets, scales, config, rng):
    """VGN's pile: drop objects one by one from a box above the workspace centre."""
    size = config.world.workspace_size
    for i in range(len(assets)):
        R = _random_rotation(rng)
        xy = size / 2 + rng.uniform(-size / 10, size / 10, 2)
        # Spawn above everything already there: overlapping spawns eject objects.
        top = max([0.0] + [world.object_pose(j).translation()[2]
                           + max(assets[j].extents) * scales[j] / 2
                           for j in range(i) if not world.is_removed(j)])
        z = max(0.05, top + 0.01) + _half_height(assets[i], scales[i], R)
        world.place_object(i, RigidTransform(R, [xy[0], xy[1], z]))
        _advance_removing_fallen(world, 0.6)
    _advance_removing_fallen(world, config.settle_time)


def _place_packed(world, assets, scales, config, rng):
    """VGN's packed: upright objects at random positions, rejected when they collide."""
    size = config.world.workspace_size
    for i in range(len(assets)):
        placed = False
        for _ in range(config.packed_tries):
            R = RotationMatrix.MakeZRotation(rng.uniform(0, 2 * np.pi))
            xy = rng.uniform(0.08 * size, 0.92 * size, 2)
            z = _half_height(assets[i], scales[i], R) + 0.002
            world.place_object(i, RigidTransform(R, [xy[0], xy[1], z]))
            if not _object_collides(world, i):
                placed = True
                break
        if not placed:
            world.remove_object(i)
    _advance_removing_fallen(world, config.settle_time)


def _object_collides(world, i: int) -> bool:
    """Whether object i penetrates another (not yet removed) object."""
    query = world.plant.get_geometry_query_input_port().Eval(world.plant_context)
    mine = set(world.plant.GetCollisionGeometriesForBody(world.object_bodies[i]))
    others = {g: j for g, j in world._object_geometry.items() if j != i and not world.is_removed(j)}
    for pair in query.ComputePointPairPenetration():
        a, b = pair.id_A, pair.id_B
        if (a in mine and b in others) or (b in mine and a in others):
            return True
    return False


def _check_physics(world) -> None:
    """Raises SceneError when an object was ejected or the state is not finite."""
    for i in range(len(world.object_bodies)):
        if world.is_removed(i):
            continue
        p = world.object_pose(i).translation()
        v = world.plant.EvalBodySpatialVelocityInWorld(world.plant_context,
                                                       world.object_bodies[i])
        # Falling off the table is "left the workspace" (removed by the caller); flying up
        # or non-finite states are solver failures.
        speed = np.linalg.norm(v.translational())
        if not np.all(np.isfinite(p)) or p[2] > 2.0 or (p[2] > -0.05 and speed > 5.0):
            raise SceneError(f"object {i} misbehaved (position {p}, speed "
                             f"{np.linalg.norm(v.translational()):.2f} m/s)")
