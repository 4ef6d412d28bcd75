"""Largest gap between UR driver ticks during a closed-loop round paced at real time, against
the 50 ms host watchdog (``Ur5RtdeDriver.watchdog_timeout``).

    .venv/bin/python benchmarks/bench_tick_gaps.py [--views 6] [--realtime-priority 80] [--repeat 1]

The round is the hardware-in-the-loop dry run (``hil_dry_run.py``): the hardware
scenario's whole diagram, the real drivers, the stand-in devices, the released VGN
checkpoint, a 2-object pile, a wrist scan and one grasp attempt, ``target_realtime_rate`` 1.
Once with perception synchronous (``TsdfFusion`` and ``GraspInference`` inside the events),
then asynchronous (``AsyncPerception``) on a worker thread and in a worker process (the
hardware scenario's setting), each with normal scheduling; then both asynchronous kinds
again with the loop's thread at ``SCHED_FIFO`` ``--realtime-priority`` (the arm driver's
``realtime_priority``, ``miscgrasp_drake.realtime``; 0 skips these rows). The watchdog is
set to 10 s here so that every round finishes and every gap is measured; each gap is
attributed to the executive's mode at the next 50 ms step. ``scheduling`` is the loop
thread's policy during the round, ``worker_scheduling`` what the perception worker (thread
or child process) was seen running at, sampled once a second. ``--repeat`` runs the whole
plan that many times (the rows interleaved, so that a change in the machine's load falls on
every kind alike); one table row per round, ``round`` its index.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import threading
import time

import numpy as np
from _machine import busy_cores
from _results import write_table

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.closed_loop import resolve_checkpoint
from miscgrasp_drake.hil_dry_run import HilDryRun
from miscgrasp_drake.learning.checkpoint import load_network
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.realtime import policy_name
from miscgrasp_drake.scenario import load_scenario
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene

HARDWARE = DIAGRAMS_DIR / "hardware_ur5_robotiq.yaml"
WATCHDOG = 0.05


def _worker_policies() -> set[str]:
    """The scheduling policies of the perception worker threads and of the child processes
    of this process now."""
    seen = {f"thread {policy_name(t.native_id)}" for t in threading.enumerate()
            if t.name.startswith("perception") and t.native_id is not None}
    seen |= {f"process {policy_name(p.pid)}" for p in multiprocessing.active_children()}
    return seen


def measure(worker: str | None, priority: int, views: int, net, scene, assets) -> dict:
    """One round; ``worker`` None: synchronous perception, else the async worker's kind;
    ``priority``: the arm driver's ``realtime_priority``."""
    enabled = worker is not None
    text = (f"model_drivers: {{ur5: !Ur5RtdeDriver {{max_joint_speed: 1.2, "
            f"watchdog_timeout: 10.0, realtime_priority: {priority}}}}}\n"
            f"grasping: {{max_attempts: 1, wrist_scan: "
            f"{{views: {views}}}, asynchronous: {{enabled: {str(enabled).lower()}, "
            f"latency: null, worker: {worker or 'thread'}}}}}")
    scenario = load_scenario(HARDWARE, scenario_text=text)
    marks, workers = [], set()
    busy = busy_cores()

    def on_step(hil, t):
        ctx = hil.handles.executive.GetMyContextFromRoot(hil.simulator.get_context())
        marks.append((time.perf_counter(), hil.handles.executive.state(ctx).mode.name))
        if len(marks) % 20 == 0:  # once a simulated second: a few /proc reads
            workers.update(_worker_policies())

    with HilDryRun(scenario, scene, assets, net=net) as hil:
        r = hil.run(max_sim_time=60.0, on_step=on_step, step=0.05)
        times = np.asarray(hil.control.servo_times)
        renders = list(hil.camera.render_intervals)
    gaps = np.diff(times)
    # Gaps during which the stand-in camera rendered (a real D435 does not render).
    rendering = np.array([any(a < times[i + 1] and b > times[i] for a, b in renders)
                          for i in range(len(gaps))], bool)
    other = gaps[~rendering]
    mark_t = np.array([m[0] for m in marks])
    worst = {}
    for i in np.argsort(gaps)[::-1]:
        if gaps[i] <= WATCHDOG:
            break
        mode = marks[min(np.searchsorted(mark_t, times[i + 1]), len(marks) - 1)][1]
        worst[mode] = max(worst.get(mode, 0.0), gaps[i])
    return dict(perception=f"asynchronous ({worker})" if enabled else "synchronous",
                scheduling=r.scheduling, worker_scheduling=", ".join(sorted(workers)) or "-",
                busy_cores=None if busy is None else round(busy, 1), ticks=len(times), sim_s=round(r.sim_time, 1),
                wall_s=round(r.wall_time, 1),
                median_gap_ms=round(1000 * float(np.median(gaps)), 1),
                p99_gap_ms=round(1000 * float(np.percentile(gaps, 99)), 1),
                max_gap_ms=round(1000 * float(gaps.max()), 1),
                max_gap_without_renders_ms=round(1000 * float(other.max()), 1),
                gaps_over_50ms=int(np.sum(gaps > WATCHDOG)),
                watchdog_50ms="would trip" if gaps.max() > WATCHDOG else "ok",
                worst_by_mode=", ".join(f"{m} {1000 * g:.0f}" for m, g in
                                        sorted(worst.items(), key=lambda x: -x[1])[:5]),
                stop=r.stop_reason,
                outcomes=" ".join(a["outcome"] or "-" for a in r.attempts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--views", type=int, default=6)
    ap.add_argument("--realtime-priority", type=int, default=80,
                    help="SCHED_FIFO priority of the FIFO rows (1-99; 0: no FIFO rows)")
    ap.add_argument("--repeat", type=int, default=1, help="rounds of each row (≥ 1)")
    args = ap.parse_args()
    if not 0 <= args.realtime_priority <= 99:
        ap.error("--realtime-priority must be in [0, 99]")
    if args.repeat < 1:
        ap.error("--repeat must be ≥ 1")
    scenario = load_scenario(HARDWARE)
    net = load_network(resolve_checkpoint(scenario.grasping.checkpoint), device="cpu")
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="pile", fixed_count=2), 0)
    busy = busy_cores()
    fifo = args.realtime_priority
    plan = [(None, 0), ("thread", 0)] + ([("thread", fifo)] if fifo else []) + \
        [("process", 0)] + ([("process", fifo)] if fifo else [])
    measured = [(i, k, measure(worker, priority, args.views, net, scene, assets))
                for k in range(args.repeat) for i, (worker, priority) in enumerate(plan)]
    rows = [dict(round=k, **row) for i, k, row in sorted(measured, key=lambda m: m[:2])]
    summary = []
    for i in range(len(plan)):
        kind = [row for j, _, row in measured if j == i]
        gaps = [row["max_gap_ms"] for row in kind]
        summary.append(f"{kind[0]['perception']} {kind[0]['scheduling']}: max "
                       f"{min(gaps):.0f}-{max(gaps):.0f} ms, "
                       f"{sum(row['watchdog_50ms'] == 'ok' for row in kind)}/{len(kind)} ok")
    write_table("tick_gaps", "UR driver tick gaps in a real-time closed-loop round (HIL dry "
                "run) vs the 50 ms watchdog", rows, notes=(
                    f"Hardware scenario, stand-in devices, VGN release, {args.views}-view "
                    "wrist scan, one attempt, 125 Hz driver (8 ms nominal), paced at real "
                    f"time. {args.repeat} round(s) a row: " + "; ".join(summary) + ". "
                    "worst_by_mode: the largest gap (ms) above 50 ms per executive mode; "
                    "max_gap_without_renders_ms: the largest gap during which the stand-in "
                    "camera did not render. "
                    f"The gaps grow with the machine's other load: other work kept "
                    f"{'?' if busy is None else f'{busy:.1f}'} of {os.cpu_count()} cores busy "
                    "when this ran (busy_cores: the same over one second at each row's start, "
                    "from /proc/stat). The stand-in camera "
                    "renders depth in the diagram's thread (15-35 ms a settled view; a real "
                    "D435 grabs frames on its own thread); the colour image is not rendered. "
                    "Reproduce: .venv/bin/python benchmarks/bench_tick_gaps.py "
                    f"--realtime-priority {fifo} --repeat {args.repeat} (as root, or with "
                    "CAP_SYS_NICE, for the SCHED_FIFO rows)"))


if __name__ == "__main__":
    main()
