"""benchmarks/no_grasp_states.py: which recorded state a round read at a threshold ended in."""

import sys
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from no_grasp_states import no_grasp_states  # noqa: E402


def _round(index, qualities, end_reason):
    attempts = [SimpleNamespace(index=i, quality=q) for i, q in enumerate(qualities)]
    return SimpleNamespace(round_index=index, attempts=attempts, end_reason=end_reason)


def test_the_state_is_before_the_first_grasp_below_the_threshold_or_after_the_last():
    logs = [_round(0, [0.9, 0.8, 0.3, 0.9], "cleared"),   # read at 0.5: ends before attempt 2
            _round(1, [0.9, 0.7], "no_grasp"),              # the run itself found nothing
            _round(2, [0.9, 0.6], "max_failures"),          # ends otherwise at 0.5
            _round(3, [], "no_grasp")]                     # nothing at all: the initial scene
    got = [(r, a and a.index, after) for r, a, after in no_grasp_states(logs, 0.5)]
    assert got == [(0, 2, False), (1, 1, True), (3, None, True)]
    assert [(r, a and a.index) for r, a, _ in no_grasp_states(logs, 0.95)] == [
        (0, 0), (1, 0), (2, 0), (3, None)]
