"""Wrist-camera scan vs the three fixed cameras: grasp outcomes on the same seeds, and the
time a scan costs.

    .venv/bin/python benchmarks/bench_wrist_scan.py [--seeds 6] [--objects 3]

Each seed's 3-object procedural pile is cleared twice by the closed loop with the scenario's
checkpoint (the released VGN): once fusing the fixed cameras (``grasping.cameras``), once
scanning with the wrist camera alone (``grasping.wrist_scan: {}``, six views). Both with
synchronous perception, so the outcomes differ only by the observation. The scan's cost is
the simulated and wall time from the start of a round to its first grasp decision (the move
from the home pose, every view's settle and fuse, and inference), seed 0.
"""

from __future__ import annotations

import argparse
import time

from _closed_loop import round_rows
from _results import write_table
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from miscgrasp_drake.closed_loop import build_declutter_diagram
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene

MODES = {"fixed cameras (3)": "", "wrist scan (6 views)": "grasping: {wrist_scan: {}}"}


def first_decision(scenario, scene, assets, net) -> tuple[float, float]:
    """(sim s, wall s) from the start of a round to its first grasp decision."""
    h = build_declutter_diagram(scenario, scene, assets, net=net)
    sim = Simulator(h.diagram)
    ApplySimulatorConfig(scenario.simulator_config, sim)
    ctx = h.executive.GetMyContextFromRoot(sim.get_mutable_context())
    start = time.perf_counter()
    sim.Initialize()
    t = 0.0
    while not h.executive.state(ctx).attempts_log and t < 60.0:
        t += h.executive.period
        sim.AdvanceTo(t)
    return t, time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--objects", type=int, default=3)
    args = ap.parse_args()
    objects = load_object_set("procedural")

    def decision_time(scenario, net) -> str:
        scene, assets = build_scene(objects, SceneConfig(scene_type="pile",
                                                         fixed_count=args.objects), 0)
        t_sim, t_wall = first_decision(scenario, scene, assets, net)
        return f"first decision at {t_sim:.2f} s sim, {t_wall:.1f} s wall"

    rows = []
    for mode, text in MODES.items():
        rows += round_rows(mode, text, range(args.seeds), args.objects, decision_time)
    write_table("wrist_scan", "Wrist-camera scan vs fixed cameras (closed loop, VGN release)",
                rows, notes=(
                    f"{args.seeds} seeds × {args.objects}-object procedural piles, the released "
                    "VGN checkpoint, synchronous perception. SR = successes / attempts, DR = "
                    "objects removed by successful grasps / objects. 'first decision': from the "
                    "round's start (arm at home) to the first grasp chosen, seed 0; it holds the "
                    "move to the first view, each view's settle (0.3 s) and fuse (2 × 0.15 s), "
                    "and inference. Wall times on a 2-core machine shared with two data "
                    "generation processes. Reproduce: .venv/bin/python "
                    "benchmarks/bench_wrist_scan.py"))


if __name__ == "__main__":
    main()
