"""What a network was shown where a round ended with no grasp: the state replayed, its
candidates before the checks, the objects left and whether they were graspable.

    MISCGRASP_OBJECTS_ROOT=../shared/objects .venv/bin/python benchmarks/no_grasp_states.py \
        --name no_grasp_states_validation \
        out/calibrated_s23/tune/pile-pile-val/miscgrasp-skip-infonce-all+checked-low

A run of ``evaluate --threshold 0.05 --max-grasps 1`` read at ``--threshold`` T (default:
the run's own) ends with no grasp at the first call whose passing grasp scores below T —
that state is the attempt's recorded ``scene_before`` — or, where even the run found nothing,
after its last attempt: that state is rebuilt by executing the last recorded grasp from its
``scene_before`` (at rest there: a replay, close to the round's own) and letting the
objects settle. Each state
is observed by the run's cameras and given to the run's network with the run's detection:

* the candidates at T after non-maximum suppression, before any check: where they lie (the
  palm's height above the table, how far from the nearest object left) and which check
  rejected them (the funnel: table, gripper sweep / yaw, table after);
* each object left: the best smoothed quality within 3 cm of it (the network's own view of
  it), its height, and whether the top-down heuristic's first grasp on the state succeeds
  (an object a 1 ms heuristic lifts is one the network could have).

Writes ``benchmarks/results/<name>.md`` / ``.csv`` (one row a state) and ``<name>_objects``
(one row an object left).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402
from detection_precision import _run_experiment  # noqa: E402

from miscgrasp_drake.errors import UserError  # noqa: E402
from miscgrasp_drake.evaluation.clutter_removal import load_rounds  # noqa: E402
from miscgrasp_drake.evaluation.threshold_sweep import run_threshold  # noqa: E402
from miscgrasp_drake.grasp_protocol import StopReason  # noqa: E402

#: objects within this distance (m, horizontal) of a voxel count as "near" it
NEAR = 0.03


def no_grasp_states(logs, threshold: float) -> list[tuple[int, object, bool]]:
    """(round index, the attempt whose ``scene_before`` starts the state — None: the round's
    initial scene —, whether the state is *after* that attempt) for every round of ``logs``
    that ends with no grasp at ``threshold``."""
    out = []
    for log in logs:
        below = next((a for a in log.attempts if a.quality < threshold), None)
        if below is not None:
            out.append((log.round_index, below, False))
        elif log.end_reason == StopReason.NO_GRASP.value:
            out.append((log.round_index, log.attempts[-1] if log.attempts else None, True))
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a low-threshold `evaluate` run folder")
    ap.add_argument("--threshold", type=float, default=None,
                    help="read the run at this threshold (default: the run's own)")
    ap.add_argument("--rounds", type=int, default=None, help="the first N rounds only")
    ap.add_argument("--name", default="no_grasp_states")
    args = ap.parse_args(argv)
    if not (args.run / "run.json").is_file():
        raise SystemExit(f"no_grasp_states: {args.run} is not a run folder (no run.json)")
    try:
        states, objects = replay(args.run, args.threshold, args.rounds)
    except UserError as e:
        raise SystemExit(f"no_grasp_states: {e}") from None
    if not states:
        print(f"{args.run}: no round ends with no grasp")
        return 0
    write_table(args.name, "No-grasp states replayed: what detection was shown", states,
                notes=__doc__.split("\n\n", 2)[2].strip() + f"\n\nRun: `{args.run}`.")
    write_table(f"{args.name}_objects", "The objects left in the no-grasp states", objects,
                notes=f"See `{args.name}.md`.")
    return 0


def replay(run_dir: Path, threshold: float | None, rounds: int | None):
    from miscgrasp_drake.evaluation.clutter_removal import SimEnv
    from miscgrasp_drake.geometry import Grasp
    from miscgrasp_drake.learning import grasp_checks
    from miscgrasp_drake.learning.detection import DetectionOptions, process, select
    from miscgrasp_drake.learning.inference import (
        detect_gripper_grasps,
        gripper_band_dilation,
    )
    from miscgrasp_drake.objects.registry import load_object_set
    from miscgrasp_drake.planning import NetworkPlanner, TopDownPlanner
    from miscgrasp_drake.sim.scene import SceneDescription
    from miscgrasp_drake.sim.world import GraspWorld

    exp, meta = _run_experiment(run_dir)
    cfg = meta["planner_config"]
    detection = DetectionOptions(**cfg["detection"])
    t = run_threshold(run_dir) if threshold is None else float(threshold)
    planner = NetworkPlanner(cfg["checkpoint"], threshold=t, detection=detection)
    heuristic = TopDownPlanner(table_clearance=0.005)
    logs = load_rounds(run_dir)[:rounds]
    state_rows, object_rows = [], []
    for round_index, attempt, after in no_grasp_states(logs, t):
        log = next(g for g in logs if g.round_index == round_index)
        start = log.scene if attempt is None else attempt.scene_before
        scene = SceneDescription.from_json(json.dumps(start))
        assets = [load_object_set(o.set_name)[o.name].load() for o in scene.objects]
        world = GraspWorld(scene, assets, exp.world, renderer=True)
        env = SimEnv(world, scene, exp, meta["tsdf_backend"], seed=log.scene_seed)
        world.set_object_poses(scene)
        env.observations = 0 if attempt is None else attempt.index
        if after and attempt is not None:  # the state the run's last grasp left
            g = Grasp.from_quaternion(attempt.quaternion_xyzw, attempt.position,
                                      attempt.width, attempt.quality)
            env.execute(g)
            env.observations = attempt.index + 1
        obs = env.observe(planner.resolution, planner.truncation_voxels)
        # The network once: the run's detection (with its funnel) and the candidates before
        # the checks both read these volumes.
        q, rot, width = planner.volumes(obs)
        gripper = planner.gripper
        funnel: dict = {}
        kept = detect_gripper_grasps(q, rot, width, obs.tsdf, obs.workspace, threshold=t,
                                     truncation_voxels=planner.truncation_voxels,
                                     gripper=gripper, options=detection, funnel=funnel)
        dil = gripper_band_dilation(obs.workspace.voxel_size, planner.truncation_voxels,
                                    gripper.finger_depth)
        qs, rs, ws_ = process(q, np.moveaxis(rot, -1, 0), width, tsdf=obs.tsdf,
                              max_width=gripper.max_opening, band_dilation=dil)
        candidates = select(qs, rs, ws_, workspace=obs.workspace, threshold=t)
        table_z = float(obs.workspace.origin[2])
        left = world.objects_in_workspace()
        poses = world.object_poses()
        positions = np.array([poses[i][0] for i in left]).reshape(-1, 3)
        cand_p = np.array([c.position for c in candidates]).reshape(-1, 3)
        nearest = (np.linalg.norm(cand_p[:, None, :2] - positions[None, :, :2], axis=-1)
                   .min(1) if len(left) and len(candidates) else np.full(len(candidates),
                                                                          np.nan))
        low = (grasp_checks.below_table(candidates, table_z, detection.table_clearance
                                        or 0.0, gripper) if candidates else np.zeros(0, bool))
        top_down = heuristic(obs)
        td_success = (bool(env.lookahead(top_down[0]).success) if top_down else None)
        state_rows.append({
            "round": round_index, "state": ("initial" if attempt is None else
                                            f"{'after' if after else 'before'} {attempt.index}"),
            "objects left": len(left),
            "candidates": len(candidates),
            "near an object %": (round(100 * float(np.mean(nearest < NEAR)), 1)
                                 if len(candidates) else ""),
            "palm height (median, cm)": (round(100 * float(np.median(cand_p[:, 2] - table_z)),
                                               1) if len(candidates) else ""),
            "fingers below table %": (round(100 * float(np.mean(low)), 1)
                                      if len(candidates) else ""),
            "rejected table": funnel.get("rejected_table", ""),
            "rejected gripper": funnel.get("rejected_gripper", ""),
            "rejected table after": funnel.get("rejected_table_after", ""),
            "kept": funnel.get("kept", len(kept)),
            "top-down first grasp": {None: "none", True: "success", False: "failure"}[
                td_success]})
        ijk = np.argwhere(np.ones_like(qs, dtype=bool))
        xyz = obs.workspace.voxel_to_world(ijk.astype(float))
        for i, p in zip(left, positions, strict=True):
            near = np.linalg.norm(xyz[:, :2] - p[:2], axis=1) < NEAR
            o = scene.objects[i]
            object_rows.append({
                "round": round_index, "object": o.name,
                "height of centre (cm)": round(100 * float(p[2] - table_z), 1),
                "best quality near it": round(float(qs[tuple(ijk[near].T)].max()), 3)
                if near.any() else "",
                "best raw quality near it": round(float(q[tuple(ijk[near].T)].max()), 3)
                if near.any() else ""})
        print(f"round {round_index}: {len(left)} left, {len(candidates)} candidates, "
              f"kept {funnel.get('kept')}, top-down {td_success}", flush=True)
    return state_rows, object_rows


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
