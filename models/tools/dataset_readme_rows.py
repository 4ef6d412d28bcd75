r"""Rewrites the count columns of ``datasets/README.md``'s table from each set's metadata.

Run after ``miscgrasp dataset export``: the table then states what ``metadata.yaml`` counts
(scenes, labels, positives, grasp types, pruned negatives, physics trials) and nothing typed
by hand. Idempotent; rows for sets without a ``metadata.yaml`` stay as they are.

    python models/tools/dataset_readme_rows.py            # every `| \`name\` |` row
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2] / "datasets"


def _row(cols: list[str], counts: dict) -> list[str]:
    c = dict(counts)
    cols = list(cols)
    cols[2] = f"{c['scenes']:,}"
    cols[3] = f"{c['grasps']:,}"
    cols[4] = f"{c['positives']:,} ({100.0 * c['positives'] / max(c['grasps'], 1):.1f} %)"
    cols[5] = f"{c['power']:,} / {c['pinch']:,}"
    cols[6] = f"{c['pruned']:,}"
    cols[7] = f"{c['trials']:,}"
    return cols


def main() -> int:
    readme = ROOT / "README.md"
    lines = readme.read_text().splitlines(keepends=True)
    changed = []
    for i, line in enumerate(lines):
        if not line.startswith("| `"):
            continue
        name = line.split("`")[1]
        meta_path = ROOT / name / "metadata.yaml"
        if not meta_path.is_file():
            continue
        counts = yaml.safe_load(meta_path.read_text())["counts"]
        cols = line.rstrip("\n").split(" | ")
        new = " | ".join(_row(cols, counts)) + "\n"
        if new != line:
            lines[i] = new
            changed.append(name)
    readme.write_text("".join(lines))
    print("updated rows:", ", ".join(changed) if changed else "none")
    return 0


if __name__ == "__main__":
    sys.exit(main())
