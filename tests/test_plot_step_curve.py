"""benchmarks/plot_step_curve.py: held-out AP against training step from step checkpoints."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from plot_step_curve import curves  # noqa: E402

TABLE = """checkpoint,AP,own threshold
runs/a/checkpoints/step_00002000.safetensors,0.82,0.9
runs/a/checkpoints/step_00001000.safetensors,0.80,0.9
runs/b_views/checkpoints/step_00000500.safetensors,0.85,0.9
models/checkpoints/release.safetensors,0.86,0.9
"""


def test_rows_become_sorted_curves_with_fine_tunes_after_their_start(tmp_path):
    table = tmp_path / "t.csv"
    table.write_text(TABLE)
    got = curves(table, {"b_views": 6000})
    # the release row names no step: not on a curve
    assert got == {"a": [(1000, 0.80), (2000, 0.82)], "b_views": [(6500, 0.85)]}


def test_a_bad_offset_is_one_line(tmp_path):
    table = tmp_path / "t.csv"
    table.write_text(TABLE)
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "plot_step_curve.py"),
                           str(table), "--offset", "b_views:6000"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines() == [
        "--offset: expected RUN=STEPS,..., got 'b_views:6000'"]
