"""Precision of each network's own picks on held-out scenes, judged by physics.

    .venv/bin/python benchmarks/detection_precision.py --data data/heldout_pile,data/heldout_packed \
        models/checkpoints/miscgrasp_skip_40.safetensors \
        models/checkpoints/miscgrasp_paper_cells_40.safetensors

Average precision on held-out labels (``heldout_validation.py``) ranks the grasps the
generator sampled; a benchmark executes the grasps the *network* picks over the whole volume,
including voxels no label ever covered. This script closes that gap without the cost of
clutter-removal rounds: per held-out scene it runs the benchmark's planner (the checkpoint's
checked detection and threshold, ``--max-grasps`` kept) on the scene's stored volume, then
executes each kept grasp from the settled scene under the benchmark's grasp protocol (VGN's
clutter-removal rule) and records whether it lifts an object. Scenes are the first state of
a round (every object present). Rebuilding the held-out sets with ``dataset rebuild
--observation paper`` gives the volumes the benchmark's own cameras see; the generator's
volumes and those side by side separate a network's picking from its camera shift.

Per checkpoint: scenes with a grasp, precision of the first grasp and of all kept grasps
(95 % bootstrap over scenes), the first grasp's mean quality, detection seconds a scene; the
first two checkpoints' paired difference of first-grasp precision over the scenes both
picked in. Writes ``benchmarks/results/<name>.md`` / ``.csv`` (``--name``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402

from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.dataset_format import read_metadata
from miscgrasp_drake.evaluation.metrics import bootstrap_interval, paired_difference
from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.learning.detection import DetectionOptions
from miscgrasp_drake.planning import NetworkPlanner, Observation, tsdf_surface


def scenes_of(root: Path) -> list[tuple[str, Path]]:
    """(scene id, volume file) of every scene of a generated or rebuilt dataset folder."""
    return [(p.stem, p) for p in sorted((root / "scenes").glob("*.npz"))]


def picks(planner: NetworkPlanner, roots: list[Path], objects_root: str | None,
          scenes: int | None = None) -> list[dict]:
    """One row per scene: the planner's kept grasps executed from the settled scene."""
    from miscgrasp_drake.datagen.compact import _world_for
    from miscgrasp_drake.evaluation.experiments import benchmark_grasp_protocol
    from miscgrasp_drake.sim.scene import SceneDescription
    from miscgrasp_drake.sim.trial import execute_grasp

    protocol = benchmark_grasp_protocol()
    rows = []
    for root in roots:
        config = DataGenConfig.from_dict(read_metadata(root)["config"])
        ws = Workspace(size=config.workspace_size, resolution=config.resolution)
        for sid, volume in scenes_of(root)[:scenes]:
            tsdf = np.load(volume)["tsdf"]
            points, normals = tsdf_surface(tsdf, ws)
            t0 = time.perf_counter()
            grasps, quality = planner.detect(Observation(tsdf, points, normals, ws))
            seconds = time.perf_counter() - t0
            scene = SceneDescription.from_json((root / "scenes" / f"{sid}.json").read_text())
            world, _ = _world_for(scene, config, objects_root, renderer=False)
            outcomes = []
            for g in grasps:
                world.set_object_poses(scene)  # every grasp from the settled scene
                outcomes.append(execute_grasp(world, g, protocol).success)
            rows.append({"dataset": root.name, "scene": sid, "grasps": len(grasps),
                         "successes": int(sum(outcomes)),
                         "first": (int(outcomes[0]) if outcomes else None),
                         "first_quality": (float(grasps[0].quality) if grasps else None),
                         "seconds": seconds})
    return rows


def _run_experiment(run_dir: Path):
    """The experiment a benchmark run ran (its ``run.json``), rebuilt and checked field by
    field against the record."""
    import dataclasses as dc

    from miscgrasp_drake.evaluation.experiments import (
        EVALUATION_PROTOCOLS,
        PAPER_EXPERIMENTS,
        custom_experiment,
        protocol_experiment,
        validation_experiment,
    )

    meta = json.loads((run_dir / "run.json").read_text())
    e = meta["experiment"]
    protocol = EVALUATION_PROTOCOLS[e["protocol"]]
    base = e["name"].removesuffix(protocol.suffix) if protocol.suffix else e["name"]
    if base.endswith("-val"):
        exp = validation_experiment(base.removesuffix("-val"), e["protocol"])
    elif base in PAPER_EXPERIMENTS:
        exp = protocol_experiment(base, e["protocol"])
    else:  # `evaluate --scene --objects`
        exp = custom_experiment(e["scene_type"], e["objects"][0], count=e["object_count"],
                                scale=e["scale"]["mode"], rounds=e["rounds"], name=e["name"],
                                max_consecutive_failures=e["trial"]["max_consecutive_failures"])
        exp = exp.replace(rig=protocol.rig, intrinsics=protocol.intrinsics,
                          depth_noise=protocol.depth_noise, protocol=protocol.name)
    exp = exp.replace(trial=dc.replace(
        exp.trial, allow_approach_contact=bool(e["trial"]["allow_approach_contact"])),
        rescan=bool(e.get("rescan", False)))
    rebuilt = json.loads(json.dumps(exp.to_dict()))
    for field in set(rebuilt) - set(e):  # fields newer than the run, at their defaults
        rebuilt.pop(field)
    if rebuilt != e:
        raise SystemExit(f"{run_dir}: its experiment could not be rebuilt from run.json")
    return exp, meta


def picks_on_states(planner: NetworkPlanner, run_dirs: list[Path], objects_root: str | None,
                    rounds: int | None, every: int) -> list[dict]:
    """One row per replayed state: the states before every ``every``-th attempt of the first
    ``rounds`` rounds of benchmark runs, observed by the run's cameras as the round saw them;
    the planner's kept grasps executed from each state (the state restored after each)."""
    from miscgrasp_drake.datagen.pipeline import _object_set
    from miscgrasp_drake.evaluation.clutter_removal import SimEnv, load_rounds
    from miscgrasp_drake.sim.scene import SceneDescription
    from miscgrasp_drake.sim.world import GraspWorld

    rows = []
    for run_dir in run_dirs:
        exp, meta = _run_experiment(run_dir)
        for log in load_rounds(run_dir)[:rounds]:
            world = env = None
            for a in log.attempts[::every]:
                scene = SceneDescription.from_json(json.dumps(a.scene_before))
                if world is None:  # one world a round: the same objects in every state
                    assets = [_object_set(o.set_name, objects_root)[o.name].load()
                              for o in scene.objects]
                    world = GraspWorld(scene, assets, exp.world, renderer=True)
                    env = SimEnv(world, scene, exp, meta["tsdf_backend"], seed=log.scene_seed)
                world.set_object_poses(scene)
                env.observations = a.index  # the round's noise draw for this observation
                obs = env.observe(planner.resolution, planner.truncation_voxels)
                t0 = time.perf_counter()
                grasps, _ = planner.detect(obs)
                seconds = time.perf_counter() - t0
                outcomes = [env.lookahead(g).success for g in grasps]
                rows.append({"dataset": f"{run_dir.parent.name}/{run_dir.name}",
                             "scene": f"round {log.round_index} attempt {a.index}",
                             "objects": a.objects_before, "grasps": len(grasps),
                             "successes": int(sum(outcomes)),
                             "first": (int(outcomes[0]) if outcomes else None),
                             "first_quality": (float(grasps[0].quality) if grasps else None),
                             "seconds": seconds})
    return rows


def summary(name: str, rows: list[dict]) -> dict:
    picked = [r for r in rows if r["grasps"]]
    first = bootstrap_interval([r["first"] for r in picked]).scaled(100)
    kept = bootstrap_interval([r["successes"] for r in picked],
                              [r["grasps"] for r in picked]).scaled(100)
    return {"checkpoint": name, "scenes": len(rows),
            "with a grasp (%)": round(100 * len(picked) / max(1, len(rows)), 1),
            "first grasp precision (%)": first.format(1),
            "all kept grasps precision (%)": kept.format(1),
            "grasps kept": sum(r["grasps"] for r in picked),
            "first grasp quality (mean)": round(float(np.mean(
                [r["first_quality"] for r in picked])), 3) if picked else float("nan"),
            "detection s / scene": round(float(np.mean([r["seconds"] for r in rows])), 2)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", help="checkpoint files or run directories")
    source = ap.add_mutually_exclusive_group(required=True)
    source.add_argument("--data",
                        help="held-out dataset folders (generated or rebuilt), comma-separated")
    source.add_argument("--states",
                        help="benchmark run folders (`miscgrasp evaluate --out`), "
                             "comma-separated: replay the states their rounds met")
    ap.add_argument("--rounds", type=int, default=None,
                    help="with --states: the first N rounds of each run (default: all)")
    ap.add_argument("--every", type=int, default=1,
                    help="with --states: the state before every K-th attempt (default 1)")
    ap.add_argument("--max-grasps", type=int, default=3,
                    help="grasps kept and executed per scene, best first (default %(default)s)")
    ap.add_argument("--threshold", type=float, default=None,
                    help="detection threshold for every checkpoint (default: each "
                         "checkpoint's checked-detection threshold)")
    ap.add_argument("--scenes", type=int, default=None,
                    help="only the first N scenes of each folder (default: all)")
    ap.add_argument("--objects-root", default=None,
                    help="root of the object sets (default: $MISCGRASP_OBJECTS_ROOT)")
    ap.add_argument("--name", default="detection_precision",
                    help="result file name under benchmarks/results/ (default %(default)s)")
    args = ap.parse_args()
    roots = [Path(d) for d in (args.data or args.states).split(",")]
    if args.data:
        missing = [str(r) for r in roots if not (r / "scenes").is_dir()]
        if missing:
            ap.error(f"not a dataset folder (no scenes/): {', '.join(missing)}")
    else:
        missing = [str(r) for r in roots if not (r / "run.json").is_file()]
        if missing:
            ap.error(f"not a benchmark run folder (no run.json): {', '.join(missing)}")
    detection = DetectionOptions.checked(max_grasps=args.max_grasps)
    per_checkpoint = {}
    for ckpt in args.checkpoints:
        planner = NetworkPlanner(ckpt, detection=detection, threshold=args.threshold)
        rows = (picks(planner, roots, args.objects_root, args.scenes) if args.data else
                picks_on_states(planner, roots, args.objects_root, args.rounds, args.every))
        per_checkpoint[Path(ckpt).stem] = (planner.threshold, rows)
        print(json.dumps(summary(Path(ckpt).stem, rows)), flush=True)
    table = []
    for name, (threshold, rows) in per_checkpoint.items():
        table.append({**summary(name, rows), "threshold": round(float(threshold), 2)})
    names = list(per_checkpoint)
    where = (f"Scenes: {args.data} (first state of each, every object present)" if args.data
             else f"States: those before every {args.every}. attempt of "
                  f"{'all' if args.rounds is None else f'the first {args.rounds}'} rounds of "
                  f"{args.states}, observed by the run's cameras")
    notes = [f"{where}; the checked detection keeping at most {args.max_grasps} grasps; each "
             "executed from the state under the benchmark's grasp protocol. In brackets: 95 % "
             "percentile bootstrap over scenes (states)."]
    if len(names) >= 2:
        a, b = (per_checkpoint[n][1] for n in names[:2])
        both = [(x["first"], y["first"]) for x, y in zip(a, b, strict=True)
                if x["grasps"] and y["grasps"]]
        if both:
            d = paired_difference([x for x, _ in both], None, [y for _, y in both], None)
            notes.append(f"Paired first-grasp precision {names[0]} − {names[1]} over the "
                         f"{len(both)} scenes both picked in: {d.scaled(100).format(1)} points.")
    notes.append("Reproduce: benchmarks/detection_precision.py "
                 + (f"--data {args.data}" if args.data else
                    f"--states {args.states} --every {args.every}"
                    + ("" if args.rounds is None else f" --rounds {args.rounds}"))
                 + f" --max-grasps {args.max_grasps}"
                 + ("" if args.threshold is None else f" --threshold {args.threshold}")
                 + ("" if args.scenes is None else f" --scenes {args.scenes}")
                 + ("" if args.name == "detection_precision" else f" --name {args.name}")
                 + " " + " ".join(args.checkpoints))
    write_table(args.name, "Each network's picks on held-out scenes, judged by physics", table,
                notes=" ".join(notes))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
