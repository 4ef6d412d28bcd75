"""Result tables in the paper's layout (Tables I–II), with the paper's numbers alongside.

Runs are read from ``RUN_ROOT/<experiment>/<method>/`` (``clutter_removal.run_experiment``
output folders). Written to ``out_dir`` (default ``benchmarks/results/``):

* ``benchmark_multi_object.md`` / ``.csv``: SR / DR per method for EGAD+Adv-Pile, Pile-Pile,
  Packed-Packed (Table II), plus first-grasp success and planning time;
* ``benchmark_egad_single.md`` / ``.csv``: SR / DR per class and the score (Table I);
* ``benchmark_results.png``: SR and DR bars per experiment, ours next to the paper's.

Each of our methods whose name maps to a paper row (``PAPER_NAMES``) is followed by that row.
The paper's numbers come from PyBullet with models trained on 5,000 scenes per type; ours
from Drake with whatever checkpoints were given, so they are a reference, not a target.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from pathlib import Path

from miscgrasp_drake.benchmark.clutter_removal import load_rounds
from miscgrasp_drake.benchmark.metrics import (
    EGAD_CLASSES,
    ExperimentMetrics,
    egad_single_metrics,
    summarize,
)

logger = logging.getLogger(__name__)

DEFAULT_OUT = Path(__file__).resolve().parents[2] / "benchmarks" / "results"
MULTI = ("egad-adv-pile", "pile-pile", "packed-packed")
TITLES = {"egad-adv-pile": "EGAD+Adv-Pile", "pile-pile": "Pile-Pile",
          "packed-packed": "Packed-Packed", "egad-single": "EGAD-Single"}

#: Paper Table II (SR, DR) and Table I EGAD-Single score (FACTS.md headline numbers).
PAPER_MULTI: dict[str, dict[str, tuple[float, float]]] = {
    "MISCGrasp": {"egad-adv-pile": (75.2, 62.3), "pile-pile": (84.8, 68.2),
                  "packed-packed": (89.5, 83.2)},
    "VGN (same data)": {"egad-adv-pile": (66.0, 48.7), "pile-pile": (76.2, 50.6),
                        "packed-packed": (86.0, 82.6)},
    "VGN (VGN data)": {"egad-adv-pile": (58.0, 36.8), "pile-pile": (75.3, 47.6),
                       "packed-packed": (89.3, 77.3)},
    "GIGA (same data)": {"egad-adv-pile": (14.8, 4.6), "pile-pile": (22.8, 6.4),
                         "packed-packed": (20.1, 5.4)},
}
#: Paper Table I: per class (SR, DR) for easy, medium, hard, and the overall score.
PAPER_EGAD: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float],
                            float]] = {
    "MISCGrasp": ((97.4, 97.4), (87.1, 78.3), (78.1, 64.1), 234.2),
    "VGN (same data)": ((94.9, 94.9), (82.8, 69.6), (70.0, 53.8), 202.9),
    "VGN (VGN data)": ((92.3, 92.3), (83.3, 65.2), (79.2, 48.7), 194.3),
    "GIGA (same data)": ((88.9, 20.5), (48.9, 31.9), (51.9, 35.9), 87.3),
}
#: Our method label → the paper's row.
PAPER_NAMES = {"miscgrasp": "MISCGrasp", "vgn": "VGN (same data)",
               "vgn-vgn-data": "VGN (VGN data)", "giga": "GIGA (same data)"}


def collect_runs(run_root: str | Path) -> dict[str, dict[str, list]]:
    """``{experiment: {method: [RoundLog, ...]}}`` for every run folder under ``run_root``."""
    out: dict[str, dict[str, list]] = {}
    for meta in sorted(Path(run_root).glob("*/*/run.json")):
        logs = load_rounds(meta.parent)
        if logs:
            out.setdefault(meta.parent.parent.name, {})[meta.parent.name] = logs
    return out


def _f(x: float) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.1f}"


def multi_object_rows(runs: dict[str, dict[str, list]]) -> list[dict]:
    """One row per method (+ its paper row): SR / DR per multi-object experiment."""
    methods = sorted({m for e in MULTI for m in runs.get(e, {})})
    rows = []
    for m in methods:
        row = {"method": m, "source": "ours (Drake)"}
        for e in MULTI:
            logs = runs.get(e, {}).get(m)
            s: ExperimentMetrics | None = summarize(logs) if logs else None
            row[f"{e} SR"] = s.sr if s else float("nan")
            row[f"{e} DR"] = s.dr if s else float("nan")
            row[f"{e} rounds"] = s.rounds if s else 0
            row[f"{e} first-grasp SR"] = s.first_grasp_sr if s else float("nan")
            row[f"{e} plan ms"] = 1000 * s.planning_time_mean if s else float("nan")
        rows.append(row)
        paper = PAPER_NAMES.get(m)
        if paper:
            prow = {"method": paper, "source": "paper (PyBullet)"}
            for e in MULTI:
                sr, dr = PAPER_MULTI[paper][e]
                prow.update({f"{e} SR": sr, f"{e} DR": dr, f"{e} rounds": 100,
                             f"{e} first-grasp SR": float("nan"), f"{e} plan ms": float("nan")})
            rows.append(prow)
    return rows


def egad_single_rows(logs_by_method: dict[str, list], classes) -> list[dict]:
    """Table I layout: per class SR / DR, and the overall score (out of 300)."""
    rows = []
    for m in sorted(logs_by_method):
        r = egad_single_metrics(logs_by_method[m], classes)
        row = {"method": m, "source": "ours (Drake)"}
        for c in EGAD_CLASSES:
            row[f"{c} SR"], row[f"{c} DR"] = r.sr[c], r.dr[c]
        row["score"] = r.overall_score
        row["rounds"] = sum(r.rounds.values())
        rows.append(row)
        paper = PAPER_NAMES.get(m)
        if paper:
            *per_class, score = PAPER_EGAD[paper]
            prow = {"method": paper, "source": "paper (PyBullet)"}
            for c, (sr, dr) in zip(EGAD_CLASSES, per_class, strict=True):
                prow[f"{c} SR"], prow[f"{c} DR"] = sr, dr
            prow["score"], prow["rounds"] = score, 147
            rows.append(prow)
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _markdown(title: str, header: list[str], body: list[list[str]], notes: str) -> str:
    lines = [f"# {title}", "", "| " + " | ".join(header) + " |",
             "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines + ["", notes, ""])


NOTES = ("SR = successful / attempted grasps, DR = removed / all objects, both pooled over the "
         "rounds (VGN's convention, `benchmark/metrics.py`). Paper rows: PyBullet, Franka hand, "
         "models trained on 5,000 scenes per type (FACTS.md); ours: Drake, free-floating "
         "Robotiq 2F-85, the checkpoints named in each run's `run.json`.")


def write_tables(run_root: str | Path, out_dir: str | Path = DEFAULT_OUT, *,
                 classes_csv: str | Path | None = None, plot: bool = True) -> list[Path]:
    """All tables (and the plot) for the runs under ``run_root``; returns the written files."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = collect_runs(run_root)
    written = []
    rows = multi_object_rows(runs)
    if rows:
        header = ["method", "source"] + [f"{TITLES[e]} {k}" for e in MULTI for k in ("SR", "DR")]
        body = [[r["method"], r["source"]] + [_f(r[f"{e} {k}"]) for e in MULTI
                                              for k in ("SR", "DR")] for r in rows]
        extra = ["", "Rounds, first-grasp success (%) and mean planning time (ms) of our runs:", "",
                 "| method | " + " | ".join(f"{TITLES[e]} rounds / first SR / plan ms"
                                            for e in MULTI) + " |",
                 "|---|" + "---|" * len(MULTI)]
        extra += ["| " + r["method"] + " | " + " | ".join(
            f"{r[f'{e} rounds']} / {_f(r[f'{e} first-grasp SR'])} / {_f(r[f'{e} plan ms'])}"
            for e in MULTI) + " |" for r in rows if r["source"].startswith("ours")]
        md = _markdown("Multi-object experiments (paper Table II layout)", header, body,
                       NOTES + "\n" + "\n".join(extra))
        (out / "benchmark_multi_object.md").write_text(md)
        _write_csv(out / "benchmark_multi_object.csv", rows)
        written += [out / "benchmark_multi_object.md", out / "benchmark_multi_object.csv"]
    if "egad-single" in runs:
        from miscgrasp_drake.benchmark.egad_classes import load_class_table

        classes_csv = Path(classes_csv) if classes_csv else out / "egad_classes.csv"
        if not classes_csv.is_file():
            logger.warning("no %s: run `miscgrasp egad-classes` first; EGAD-Single skipped",
                           classes_csv)
        else:
            classes = load_class_table(classes_csv)
            rows = egad_single_rows(runs["egad-single"], classes)
            header = ["method", "source"] + [f"{c} {k}" for c in EGAD_CLASSES
                                             for k in ("SR", "DR")] + ["score", "rounds"]
            body = [[r["method"], r["source"]] + [_f(r[f"{c} {k}"]) for c in EGAD_CLASSES
                                                  for k in ("SR", "DR")]
                    + [_f(r["score"]), str(r["rounds"])] for r in rows]
            md = _markdown("EGAD-Single (paper Table I layout)", header, body,
                           NOTES + f" Classes and weights: `{classes_csv.name}` (score out of "
                           "300, 100 per class).")
            (out / "benchmark_egad_single.md").write_text(md)
            _write_csv(out / "benchmark_egad_single.csv", rows)
            written += [out / "benchmark_egad_single.md", out / "benchmark_egad_single.csv"]
    if plot and runs:
        written.append(plot_results(runs, out / "benchmark_results.png"))
    (out / "benchmark_runs.json").write_text(json.dumps(
        {e: sorted(ms) for e, ms in runs.items()}, indent=1))
    for p in written:
        logger.info("wrote %s", p)
    return written


def plot_results(runs: dict[str, dict[str, list]], path: str | Path) -> Path:
    """Grouped SR / DR bars per multi-object experiment; hatched bars are the paper's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = sorted({m for e in MULTI for m in runs.get(e, {})})
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    width = 0.8 / max(1, 2 * len(methods))
    for ax, (k, label) in zip(axes, ((0, "SR (%)"), (1, "DR (%)")), strict=True):
        for j, m in enumerate(methods):
            ours = []
            for e in MULTI:
                logs = runs.get(e, {}).get(m)
                s = summarize(logs) if logs else None
                ours.append((s.sr, s.dr)[k] if s else 0.0)
            x = [i + (2 * j) * width for i in range(len(MULTI))]
            bars = ax.bar(x, ours, width, label=f"{m} (ours)")
            paper = PAPER_NAMES.get(m)
            if paper:
                ax.bar([v + width for v in x], [PAPER_MULTI[paper][e][k] for e in MULTI], width,
                       color=bars[0].get_facecolor(), alpha=0.45, hatch="//",
                       label=f"{paper} (paper)")
        ax.set_xticks([i + 0.4 - width / 2 for i in range(len(MULTI))],
                      [TITLES[e] for e in MULTI])
        ax.set_ylabel(label)
        ax.set_ylim(0, 100)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("Clutter removal: Drake (ours) vs the paper's PyBullet numbers")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
