"""Why rounds end with no grasp (``evaluation.no_grasp``): per low-threshold run, read at the
checkpoint's own threshold (and any ``--thresholds``), the share of no-grasp endings where
the network proposed nothing at the threshold and where the checks rejected every candidate,
the objects left, and how the grasp below the threshold would have done.

    .venv/bin/python benchmarks/no_grasp_analysis.py \
        out/calibrated_s23/bench/pile-pile/miscgrasp-skip+checked-low \
        out/calibrated_s23/bench/packed-packed/miscgrasp-skip+checked-low

The runs are ``miscgrasp evaluate --threshold 0.05 --max-grasps 1`` runs whose rounds log the
detection funnel. Writes ``benchmarks/results/no_grasp_analysis.{md,csv}`` (``--name``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402

from miscgrasp_drake.evaluation.clutter_removal import load_rounds  # noqa: E402
from miscgrasp_drake.evaluation.no_grasp import summarize_no_grasp  # noqa: E402
from miscgrasp_drake.learning.checkpoint import checkpoint_threshold  # noqa: E402


def released_threshold(run_dir: Path) -> float:
    """The threshold the run's checkpoint carries for the detection the run used."""
    cfg = json.loads((run_dir / "run.json").read_text()).get("planner_config") or {}
    checks = bool((cfg.get("detection") or {}).get("refine_yaw")
                  or (cfg.get("detection") or {}).get("body_check"))
    return checkpoint_threshold(cfg["checkpoint"], checks=checks)[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="low-threshold `evaluate` run folders")
    ap.add_argument("--thresholds", default="",
                    help="comma-separated thresholds read besides the checkpoint's")
    ap.add_argument("--name", default="no_grasp_analysis")
    args = ap.parse_args()
    extra = [float(t) for t in args.thresholds.split(",") if t]
    rows = []
    for run in args.runs:
        if not (run / "run.json").is_file():
            raise SystemExit(f"{run}: not an `evaluate` run folder (no run.json)")
        logs = load_rounds(run)
        for t in [released_threshold(run), *extra]:
            rows.append({"experiment": run.parent.name, "method": run.name.removesuffix("-low"),
                         "threshold": t, **summarize_no_grasp(logs, t)})
    notes = ("A no-grasp ending read at threshold T: *below threshold* — the network's best "
             "smoothed quality in the valid band was < T; *checks rejected* — candidates ≥ T "
             "existed and the table / gripper / yaw checks rejected all of them (they can lie where "
             "no camera looked: VGN's valid band reaches two voxels into unobserved space, and "
             "at the workspace's lower corners the network scores that boundary like a "
             "surface); *not logged* — a run from before the detection funnel was logged. "
             "*next grasp below T*: the low run's executed grasp in that state, the best "
             "passing grasp there (quality < T): how many, their success and median quality. "
             "Reproduce: .venv/bin/python benchmarks/no_grasp_analysis.py RUN ...")
    write_table(args.name, "Why rounds end with no grasp", rows, notes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
