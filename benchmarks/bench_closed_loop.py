"""The arm's closed loop (UR5 diagram, ``make demo``'s scenario) with the paper's detection
and with the project's checked detection, on the same seeds: objects removed by grasping.

    .venv/bin/python benchmarks/bench_closed_loop.py [--seeds 8] [--objects 3]

The issue's targets: ``make demo`` (seed 0, 3 objects) removes ≥ 2 objects by grasps, and
seeds 0–7 remove objects by grasps in ≥ 7 of 8 rounds. Each variant is the demo scenario
(``diagrams/sim_ur5_robotiq.yaml``: its checkpoint, synchronous perception) with its
observation (three fixed cameras or the wrist scan) and detection (the paper's or the
checked one) set explicitly; results in ``benchmarks/results/closed_loop.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _closed_loop import round_rows
from _results import write_table

#: The two knobs, each set explicitly so that a mode does not depend on the shipped file.
DETECTION = {
    "paper detection": "quality_threshold: null, detection: {refine_yaw: false, "
                       "body_check: false, table_clearance: null, table_lift: false, turns: 1}",
    "checked detection (t 0.4)": "quality_threshold: 0.4, detection: {refine_yaw: true, "
                                 "body_check: true, table_clearance: 0.005, table_lift: true, "
                                 "turns: 4}",
}
OBSERVATION = {"3 fixed cameras": "wrist_scan: null", "wrist scan (6 views)": "wrist_scan: {}"}
MODES = {f"{o}, {d}": f"grasping: {{{ot}, {dt}}}"
         for o, ot in OBSERVATION.items() for d, dt in DETECTION.items()}
# Appended so that the indices above keep naming what earlier results files say they ran:
# the checked detection at the threshold the checkpoint carries for it (chosen on simulated
# rounds of the training objects; models/tools/record_checked_threshold.py).
MODES.update({f"{o}, checked detection (checkpoint's threshold)":
              f"grasping: {{{ot}, quality_threshold: null, detection: {{refine_yaw: true, "
              f"body_check: true, table_clearance: 0.005, table_lift: true, turns: 4}}}}"
              for o, ot in OBSERVATION.items()})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--objects", type=int, default=3)
    ap.add_argument("--modes", default=",".join(str(i) for i in range(len(MODES))),
                    help="indices of the variants to run (comma-separated)")
    ap.add_argument("--checkpoint", default=None,
                    help="another checkpoint than the scenario's (e.g. package://miscgrasp_models/"
                         "checkpoints/miscgrasp_skip_40.safetensors); its table is "
                         "closed_loop_<file stem>")
    ap.add_argument("--name", help="results table name (default closed_loop[_<file stem>])")
    ap.add_argument("--grasping", default="",
                    help="more grasping fields on top of every mode, e.g. "
                         "'protocol: {force_limit: 80}'")
    args = ap.parse_args()
    chosen = [list(MODES)[int(i)] for i in args.modes.split(",")]
    rows = []
    for mode in chosen:
        text = MODES[mode]
        if args.checkpoint:
            text = text.replace("grasping: {", f"grasping: {{checkpoint: '{args.checkpoint}', ", 1)
        if args.grasping:
            text = text.replace("grasping: {", f"grasping: {{{args.grasping}, ", 1)
        rows += round_rows(mode, text, range(args.seeds), args.objects)
    stem = Path(args.checkpoint).stem if args.checkpoint else None
    write_table(args.name or (f"closed_loop_{stem}" if stem else "closed_loop"),
                "Closed loop (UR5 + 2F-85 diagram): paper vs checked detection",
                rows, notes=(
                    f"{args.seeds} seeds × {args.objects}-object procedural piles, "
                    f"{'the checkpoint ' + args.checkpoint if stem else 'the scenario checkpoint'}"
                    ", synchronous perception; the demo scenario with the "
                    "observation and detection of the mode's name (paper: VGN's detection at "
                    "the checkpoint's calibrated threshold; checked: learning.detection"
                    ".DetectionOptions.checked() at quality threshold 0.4 or at the threshold the checkpoint "
                    "carries for checked detection). SR = successes / attempts, DR = "
                    "objects removed by successful grasps / objects. Reproduce: "
                    ".venv/bin/python benchmarks/bench_closed_loop.py"
                    + (f" --checkpoint {args.checkpoint}" if stem else "")
                    + (f" --modes {args.modes}" if args.modes != ap.get_default("modes") else "")
                    + (f" --name {args.name}" if args.name else "")
                    + (f" --objects {args.objects}" if args.objects != 3 else "")
                    + (f" --grasping '{args.grasping}'" if args.grasping else "")))


if __name__ == "__main__":
    main()
