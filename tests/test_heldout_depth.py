"""benchmarks/heldout_depth.py: labels by palm gap and positives moved back along their
approach."""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from heldout_depth import rows_for, shift_rows  # noqa: E402


def test_bins_split_the_labels_by_gap_and_air_and_score_each_side():
    q = np.array([0.9, 0.1, 0.8, 0.7, 0.2])
    y = np.array([True, False, True, False, False])
    gap = np.array([0.005, 0.010, 0.030, 0.035, np.nan])
    rows = {r["palm gap"]: r for r in rows_for("net", q, y, gap)}
    assert rows["[0, 15) mm"]["labels"] == 2 and rows["[0, 15) mm"]["AP in bin"] == 1.0
    assert rows["[25, 41) mm"]["score of negatives"] == 0.7
    assert rows["[15, 25) mm"]["labels"] == 0 and rows["[15, 25) mm"]["positive %"] == ""
    assert rows["on air"]["labels"] == 1 and rows["on air"]["score of positives"] == ""


def test_a_score_that_falls_back_along_the_approach_reads_lower_for_every_positive():
    back = np.array([[0.9, 0.6, 0.2], [0.8, 0.8, 0.1], [0.1, 0.5, 0.9]])
    y = np.array([True, True, False])
    row = shift_rows("net", back, y)
    assert row["positive labels"] == 2
    assert row["score 0 mm back"] == 0.85 and row["score 20 mm back"] == 0.15
    assert row["scored lower 10 mm back %"] == 50.0
    assert row["scored lower 20 mm back %"] == 100.0
