"""Why a planner's grasps fail: outcomes, approach tilt and closing-direction spread of the
grasps a clutter-removal run executed, per planner, side by side.

    .venv/bin/python benchmarks/diagnose_grasps.py out/benchmark pile-pile packed-packed
    .venv/bin/python benchmarks/diagnose_grasps.py --name grasp_diagnosis_seed1 --seed 1 \
        out/benchmark_s1 pile-pile packed-packed

Reads ``<runs>/<experiment>/<planner>/grasps.csv`` (written by ``miscgrasp evaluate``) and
writes ``benchmarks/results/grasp_diagnosis.md``. The closing-direction concentration is the
largest eigenvalue of the mean dyad ``y yᵀ`` of the closing axes (a closing axis and its
opposite are the same grasp): 1 when every grasp closes along one world direction, 0.5 for
closing directions spread evenly in the horizontal plane. A planner whose rotation head never
learned closes along one direction whatever the object (``miscgrasp_40``: 0.96–0.98,
``benchmarks/results/grasp_diagnosis.md``).

The score columns say whether a planner's quality separates its own executed grasps: the
AUC of the predicted score, successes against failures (0.5: the score says nothing about
which of its grasps will hold; held-out AP ranks the generator's labels, not the grasps
detection picks), and the median score of each.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402

OUTCOMES = ("success", "collision_approach", "collision_pregrasp", "slipped",
            "nothing_grasped")


def score_auc(success_scores: np.ndarray, failure_scores: np.ndarray) -> float:
    """P(a success outscores a failure), ties half (the Mann–Whitney statistic); NaN
    without both."""
    if len(success_scores) == 0 or len(failure_scores) == 0:
        return float("nan")
    diff = success_scores[:, None] - failure_scores[None, :]
    return float(((diff > 0).sum() + 0.5 * (diff == 0).sum()) / diff.size)


def diagnose(grasps_csv: Path) -> dict:
    with open(grasps_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    q = np.array([[float(r[k]) for k in ("qx", "qy", "qz", "qw")] for r in rows])
    m = Rotation.from_quat(q).as_matrix()
    approach, closing = m[:, :, 2], m[:, :, 1]
    tilt = np.degrees(np.arccos(np.clip(-approach[:, 2], -1.0, 1.0)))
    dyad = np.einsum("ni,nj->ij", closing, closing) / len(rows)
    counts = Counter(r["outcome"] for r in rows)
    out = {"grasps": len(rows)}
    for o in OUTCOMES:
        out[f"{o} %"] = round(100.0 * counts.get(o, 0) / len(rows), 1)
    out["tilt from vertical (deg)"] = round(float(tilt.mean()), 1)
    out["closing concentration"] = round(float(np.linalg.eigvalsh(dyad)[-1]), 2)
    scores = np.array([float(r["score"]) for r in rows])
    held = np.array([r["outcome"] == "success" for r in rows])
    auc = score_auc(scores[held], scores[~held])
    out["score AUC"] = "–" if np.isnan(auc) else round(auc, 2)
    out["median score success"] = round(float(np.median(scores[held])), 2) if held.any() else "–"
    out["median score failure"] = (round(float(np.median(scores[~held])), 2)
                                   if (~held).any() else "–")
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path)
    ap.add_argument("experiments", nargs="+")
    ap.add_argument("--name", default="grasp_diagnosis", help="results file name")
    ap.add_argument("--seed", type=int, default=0, help="the runs' seed (for the notes)")
    args = ap.parse_args(argv)
    runs, experiments = args.runs, args.experiments
    table = []
    for exp in experiments:
        for planner_dir in sorted((runs / exp).glob("*/grasps.csv")):
            d = diagnose(planner_dir)
            if d:
                table.append({"experiment": exp, "planner": planner_dir.parent.name, **d})
    if not table:
        print(f"no grasps.csv under {runs}/{{{','.join(experiments)}}}/*/")
        return 1
    write_table(args.name, "Executed grasps: outcomes, approach tilt, closing spread",
                table, notes=(
                    f"Rounds as run (seed {args.seed}, {runs}; each planner's own rounds, see the benchmark "
                    "tables for SR/DR with intervals). Closing concentration: 1 = every "
                    "grasp closes along one world axis, 0.5 = spread evenly in the "
                    "horizontal plane (benchmarks/diagnose_grasps.py)."))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
