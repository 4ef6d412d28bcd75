"""Writes benchmark tables to benchmarks/results/ as Markdown and CSV."""

from __future__ import annotations

import csv
import datetime
import platform
from pathlib import Path

from miscgrasp_drake.machine import cpu_description

RESULTS = Path(__file__).resolve().parent / "results"


def write_table(name: str, title: str, rows: list[dict], notes: str = "") -> Path:
    """Prints the table and writes ``results/<name>.md`` and ``.csv``."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    columns = list(rows[0].keys())
    lines = [f"# {title}", "",
             f"Measured {datetime.date.today()} on {platform.node() or 'this machine'} "
             f"({platform.processor() or platform.machine()}"
             f"{f': {cpu}' if (cpu := cpu_description()) else ''}, "
             f"Python {platform.python_version()}).",
             "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[c]) for c in columns) + " |")
    if notes:
        lines += ["", notes]
    md = "\n".join(lines) + "\n"
    print(md)
    (RESULTS / f"{name}.md").write_text(md)
    with open(RESULTS / f"{name}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    return RESULTS / f"{name}.md"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
