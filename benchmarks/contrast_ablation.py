"""What the contrastive memory bank does at equal budget: ``miscgrasp`` vs
``miscgrasp-no-contrast``, the same data, steps and training seeds.

    .venv/bin/python benchmarks/contrast_ablation.py runs/miscgrasp_all_1500 \\
        runs/miscgrasp_all_1500_s1 runs/miscgrasp-no-contrast_all_1500 \\
        runs/miscgrasp-no-contrast_all_1500_s1

Run directories are named as ``learning_curve.py`` names them
(``<network>_<scenes>_<steps>[_s<seed>]``) and scored there first: this script joins each
run's held-out AP and Pile-Pile rates from ``results/learning_curve.csv`` with what its
``log.csv`` says about training — the quality and rotation losses and, for the contrastive
runs, the loss ``−cos(z, NN(z))`` and the spread of the normalised embeddings (mean
per-dimension standard deviation across a step's positives; random unit vectors in 128
dimensions give 0.088, a collapsed head 0) — averaged over the last 10 % of the steps, and
the last validation row. Writes ``benchmarks/results/contrast_ablation.{md,csv}``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS, write_table  # noqa: E402
from learning_curve import parse_run, point_estimate, run_name  # noqa: E402


def _float(v: str) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def training_summary(run: Path) -> dict:
    with open(run / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    train = [r for r in rows if r.get("loss_quality")]
    last = train[-max(1, len(train) // 10):]
    val = [r for r in rows if r.get("val_loss")]

    def mean(key):
        v = np.array([_float(r.get(key)) for r in last])
        return round(float(np.nanmean(v)), 4) if np.isfinite(v).any() else ""

    first = train[:max(1, len(train) // 10)]
    spread0 = np.array([_float(r.get("contrast_spread")) for r in first])
    out = {"steps logged": int(train[-1]["step"]) if train else 0,
           "quality loss": mean("loss_quality"), "rotation loss": mean("loss_rotation"),
           "contrast loss": mean("loss_contrast"),
           "embedding spread, first 10 %": (round(float(np.nanmean(spread0)), 4)
                                            if np.isfinite(spread0).any() else ""),
           "embedding spread": mean("contrast_spread")}
    if val:
        out["val loss"] = round(_float(val[-1]["val_loss"]), 3)
        out["val rotation error (deg)"] = round(_float(val[-1]["val_rotation_error_deg"]), 1)
    return out


def write_seed_summary(rows: list[dict]) -> None:
    """Per (network, steps) with ≥ 2 training seeds: the mean and the range across seeds of
    the threshold-free figures (held-out AP, validation loss) and of the contrast's spread,
    with the seed count: two or three seeds give a range, not an interval, and a gap smaller
    than the ranges is not a finding."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["network"], r["steps"]), []).append(r)
    table = []
    for (net, steps), sel in groups.items():
        if len(sel) < 2:
            continue
        row = {"network": net, "steps": steps, "seeds": len(sel)}
        for key in ("held-out AP", "val loss", "quality loss", "embedding spread",
                    "Pile-Pile SR", "Pile-Pile DR"):
            v = np.array([point_estimate(r.get(key, "")) for r in sel])
            v = v[np.isfinite(v)]
            digits = 1 if key.startswith("Pile") else 3
            row[key] = (f"{v.mean():.{digits}f} [{v.min():.{digits}f}, {v.max():.{digits}f}]"
                        if len(v) == len(sel) else "")
        table.append(row)
    if table:
        write_table("contrast_ablation_seeds", "Contrast ablation across training seeds", table,
                    notes="mean [min, max] across the training seeds of contrast_ablation.md; "
                          "the same data, steps and schedule for every seed.")


def paired_with_base(run: Path, base: str, bench_out: Path) -> dict:
    """Pile-Pile SR and DR of ``run`` minus the ``base`` network's run of the same data, steps
    and training seed, on the same rounds (paired bootstrap), from the rounds that
    ``learning_curve.py`` kept under ``bench_out``; {} when either has no rounds."""
    from miscgrasp_drake.evaluation.clutter_removal import load_rounds
    from miscgrasp_drake.evaluation.metrics import paired_comparison

    net, scenes, steps, seed = parse_run(run)
    if net == base:
        return {}
    a, b = bench_out / run.name, bench_out / run_name(base, scenes, steps, seed)
    if not (a / "run.json").exists() or not (b / "run.json").exists():
        return {}
    d = paired_comparison(load_rounds(a), load_rounds(b))
    return {f"Pile SR − {base}": d["sr"].format(), f"Pile DR − {base}": d["dr"].format()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--base", help="network every other row is paired with (same data, steps "
                                   "and seed; e.g. miscgrasp-skip)")
    ap.add_argument("--bench-out", type=Path, default=Path("out/learning_curve"),
                    help="where learning_curve.py kept the rounds (its --bench-out)")
    args = ap.parse_args()
    scored = {}
    path = RESULTS / "learning_curve.csv"
    if path.exists():
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                scored[(r["network"], r["scenes"], int(r["steps"]), int(r.get("seed") or 0))] = r
    rows = []
    for run in args.runs:
        net, scenes, steps, seed = parse_run(run)
        s = scored.get((net, scenes, steps, seed), {})
        rows.append({"network": net, "seed": seed, "steps": steps, **training_summary(run),
                     "held-out AP": s.get("held-out AP", ""),
                     "Pile-Pile SR": s.get("Pile-Pile SR", ""),
                     "Pile-Pile DR": s.get("Pile-Pile DR", ""),
                     "first-grasp SR": s.get("first-grasp SR", ""),
                     "rounds": s.get("rounds", ""),
                     **(paired_with_base(run, args.base, args.bench_out) if args.base else {})})
    write_seed_summary(rows)
    columns = list(dict.fromkeys(k for r in rows for k in r))
    table = [{c: r.get(c, "") for c in columns} for r in rows]
    write_table("contrast_ablation", "Contrastive enhancement at equal budget", table, notes=(
        "Training losses: means over the last 10 % of logged steps; embedding spread: mean "
        "per-dimension standard deviation of the normalised embeddings of a step's positives "
        "(random unit vectors in 128 dimensions: 0.088; one direction for every positive: 0); "
        "val: the run's own 5 % split at its last validation. Held-out AP and Pile-Pile (seed 1, "
        "30 rounds, checked detection at threshold 0.4, 95 % bootstrap) from "
        "learning_curve.csv. Reproduce: benchmarks/learning_curve.py (score), then "
        "benchmarks/contrast_ablation.py "
        + (f"--base {args.base} --bench-out {args.bench_out} " if args.base else "")
        + " ".join(str(r) for r in args.runs)
        + (f". Paired columns: this row's Pile-Pile rates minus {args.base}'s of the same "
           "data, steps and training seed on the same 30 rounds (paired 95 % bootstrap)"
           if args.base else "")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
