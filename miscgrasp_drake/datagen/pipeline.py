"""One scene of grasp data: build → render the rig → fuse → sample → pre-prune → trials → labels.

VGN's pipeline (Breyer et al. 2021) with the MISCGrasp changes (paper §III-B): object scale
relative to the gripper, six fused views, and the five-keypoint TSDF pre-pruning that drops
colliding candidates without a physics trial (``DataGenConfig.prune``).

Labels (VGN): a grasp point is tried at ``yaws`` orientations; it is positive if any yaw
succeeds, stored at the middle of the widest run of successful yaws with the opening
measured there. A pruned yaw counts as a failure. Negatives are stored at yaw 0 with the
maximum opening. Power vs pinch: the width across the fingers (measured opening for
positives, the observed surface's extent between the fingers otherwise) ≥
``pinch_width_fraction`` × max opening is a power grasp, else a pinch.

Everything random in scene ``i`` flows from :func:`scene_seed` ``(run seed, i)``.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import logging
import time

import numpy as np
from scipy.spatial.transform import Rotation

from miscgrasp_drake.datagen import candidates as cand
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.observation import RIG, protocol_views
from miscgrasp_drake.datagen.occupancy import sample_occupancy
from miscgrasp_drake.dataset_format import OUTCOME_CODES
from miscgrasp_drake.geometry import Grasp, GripperSpec, Workspace
from miscgrasp_drake.geometry.keypoints import tsdf_collision_mask
from miscgrasp_drake.seeds import derive_seed as scene_seed  # the seed of scene i

logger = logging.getLogger(__name__)



@dc.dataclass
class SceneResult:
    """What one scene produced (returned from workers; the driver writes it)."""

    index: int
    scene_id: str
    seed: int
    ok: bool
    reason: str = ""  # why the scene was skipped
    scene_json: str = ""
    arrays: dict = dc.field(default_factory=dict)  # the scene's .npz content
    rows: list = dc.field(default_factory=list)  # label dicts (dataset_format.ALL_COLUMNS)
    stats: dict = dc.field(default_factory=dict)


def scene_id(config: DataGenConfig, index: int) -> str:
    return f"{config.scene_type}_{index:06d}"


@functools.lru_cache(maxsize=8)
def _object_set(name: str, root: str | None):
    from miscgrasp_drake.objects.registry import load_object_set

    return load_object_set(name, root=root)


def _intrinsics(name: str):
    from miscgrasp_drake.perception.rigs import CameraIntrinsics

    if name not in ("d435", "vgn"):
        raise ValueError(f"unknown intrinsics {name!r} (d435, vgn)")
    return getattr(CameraIntrinsics, name)()


def scene_config(config: DataGenConfig):
    """The ``sim.scene_builders.SceneConfig`` of a data-generation config."""
    from miscgrasp_drake.sim.scene_builders import ScaleConfig, SceneConfig
    from miscgrasp_drake.sim.world import WorldConfig

    return SceneConfig(scene_type=config.scene_type, poisson_mean=config.poisson_mean,
                       min_objects=config.min_objects, max_objects=config.max_objects,
                       scale=ScaleConfig(mode=config.scale_mode),
                       settle_time=config.settle_time,
                       world=WorldConfig(workspace_size=config.workspace_size))


def scene_streams(seed: int) -> tuple[np.random.Generator, ...]:
    """The random streams of a scene: object set, rig, VGN points, occupancy, antipodal.

    Independent streams for each step, so adding a step later keeps the others; spawn(5)'s
    first four children are spawn(4)'s, so older datasets keep their streams. The compact
    dataset's rebuild draws the occupancy samples from the same stream.
    """
    return tuple(np.random.default_rng(s) for s in np.random.SeedSequence([seed, 1]).spawn(5))


@dc.dataclass
class PreparedScene:
    """A built, rendered and fused scene with its sampled candidates (before any trial)."""

    scene: object
    assets: list
    world: object
    arrays: dict
    points: np.ndarray  # high-res surface points (P, 3)
    positions: np.ndarray  # grasp positions (M, 3)
    depths: np.ndarray  # (M,)
    rotations: np.ndarray  # (M, yaws, 3, 3)
    pruned: np.ndarray  # (M, yaws) bool
    rng: np.random.Generator
    # Antipodal proposals (A of them; one orientation each).
    ap_positions: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    ap_rotations: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3, 3)))
    ap_depths: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    ap_pruned: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, dtype=bool))


def prepare_scene(config: DataGenConfig, index: int) -> PreparedScene:
    """Everything up to the trials. Raises ``SceneError`` / ``RuntimeError`` on bad physics."""
    from miscgrasp_drake.perception.rigs import RandomRig
    from miscgrasp_drake.perception.tsdf import fuse_views
    from miscgrasp_drake.sim.scene_builders import build_scene
    from miscgrasp_drake.sim.world import GraspWorld

    seed = scene_seed(config.seed, index)
    set_rng, rig_rng, grasp_rng, occ_rng, ap_rng = scene_streams(seed)
    set_name = config.object_sets[int(set_rng.integers(len(config.object_sets)))]
    objects = _object_set(set_name, config.objects_root)
    scene, assets = build_scene(objects, scene_config(config), seed,
                                scene_id=scene_id(config, index))
    world = GraspWorld(scene, assets, scene_config(config).world, renderer=True)
    world.set_object_poses(scene)

    ws = Workspace(size=config.workspace_size, resolution=config.resolution)
    ws_hi = ws.with_resolution(config.highres_resolution)
    K = _intrinsics(config.rig.intrinsics)
    r = config.rig
    rig = RandomRig(r.min_views, r.max_views, tuple(r.radius_range), tuple(r.polar_range),
                    r.target_height)
    poses = rig.poses(ws, rig_rng)
    depths = [world.render_depth(X, K) for X in poses]
    # The training volume and the high-resolution one (surface points, pruning), fused as
    # the rebuild fuses (datagen.compact): the two agree bit for bit.
    fuser = fuse_views(depths, K, poses, backend=config.tsdf_backend, workspace=ws,
                       truncation_voxels=config.truncation_voxels)
    fuser_hi = fuse_views(depths, K, poses, backend=config.tsdf_backend, workspace=ws_hi,
                          truncation_voxels=config.highres_truncation_voxels)
    grid = fuser.grid()
    pts, nrm = fuser_hi.point_cloud()
    m = config.surface_margin
    keep = ((pts[:, 0] > m) & (pts[:, 0] < ws.size - m) & (pts[:, 1] > m)
            & (pts[:, 1] < ws.size - m) & (pts[:, 2] > 0.005) & (pts[:, 2] < ws.size)
            & (np.linalg.norm(nrm, axis=1) > 0.5))
    pts, nrm = pts[keep], nrm[keep]

    spec = scene_config(config).world.gripper_spec
    positions, normals, depth = cand.sample_grasp_points(
        pts, nrm, config.grasp_points, grasp_rng, spec, depth_range=tuple(config.depth_range),
        normal_z_min=config.normal_z_min) if config.grasp_points else (
        np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    yaws = cand.yaw_angles(config.yaws)
    rotations = np.stack([cand.candidate_rotations(n, yaws) for n in normals]) if len(
        normals) else np.zeros((0, config.yaws, 3, 3))
    pruned = np.zeros(rotations.shape[:2], dtype=bool)
    ap_pos, ap_rot, ap_depth, _ = cand.sample_antipodal_grasps(
        pts, nrm, config.antipodal_grasps, ap_rng, spec)
    ap_pruned = np.zeros(len(ap_pos), dtype=bool)
    prune_grid, prune_ws = (grid, ws) if config.prune_grid == "train" else (
        fuser_hi.grid(), ws_hi)

    def collides(R, p):
        return tsdf_collision_mask(R, p, prune_grid, prune_ws, spec,
                                   finger_samples=config.prune_finger_samples,
                                   sweep_samples=config.prune_sweep_samples)

    if config.prune and len(positions):
        flat = collides(rotations.reshape(-1, 3, 3), np.repeat(positions, config.yaws, axis=0))
        pruned = flat.reshape(pruned.shape)
    if config.prune and len(ap_pos):
        ap_pruned = collides(ap_rot, ap_pos)

    if config.observation != RIG:  # the stored volume: the protocol's views, not the rig's
        depths, poses, K = protocol_views(config.observation, world, ws, seed)
        grid = fuse_views(depths, K, poses, backend=config.tsdf_backend, workspace=ws,
                          truncation_voxels=config.truncation_voxels).grid()
    arrays = {"tsdf": grid.astype(np.float32), **_camera_arrays(poses, K)}
    if config.save_depth:
        arrays["depth_images"] = np.stack([np.where(np.isfinite(d), d, 0.0) for d in depths]
                                          ).astype(np.float32)
    if config.occupancy_points > 0:
        arrays["occupancy_points"], arrays["occupancy"] = sample_occupancy(
            scene, assets, config.occupancy_points, ws.size, occ_rng)
    return PreparedScene(scene, assets, world, arrays, pts, positions, depth, rotations,
                         pruned, grasp_rng, ap_pos, ap_rot, ap_depth, ap_pruned)


def _camera_arrays(poses, K) -> dict[str, np.ndarray]:
    """The stored cameras of a volume: poses, VGN's extrinsics and the intrinsics."""
    X_TC = np.stack(poses).astype(np.float64)
    return {"X_TC": X_TC, "extrinsics": _vgn_extrinsics(X_TC),
            "intrinsics": np.array([K.width, K.height, K.fx, K.fy, K.cx, K.cy, K.depth_min,
                                    K.depth_max], dtype=np.float64),
            "K": K.K}


def _vgn_extrinsics(X_TC: np.ndarray) -> np.ndarray:
    """VGN's (n, 7) extrinsics: X_CT as quaternion xyzw then translation."""
    X_CT = np.linalg.inv(X_TC)
    return np.concatenate([Rotation.from_matrix(X_CT[:, :3, :3]).as_quat(), X_CT[:, :3, 3]],
                          axis=1)


def _trial(world, scene, R, p):
    from miscgrasp_drake.sim.trial import execute_grasp

    world.set_object_poses(scene)  # every trial starts from the settled scene
    return execute_grasp(world, Grasp(R, p))


def label_point(prep: PreparedScene, i: int, spec: GripperSpec,
                config: DataGenConfig) -> tuple[dict, int]:
    """Tries the unpruned yaws of grasp point ``i``; returns (label row, trials run)."""
    n_yaw = config.yaws
    codes, success, openings = [], np.zeros(n_yaw, bool), np.full(n_yaw, np.nan)
    trials = 0
    for k in range(n_yaw):
        if prep.pruned[i, k]:
            codes.append(OUTCOME_CODES["pruned"])
            continue
        res = _trial(prep.world, prep.scene, prep.rotations[i, k], prep.positions[i])
        trials += 1
        codes.append(OUTCOME_CODES[res.outcome.value])
        success[k] = res.success
        openings[k] = res.opening
    best = cand.widest_run_middle(success)
    k = 0 if best is None else best
    row = _label_row(prep, spec, config, prep.rotations[i, k], prep.positions[i],
                     best is not None, float(openings[k]), float(prep.depths[i]), k, codes,
                     bool(prep.pruned[i, k]), int(prep.pruned[i].sum()), trials, "vgn")
    return row, trials


def _label_row(prep, spec, config, R, p, label, opening, depth, k, codes, pruned, n_pruned,
               trials, proposal) -> dict:
    extent = cand.closing_extent(prep.points, R, p, spec)
    opening = opening if label else float("nan")
    across = opening if label else extent
    q = Rotation.from_matrix(R).as_quat()
    return {"qx": q[0], "qy": q[1], "qz": q[2], "qw": q[3], "x": p[0], "y": p[1], "z": p[2],
            "width": opening if label else spec.max_opening, "label": int(label),
            "grasp_type": "power" if across >= config.pinch_width_fraction * spec.max_opening
            else "pinch",
            "opening": opening, "extent": extent, "depth": depth, "yaw_index": k,
            "outcome": {v: n for n, v in OUTCOME_CODES.items()}[codes[k]],
            "outcomes": "".join(codes), "pruned": int(pruned), "n_pruned": n_pruned,
            "n_trials": trials, "proposal": proposal}


def label_antipodal(prep: PreparedScene, j: int, spec: GripperSpec,
                    config: DataGenConfig) -> tuple[dict, int]:
    """Label of antipodal proposal ``j``: its one trial, or a free negative when pruned."""
    R, p = prep.ap_rotations[j], prep.ap_positions[j]
    if prep.ap_pruned[j]:
        return _label_row(prep, spec, config, R, p, False, float("nan"),
                          float(prep.ap_depths[j]), 0, [OUTCOME_CODES["pruned"]], True, 1, 0,
                          "antipodal"), 0
    res = _trial(prep.world, prep.scene, R, p)
    return _label_row(prep, spec, config, R, p, res.success, float(res.opening),
                      float(prep.ap_depths[j]), 0, [OUTCOME_CODES[res.outcome.value]], False,
                      0, 1, "antipodal"), 1


def generate_scene(config: DataGenConfig, index: int) -> SceneResult:
    """Generates scene ``index``; physics failures give a skipped (``ok=False``) result."""
    from miscgrasp_drake.sim.scene_builders import SceneError

    t0, c0 = time.perf_counter(), time.process_time()
    sid, seed = scene_id(config, index), scene_seed(config.seed, index)
    try:
        prep = prepare_scene(config, index)
        spec = prep.world.config.gripper_spec
        pos, neg, trials = [], [], 0
        points_tried = 0
        for i in range(len(prep.positions)):
            row, n = label_point(prep, i, spec, config)
            trials += n
            points_tried += 1
            (pos if row["label"] else neg).append(row)
            if (config.stop_when_balanced and not config.keep_all
                    and len(pos) >= config.positives and len(neg) >= config.negatives):
                break
        ap_pos, ap_neg = [], []
        for j in range(len(prep.ap_positions)):
            row, n = label_antipodal(prep, j, spec, config)
            trials += n
            (ap_pos if row["label"] else ap_neg).append(row)
    except (SceneError, RuntimeError) as e:  # Drake reports diverged physics as RuntimeError
        logger.warning("scene %s skipped: %s", sid, e)
        return SceneResult(index, sid, seed, False, reason=f"{type(e).__name__}: {e}")
    if config.keep_all:
        rows = pos + neg + ap_pos + ap_neg
    else:
        rows = pos[:config.positives] + neg[:config.negatives] + ap_pos + ap_neg
    if not rows:
        return SceneResult(index, sid, seed, False, reason="no grasp candidates (empty cloud)")
    for r in rows:
        r["scene_id"] = sid
    stats = {"trials": trials, "points": points_tried,
             "candidates": points_tried * config.yaws + len(prep.ap_positions),
             "pruned": int(prep.pruned[:points_tried].sum()) + int(prep.ap_pruned.sum()),
             "antipodal": len(prep.ap_positions),
             "antipodal_positives": len(ap_pos), "positives": sum(
                 r["label"] for r in rows), "negatives": sum(1 - r["label"] for r in rows),
             "power": sum(r["grasp_type"] == "power" for r in rows),
             "seconds": time.perf_counter() - t0,
             # CPU time of this process (all its threads): core-seconds, robust to other
             # jobs sharing the machine, unlike the wall time above.
             "cpu_seconds": time.process_time() - c0}
    return SceneResult(index, sid, seed, True, scene_json=prep.scene.to_json(),
                       arrays=prep.arrays, rows=rows, stats=stats)


def audit_pruning(config: DataGenConfig, index: int, max_candidates: int = 40,
                  rng_seed: int = 0) -> dict:
    """Runs the physics trial on pruned candidates of scene ``index``.

    Returns ``{"pruned": n, "checked": k, "failed": f, "agreement": f / k}``: the fraction
    of checked pruned candidates whose trial indeed fails.
    """
    prep = prepare_scene(dc.replace(config, prune=True), index)
    ii, kk = np.nonzero(prep.pruned)
    order = np.random.default_rng(rng_seed).permutation(len(ii))[:max_candidates]
    failed = 0
    for j in order:
        res = _trial(prep.world, prep.scene, prep.rotations[ii[j], kk[j]],
                     prep.positions[ii[j]])
        failed += not res.success
    k = len(order)
    return {"pruned": int(len(ii)), "checked": k, "failed": failed,
            "agreement": failed / k if k else float("nan")}
