"""Time to detect one grasp, as the benchmark detects it: each checkpoint side by side on
the same settled piles, 1, 2 and 4 test-time turns, 1 and 2 threads, and two turns at once
(one thread each: the diagram's detection, ``GraspInference``).

    .venv/bin/python benchmarks/bench_detection.py models/checkpoints/vgn_40.safetensors \
        models/checkpoints/miscgrasp_skip_40.safetensors \
        models/checkpoints/miscgrasp_paper_cells_40.safetensors [--scenes 4]

One call is what a benchmark attempt costs the planner: the network on the six-view 40³ TSDF
(``inference.predict_volumes`` with the turns) and the checked detection down to the best
passing grasp (``detect_gripper_grasps`` with ``DetectionOptions.checked`` and
``max_grasps=1``, at the checkpoint's threshold for it). The scenes are settled 5-object
procedural piles (shipped objects: the script needs nothing from ``../shared``); every
configuration runs on every scene after one warm-up call, and the table gives the median.
Writes ``benchmarks/results/detection_time.{md,csv}``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import busy_cores  # noqa: E402
from _results import write_table  # noqa: E402

from miscgrasp_drake.evaluation.clutter_removal import SimEnv  # noqa: E402
from miscgrasp_drake.evaluation.experiments import ExperimentConfig  # noqa: E402
from miscgrasp_drake.learning.detection import DetectionOptions  # noqa: E402
from miscgrasp_drake.objects.registry import load_object_set  # noqa: E402
from miscgrasp_drake.planning import NetworkPlanner  # noqa: E402
from miscgrasp_drake.sim.scene_builders import SceneConfig, SceneError, build_scene  # noqa: E402
from miscgrasp_drake.sim.world import GraspWorld  # noqa: E402

TURNS = (1, 2, 4)
THREADS = (1, 2)


def observations(count: int):
    """Six-view TSDFs of ``count`` settled procedural piles (seeds 0, 1, …; a pile that
    does not settle is skipped)."""
    exp = ExperimentConfig(name="detection-time", objects=("procedural",), object_count=5)
    objects = load_object_set("procedural")
    out, seed = [], 0
    while len(out) < count:
        try:
            scene, assets = build_scene(objects, SceneConfig(scene_type="pile", fixed_count=5),
                                        seed=seed)
        except SceneError:
            seed += 1
            continue
        world = GraspWorld(scene, assets, exp.world, renderer=True)
        world.set_object_poses(scene)
        out.append(SimEnv(world, scene, exp).observe(40, 4.0))
        seed += 1
    return out


def detection_times(path: Path, obs: list, turns: int, threads: int, turn_threads: int,
                    row: dict) -> list[float]:
    """Seconds of each observation's detection by the benchmark's planner (the checkpoint's
    threshold for checked detection), after a warm-up call; fills the row's architecture and
    threshold."""
    planner = NetworkPlanner(str(path), threads=threads, turn_threads=turn_threads,
                             detection=DetectionOptions.checked(turns=turns, max_grasps=1))
    planner.detect(obs[0])  # warm-up (and the network's loading)
    times = []
    for o in obs:
        t = time.perf_counter()
        planner.detect(o)
        times.append(time.perf_counter() - t)
    row.setdefault("architecture", planner.net_config.architecture)
    row.setdefault("threshold", planner.threshold)
    return times


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--threads", default=",".join(map(str, THREADS)),
                    help="comma-separated thread counts (default: %(default)s; 1 alone when "
                         "another job holds a core)")
    args = ap.parse_args()
    threads_list = [int(t) for t in args.threads.split(",") if t]
    for c in args.checkpoints:
        if not c.is_file():
            raise SystemExit(f"no checkpoint {c}")
    obs = observations(args.scenes)
    busy = busy_cores()
    rows = []
    for path in args.checkpoints:
        row: dict = {"checkpoint": path.stem}
        for threads in threads_list:
            for turns in TURNS:
                # Intra-op threads, and (several threads, several turns) the turns side by
                # side on one thread each: the grasps of one thread.
                ways = [(threads, 1, f"{threads} thr")]
                if threads > 1 and turns > 1:
                    ways.append((1, threads, f"{threads} turns at once"))
                for intra, turn_threads, label in ways:
                    row[f"{turns} turn{'s' * (turns > 1)}, {label} (s)"] = statistics.median(
                        detection_times(path, obs, turns, intra, turn_threads, row))
        rows.append(row)
    busy_text = "an unknown share" if busy is None else f"{busy:.1f}"
    notes = (f"One call: predict_volumes with the turns, then the checked detection down to "
             f"the best passing grasp at the checkpoint's threshold. 'N thr': N intra-op "
             f"threads; 'N turns at once': the turns side by side, one thread each "
             f"(predict_volumes' turn_threads; the grasps of one thread, the diagram's "
             f"default). The scenes: {len(obs)} settled 5-object procedural piles (six-view 40³ TSDF); median over the scenes after a "
             f"warm-up. Other work kept {busy_text} of the {os.cpu_count()} cores busy when "
             f"the timing started (a loaded machine slows every row; compare rows of one "
             f"run). "
             f"Reproduce: .venv/bin/python benchmarks/bench_detection.py CHECKPOINT ...")
    write_table("detection_time", "Time to detect one grasp", rows, notes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
