"""Time to detect one grasp, as the benchmark detects it: each checkpoint side by side on
the same settled piles, 1, 2 and 4 test-time turns, 1 and 2 threads, and two turns at once
(one thread each: the diagram's detection, ``GraspInference``), on each runtime (PyTorch,
and the network compiled by OpenVINO: ``learning.runtimes``).

    .venv/bin/python benchmarks/bench_detection.py models/checkpoints/vgn_40.safetensors \
        models/checkpoints/miscgrasp_skip_40.safetensors \
        models/checkpoints/miscgrasp_paper_cells_40.safetensors [--scenes 4] \
        [--runtimes torch,openvino]

One call is what a benchmark attempt costs the planner: the network on the six-view 40³ TSDF
(``inference.predict_volumes`` with the turns) and the checked detection down to the best
passing grasp (``detect_gripper_grasps`` with ``DetectionOptions.checked`` and
``max_grasps=1``, at the checkpoint's threshold for it). The scenes are settled 5-object
procedural piles (shipped objects: the script needs nothing from ``../shared``); every
configuration runs on every scene ``--repeats`` times after one warm-up call, the runtimes
taking turns call by call, and the table gives the median. Writes
``benchmarks/results/detection_time.{md,csv}``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import busy_cores  # noqa: E402
from _results import write_table  # noqa: E402

from miscgrasp_drake.errors import UserError  # noqa: E402
from miscgrasp_drake.evaluation.clutter_removal import SimEnv  # noqa: E402
from miscgrasp_drake.evaluation.experiments import ExperimentConfig  # noqa: E402
from miscgrasp_drake.learning.detection import DetectionOptions  # noqa: E402
from miscgrasp_drake.learning.runtimes import RUNTIMES, check_runtime  # noqa: E402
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


def same_grasp(a, b) -> bool:
    """Two detections' best grasps are one grasp: positions within 1 mm (a tenth of a voxel),
    orientations within 5°; or both found none."""
    if a is None or b is None:
        return a is None and b is None
    cos = (np.trace(a.rotation.T @ b.rotation) - 1) / 2
    return (np.linalg.norm(a.position - b.position) < 1e-3
            and np.degrees(np.arccos(np.clip(cos, -1, 1))) < 5)


def detection_times(path: Path, obs: list, turns: int, threads: int, turn_threads: int,
                    rows: dict[str, dict], repeats: int = 2,
                    agreement: dict[str, list] | None = None) -> dict[str, list[float]]:
    """Seconds of each observation's detection by the benchmark's planner (the checkpoint's
    threshold for checked detection) on each runtime of ``rows``, after a warm-up call each;
    fills the rows' architecture and threshold. With ``agreement`` (and ``torch`` among the
    runtimes), appends to ``agreement[rt]`` per observation whether the runtime's best grasp
    is PyTorch's, and the largest change of its quality volume from PyTorch's.

    The runtimes take turns call by call, ``repeats`` times over the observations: this
    machine's speed drifts by a third within minutes, and alternating puts the drift on every
    runtime alike."""
    planners = {rt: NetworkPlanner(str(path), threads=threads, turn_threads=turn_threads,
                                   detection=DetectionOptions.checked(turns=turns,
                                                                      max_grasps=1),
                                   runtime=rt) for rt in rows}
    for planner in planners.values():
        planner.detect(obs[0])  # warm-up (the network's loading, a runtime's compilation)
    times: dict[str, list[float]] = {rt: [] for rt in rows}
    for k, o in enumerate(obs * repeats):
        found = {}
        for rt, planner in planners.items():
            t = time.perf_counter()
            found[rt] = planner.detect(o)
            times[rt].append(time.perf_counter() - t)
        if agreement is not None and "torch" in found and k < len(obs):
            best = {rt: (g[0] if g else None) for rt, (g, _) in found.items()}
            for rt, (_, q) in found.items():
                agreement.setdefault(rt, []).append(
                    (same_grasp(best[rt], best["torch"]),
                     float(np.abs(q - found["torch"][1]).max())))
    for rt, planner in planners.items():
        rows[rt].setdefault("architecture", planner.net_config.architecture)
        rows[rt].setdefault("threshold", planner.threshold)
        rows[rt].setdefault("precision", planner.precision)
    return times


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--threads", default=",".join(map(str, THREADS)),
                    help="comma-separated thread counts (default: %(default)s; 1 alone when "
                         "another job holds a core)")
    ap.add_argument("--runtimes", default=",".join(RUNTIMES),
                    help="comma-separated runtimes (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=2,
                    help="times each scene is detected per configuration (default: %(default)s)")
    args = ap.parse_args()
    threads_list = [int(t) for t in args.threads.split(",") if t]
    runtimes = [r for r in args.runtimes.split(",") if r]
    for c in args.checkpoints:
        if not c.is_file():
            raise SystemExit(f"no checkpoint {c}")
    for r in runtimes:
        try:
            check_runtime(r, "--runtimes")
        except UserError as e:
            raise SystemExit(str(e)) from None
    obs = observations(args.scenes)
    busy = busy_cores()
    rows = []
    for path in args.checkpoints:
        by_runtime = {rt: {"checkpoint": path.stem, "runtime": rt} for rt in runtimes}
        agreement: dict[str, list] = {}
        for threads in threads_list:
            for turns in TURNS:
                # Intra-op threads, and (several threads, several turns) the turns side by
                # side on one thread each: the grasps of one thread.
                ways = [(threads, 1, f"{threads} thr")]
                if threads > 1 and turns > 1:
                    ways.append((1, threads, f"{threads} turns at once"))
                for intra, turn_threads, label in ways:
                    times = detection_times(path, obs, turns, intra, turn_threads, by_runtime,
                                            args.repeats, agreement)
                    for rt, row in by_runtime.items():
                        row[f"{turns} turn{'s' * (turns > 1)}, {label} (s)"] = (
                            statistics.median(times[rt]))
        for rt, row in by_runtime.items():
            if rt in agreement:
                hits = [same for same, _ in agreement[rt]]
                row["PyTorch's best grasp"] = f"{sum(hits)}/{len(hits)}"
                row["max |Δ quality|"] = max(d for _, d in agreement[rt])
        rows.extend(by_runtime.values())
    busy_text = "an unknown share" if busy is None else f"{busy:.1f}"
    notes = (f"One call: predict_volumes with the turns, then the checked detection down to "
             f"the best passing grasp at the checkpoint's threshold. 'N thr': N intra-op "
             f"threads; 'N turns at once': the turns side by side, one thread each "
             f"(predict_volumes' turn_threads; the grasps of one thread, the diagram's "
             f"default; on OpenVINO, streams of one thread). 'openvino': the network compiled "
             f"by OpenVINO (learning.runtimes; the same grasps up to float32 rounding); "
             f"'openvino-bf16': compiled to bfloat16 where the CPU has it ('precision' says "
             f"what it ran). 'PyTorch's best grasp': of every configuration's first pass over "
             f"the scenes, how often the runtime's best grasp is PyTorch's (within 1 mm and "
             f"5°); 'max |Δ quality|': the largest change of a quality (sigmoid) from "
             f"PyTorch's. The "
             f"scenes: {len(obs)} settled 5-object procedural piles (six-view 40³ TSDF), each "
             f"detected {args.repeats} times; the median after a warm-up, the runtimes' calls "
             f"alternating (the machine's speed drifts; alternating puts it on all alike). "
             f"Other work kept {busy_text} of the {os.cpu_count()} cores busy when "
             f"the timing started (a loaded machine slows every row; compare rows of one "
             f"run). "
             f"Reproduce: .venv/bin/python benchmarks/bench_detection.py CHECKPOINT ...")
    write_table("detection_time", "Time to detect one grasp", rows, notes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
