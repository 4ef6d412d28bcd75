"""benchmarks/diagnose_grasps.py: outcome shares and whether a planner's score separates the
grasps it executed."""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from diagnose_grasps import diagnose, score_auc  # noqa: E402

HEADER = "round_id,attempt,qx,qy,qz,qw,x,y,z,width,score,label,outcome,object\n"
# A top-down grasp: approach along −z (the grasp frame's z is the approach).
TOP_DOWN = "1,0,0,0"


def _write(path, rows):
    path.write_text(HEADER + "".join(
        f"0,{i},{TOP_DOWN},0.1,0.1,0.05,0.05,{score},{int(outcome == 'success')},{outcome},o\n"
        for i, (score, outcome) in enumerate(rows)))
    return path


def test_auc_is_the_chance_a_success_outscores_a_failure():
    assert score_auc(np.array([0.9, 0.8]), np.array([0.1, 0.2])) == 1.0
    assert score_auc(np.array([0.1]), np.array([0.9])) == 0.0
    assert score_auc(np.array([0.5, 0.5]), np.array([0.5])) == 0.5
    assert np.isnan(score_auc(np.array([0.5]), np.array([])))


def test_a_score_that_orders_outcomes_reads_one_and_the_shares_add_up(tmp_path):
    got = diagnose(_write(tmp_path / "grasps.csv", [
        (0.9, "success"), (0.8, "success"), (0.7, "success"), (0.3, "slipped")]))
    assert got["grasps"] == 4
    assert got["success %"] == 75.0 and got["slipped %"] == 25.0
    assert got["score AUC"] == 1.0
    assert got["median score success"] == 0.8 and got["median score failure"] == 0.3
    assert got["tilt from vertical (deg)"] == pytest.approx(0.0, abs=1e-6)


def test_a_run_without_failures_has_no_auc(tmp_path):
    got = diagnose(_write(tmp_path / "grasps.csv", [(0.9, "success")]))
    assert got["score AUC"] == "–" and got["median score failure"] == "–"
