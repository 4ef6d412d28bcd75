"""benchmarks/label_rule_probe.py: which stored labels it replays."""

import csv
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from label_rule_probe import main, stored_negatives  # noqa: E402

from miscgrasp_drake.errors import UserError  # noqa: E402


def _grasps(root: Path, rows: list[tuple[str, str]]) -> None:
    root.mkdir(parents=True, exist_ok=True)
    with open(root / "grasps.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["scene_id", "outcome", "label", "x"])
        w.writeheader()
        for i, (sid, outcome) in enumerate(rows):
            w.writerow({"scene_id": sid, "outcome": outcome, "label": int(outcome == "success"),
                        "x": i})


def test_the_sample_is_evenly_spaced_approach_negatives_of_the_first_scenes(tmp_path):
    rows = ([("s2", "collision_approach")] * 5 + [("s0", "success"), ("s0", "pruned")]
            + [("s1", "collision_approach")] * 2 + [("s3", "collision_approach")])
    _grasps(tmp_path, rows)
    picked = stored_negatives(tmp_path, scenes=2, per_scene=3)
    # s0 holds none; s1 gives both of its two, s2 the first, middle and last of five; s3 is
    # past the first two scenes that hold one.
    assert [(r["scene_id"], int(r["x"])) for r in picked] == [
        ("s1", 7), ("s1", 8), ("s2", 0), ("s2", 2), ("s2", 4)]
    assert all(r["outcome"] == "collision_approach" for r in picked)
    assert [r["scene_id"] for r in stored_negatives(tmp_path, 5, 5, "pruned")] == ["s0"]


def test_a_folder_without_labels_is_a_one_line_error(tmp_path):
    with pytest.raises(UserError, match="holds no grasps.csv"):
        main(["--data", str(tmp_path / "nowhere")])
