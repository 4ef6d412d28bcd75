"""benchmarks/detection_precision.py: the per-checkpoint summary of executed picks."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from detection_precision import summary  # noqa: E402


def _row(grasps, successes, first, quality=0.5):
    return {"dataset": "d", "scene": "s", "grasps": grasps, "successes": successes,
            "first": first, "first_quality": quality if grasps else None, "seconds": 1.0}


def test_precision_counts_only_scenes_with_a_pick_and_pools_kept_grasps():
    rows = [_row(3, 2, 1, 0.8), _row(1, 0, 0, 0.4), _row(0, 0, None), _row(2, 2, 1, 0.6)]
    s = summary("net", rows)
    assert s["scenes"] == 4 and s["with a grasp (%)"] == 75.0
    assert s["first grasp precision (%)"].startswith("66.7 [")
    assert s["all kept grasps precision (%)"].startswith("66.7 [")  # 4 of 6
    assert s["grasps kept"] == 6 and s["first grasp quality (mean)"] == 0.6


def test_a_folder_without_scenes_is_one_line(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "detection_precision.py"),
                           "--data", str(tmp_path), "some.safetensors"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "not a dataset folder (no scenes/)" in done.stderr.splitlines()[-1]


def test_replayed_states_give_the_rounds_own_volumes_and_first_grasps(tmp_path):
    """A state replayed from a run's log is observed as the round observed it: the planner
    picks the same first grasp with the same quality before every attempt."""
    from detection_precision import picks_on_states

    from miscgrasp_drake.evaluation.clutter_removal import load_rounds, run_experiment
    from miscgrasp_drake.evaluation.experiments import custom_experiment
    from miscgrasp_drake.learning.detection import DetectionOptions
    from miscgrasp_drake.planning import NetworkPlanner

    planner = NetworkPlanner(str(ROOT / "models" / "checkpoints" / "miscgrasp_skip_40.safetensors"),
                             detection=DetectionOptions.checked(max_grasps=1), threshold=0.05)
    exp = custom_experiment("pile", "procedural", count=3, rounds=1)
    out = tmp_path / exp.name / "skip"
    run_experiment(planner, exp, out, seed=5, rounds=1, progress=False)
    logged = [a for log in load_rounds(out) for a in log.attempts]
    assert logged
    rows = picks_on_states(planner, [out], None, None, 1)
    assert len(rows) == len(logged)
    for row, attempt in zip(rows, logged, strict=True):
        assert row["grasps"] == 1
        assert abs(row["first_quality"] - attempt.quality) < 1e-6, (row, attempt.quality)
