"""Held-out AP against training step, one line a run, from ``heldout_validation.py`` tables
of a run's kept checkpoints (``runs/NAME/checkpoints/step_*.safetensors``).

    .venv/bin/python benchmarks/plot_step_curve.py \
        benchmarks/results/heldout_steps_paper_view.csv benchmarks/results/heldout_steps.csv \
        --offset paper_cells_40_views=6000,paper_cells_40_whole=7500 --out heldout_steps.png

Each table is one panel (its held-out volumes); ``--offset RUN=STEPS`` draws a fine-tune's
steps after those of the run it started from. Writes ``benchmarks/results/OUT``.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS  # noqa: E402

STEP_FILE = re.compile(r"(?:^|/)([^/]+)/checkpoints/step_(\d+)\.safetensors$")


def curves(table: Path, offsets: dict[str, int]) -> dict[str, list[tuple[int, float]]]:
    """{run: [(step, AP), ...]} of the table's step checkpoints (other rows are skipped)."""
    out: dict[str, list[tuple[int, float]]] = defaultdict(list)
    with open(table, newline="") as f:
        for row in csv.DictReader(f):
            m = STEP_FILE.search(row["checkpoint"])
            if m:
                run = m.group(1)
                out[run].append((int(m.group(2)) + offsets.get(run, 0), float(row["AP"])))
    return {run: sorted(points) for run, points in out.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+", type=Path, help="heldout_validation.py CSV files")
    ap.add_argument("--offset", default="", help="RUN=STEPS,... (default: none)")
    ap.add_argument("--out", default="heldout_steps.png", help="file name under results/")
    args = ap.parse_args()
    try:
        offsets = {k: int(v) for k, v in (kv.split("=") for kv in args.offset.split(",") if kv)}
    except ValueError:
        raise SystemExit(f"--offset: expected RUN=STEPS,..., got {args.offset!r}") from None
    for t in args.tables:
        if not t.is_file():
            raise SystemExit(f"no table {t}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(args.tables), figsize=(5.5 * len(args.tables), 4),
                             sharey=True, squeeze=False)
    for ax, table in zip(axes[0], args.tables, strict=True):
        runs = curves(table, offsets)
        if not runs:
            raise SystemExit(f"{table} holds no runs/NAME/checkpoints/step_*.safetensors rows")
        for run, points in runs.items():
            ax.plot(*zip(*points, strict=True), marker="o", label=run)
        ax.set_title(table.stem)
        ax.set_xlabel("training step (4 scenes a step)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("held-out AP")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    out = RESULTS / args.out
    fig.savefig(out, dpi=110)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
