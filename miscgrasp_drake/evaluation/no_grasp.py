"""Why rounds end with no grasp: what detection was shown in the state where it found none.

A low-threshold run (``evaluate --threshold 0.05 --max-grasps 1``) read at a threshold T
(``threshold_sweep.truncate_round``) ends with no grasp at the first planner call whose best
passing grasp has quality < T. That call's detection funnel (``RoundLog.planner_stats``,
``inference.detect_gripper_grasps``' ``funnel``) says which of two things happened:

* ``below threshold``: the network's best smoothed quality in the valid band is < T: it
  proposed nothing at T;
* ``checks rejected``: candidates at or above T existed, and the checks (table, gripper
  sweep, yaw) rejected every one of them. Such candidates can lie where no camera looked: the
  valid band (VGN's) reaches two voxels into unobserved space, and at the workspace's lower
  corners the network scores that boundary like a surface.

The low run also shows what the state held: how many objects were left, and the best grasp
below T that passed the checks (the one the low run executed there), its quality and whether
it succeeded. Runs from before the funnel was
logged carry no ``planner_stats`` and are reported as such.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Iterable

import numpy as np

from miscgrasp_drake.evaluation.clutter_removal import RoundLog
from miscgrasp_drake.evaluation.threshold_sweep import truncate_round
from miscgrasp_drake.grasp_protocol import StopReason

CAUSES = ("below threshold", "checks rejected", "not logged")


@dc.dataclass(frozen=True)
class NoGraspState:
    """The state in which a round read at ``threshold`` found no grasp."""

    round_index: int
    cause: str  # one of CAUSES
    best_quality: float | None  # the network's best smoothed quality there (None: not logged)
    proposed: int | None  # candidates at the low run's threshold after NMS
    objects_left: int
    next_grasp_success: bool | None  # the low run's grasp below the threshold (None: none)
    next_grasp_quality: float | None = None  # its quality: the best passing grasp there


def no_grasp_state(log: RoundLog, threshold: float) -> NoGraspState | None:
    """The no-grasp state of ``log`` (a low-threshold round) read at ``threshold``, or None
    when the round read there ends otherwise."""
    cut = truncate_round(log, threshold)
    if cut.end_reason != StopReason.NO_GRASP.value:
        return None
    call = len(cut.attempts)  # the planner call that found nothing at the threshold
    stats = log.planner_stats[call] if call < len(log.planner_stats) else None
    following = log.attempts[call] if call < len(log.attempts) else None
    objects_left = (following.objects_before if following is not None
                    else log.object_count - log.successes)
    if stats is None or "best_quality" not in stats:
        cause, best, proposed = "not logged", None, None
    else:
        best, proposed = float(stats["best_quality"]), int(stats["proposed"])
        cause = "below threshold" if best < threshold else "checks rejected"
    return NoGraspState(log.round_index, cause, best, proposed, objects_left,
                        None if following is None else bool(following.success),
                        None if following is None else float(following.quality))


def summarize_no_grasp(logs: Iterable[RoundLog], threshold: float) -> dict:
    """Counts and shares of the no-grasp states of ``logs`` at ``threshold``."""
    logs = list(logs)
    states = [s for s in (no_grasp_state(g, threshold) for g in logs) if s is not None]
    row: dict = {"rounds": len(logs), "no-grasp ends": len(states),
                 "no-grasp %": 100.0 * len(states) / max(len(logs), 1)}
    for c in CAUSES:
        row[f"{c} %"] = 100.0 * sum(s.cause == c for s in states) / max(len(states), 1)
    best = [s.best_quality for s in states if s.best_quality is not None]
    row["best quality (median)"] = float(np.median(best)) if best else float("nan")
    row["objects left (mean)"] = (float(np.mean([s.objects_left for s in states]))
                                  if states else float("nan"))
    nxt = [s.next_grasp_success for s in states if s.next_grasp_success is not None]
    row["next grasp below T"] = len(nxt)
    row["its success %"] = 100.0 * sum(nxt) / len(nxt) if nxt else float("nan")
    qualities = [s.next_grasp_quality for s in states if s.next_grasp_quality is not None]
    row["its quality (median)"] = float(np.median(qualities)) if qualities else float("nan")
    return row
