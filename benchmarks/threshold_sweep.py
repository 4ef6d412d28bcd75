"""Success against declutter rate at every detection threshold, and the threshold each
release chose on tuning scenes of its training objects.

    .venv/bin/python benchmarks/threshold_sweep.py --bench out/bench --tune out/tune \
        --methods miscgrasp-skip+checked-low,vgn-release+checked-low

``--bench`` and ``--tune`` are ``miscgrasp evaluate`` run roots (EXPERIMENT/METHOD/); the
methods' runs there ran at a low threshold (0.05, ``--max-grasps 1``), and every threshold
above it is read by truncation (``evaluation.threshold_sweep``, exact). The threshold of a
method is chosen on its ``--tune`` runs alone (``choose_threshold``) and then read on the
benchmark runs, which played no part in the choice. Writes
``benchmarks/results/threshold_sweep.{md,csv,png}``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS, write_table  # noqa: E402

from miscgrasp_drake.evaluation.clutter_removal import load_rounds
from miscgrasp_drake.evaluation.metrics import summarize
from miscgrasp_drake.evaluation.threshold_sweep import (
    attempt_outcomes,
    choose_from_runs,
    sweep_rows,
)

GRID = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7)
EXPERIMENTS = ("egad-single", "pile-pile", "packed-packed", "egad-adv-pile")


def _runs(root: Path, method: str) -> list[Path]:
    return sorted(d for d in root.glob(f"*/{method}") if (d / "run.json").is_file())


def _fmt_rate(r: dict, k: str) -> str:
    return f"{r[k]:.1f} [{r[k + ' low']:.1f}, {r[k + ' high']:.1f}]"


def main(bench: Path, tune: Path, methods: list[str], heuristic: str) -> None:
    rows, notes, curves = [], [], {}
    for m in methods:
        tuning = _runs(tune, m)
        if not tuning:
            raise SystemExit(f"no tuning runs of {m} under {tune}")
        q, _ = attempt_outcomes(tuning)
        choice = choose_from_runs(tuning)
        t_star = choice["threshold"]
        bins = ", ".join(f"[{b['from']:.1f}, {b['to']:.1f}) {b['success %']:.0f} % of "
                         f"{b['grasps']}" for b in choice["bins"])
        scenes = "; ".join(f"{d.parent.name}: {len(load_rounds(d))} rounds" for d in tuning)
        notes.append(f"**{m.removesuffix('-low')}**: chosen threshold **{t_star:.2f}** from {len(q)} executed "
                     f"grasps ({scenes}); success by quality: {bins}.")
        for d in _runs(bench, m):
            e = d.parent.name
            for r in sweep_rows(d, sorted({*GRID, t_star})):
                rows.append({"experiment": e, "method": m.removesuffix("-low"),
                             "threshold": r["threshold"],
                             "chosen": "◀" if abs(r["threshold"] - t_star) < 1e-9 else "",
                             "rounds": r["rounds"], "grasps": r["grasps"],
                             "SR": _fmt_rate(r, "SR"), "DR": _fmt_rate(r, "DR"),
                             "no-grasp ends %": round(r["no-grasp ends %"], 1)})
                curves.setdefault(e, {}).setdefault(m.removesuffix("-low"), []).append(
                    (r, t_star))
    for e in EXPERIMENTS:
        h = bench / e / heuristic
        if h.is_dir() and e in curves:
            s = summarize(load_rounds(h))
            rows.append({"experiment": e, "method": heuristic, "threshold": "–", "chosen": "",
                         "rounds": s.rounds, "grasps": s.grasps,
                         "SR": f"{s.sr:.1f} [{s.sr_interval.low:.1f}, {s.sr_interval.high:.1f}]",
                         "DR": f"{s.dr:.1f} [{s.dr_interval.low:.1f}, {s.dr_interval.high:.1f}]",
                         "no-grasp ends %": round(s.no_grasp_share, 1)})
            curves[e][heuristic] = s
    rows.sort(key=lambda r: (EXPERIMENTS.index(r["experiment"]), r["method"],
                             -1 if r["threshold"] == "–" else r["threshold"]))
    write_table(
        "threshold_sweep", "Detection threshold sweep: SR and DR at every threshold", rows,
        "Each method's benchmark runs ran once at threshold 0.05 (checked detection, best grasp "
        "first); the rows above it are those rounds cut at the first executed grasp below the "
        "threshold — exactly the rounds a run at that threshold gives "
        "(`evaluation.threshold_sweep`, `tests/test_threshold_sweep.py`). ◀ marks the threshold "
        "chosen on the tuning runs (training objects, seed 0; never these scenes): the lowest "
        "threshold above every grasp whose success, fitted non-decreasing in quality, is below "
        "50 %. Intervals: 95 % bootstrap over rounds. Run seed 1.\n\n" + "\n\n".join(notes))
    _plot(curves)


def _plot(curves: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    exps = [e for e in EXPERIMENTS if e in curves]
    fig, axes = plt.subplots(1, len(exps), figsize=(4.2 * len(exps), 4), squeeze=False)
    for ax, e in zip(axes[0], exps, strict=True):
        for m, pts in curves[e].items():
            if not isinstance(pts, list):  # the heuristic: one point
                ax.plot(pts.dr, pts.sr, "k*", ms=12, label=m)
                continue
            dr = [r["DR"] for r, _ in pts]
            sr = [r["SR"] for r, _ in pts]
            (line,) = ax.plot(dr, sr, "o-", ms=3, label=m)
            for r, t_star in pts:
                if abs(r["threshold"] - t_star) < 1e-9:
                    ax.plot(r["DR"], r["SR"], "o", ms=9, mfc="none", color=line.get_color())
                    ax.annotate(f"{t_star:.2f}", (r["DR"], r["SR"]), textcoords="offset points",
                                xytext=(5, 5), fontsize=8)
        ax.set_title(e)
        ax.set_xlabel("declutter rate %")
        ax.set_ylabel("success rate %")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.suptitle("Threshold from 0.7 (left) down to 0.05 (right); circle: chosen on tuning runs")
    fig.tight_layout()
    fig.savefig(RESULTS / "threshold_sweep.png", dpi=110)
    print(f"wrote {RESULTS / 'threshold_sweep.png'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bench", type=Path, required=True)
    ap.add_argument("--tune", type=Path, required=True)
    ap.add_argument("--methods", required=True, help="comma-separated run names")
    ap.add_argument("--heuristic", default="top-down")
    a = ap.parse_args()
    main(a.bench, a.tune, [m for m in a.methods.split(",") if m], a.heuristic)
