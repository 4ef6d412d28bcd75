"""Benchmark metrics from round logs: SR, DR, first-grasp success, timings, EGAD-Single score.

Definitions (paper §IV, VGN's ``clutter_removal.Data``):

* SR = successful grasps / attempted grasps, **pooled over all rounds** (VGN: the mean of
  every grasp's label), in percent.
* DR = objects removed / all objects, **pooled** (Σ cleared / Σ object count over rounds),
  as VGN's ``percent_cleared``. The per-round means are reported too (``sr_round_mean``,
  ``dr_round_mean``); the headline numbers are the pooled ones. One difference from VGN:
  VGN's merge drops rounds in which no grasp was attempted from the DR denominator; here
  they count (their objects were not removed).
* first-grasp success: fraction of rounds whose first attempt succeeded, among rounds with
  at least one attempt.
* EGAD-Single: per class (easy / medium / hard) SR and DR over the class's rounds, and the
  score Σ wᵢ·clearedᵢ with the class's weights summing to 100, so the overall score is out of
  300 (``egad_classes`` computes the weights).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Mapping, Sequence

import numpy as np

from miscgrasp_drake.benchmark.clutter_removal import RoundLog

EGAD_CLASSES = ("easy", "medium", "hard")


def _pct(num: float, den: float) -> float:
    return float(100.0 * num / den) if den > 0 else float("nan")


@dc.dataclass
class ExperimentMetrics:
    """Summary of one planner on one experiment (rates in percent, times in seconds)."""

    rounds: int
    grasps: int
    successes: int
    objects: int
    cleared: int
    sr: float
    dr: float
    sr_round_mean: float
    dr_round_mean: float
    first_grasp_sr: float
    no_grasp_rounds: int
    planning_time_mean: float
    planning_time_median: float
    integration_time_mean: float

    def to_dict(self) -> dict:
        return dc.asdict(self)


def summarize(logs: Sequence[RoundLog]) -> ExperimentMetrics:
    """SR / DR (pooled and per-round means), first-grasp success and timings."""
    grasps = sum(len(r.attempts) for r in logs)
    succ = sum(r.successes for r in logs)
    objects = sum(r.object_count for r in logs)
    cleared = sum(r.cleared for r in logs)
    sr_rounds = [r.successes / len(r.attempts) for r in logs if r.attempts]
    dr_rounds = [r.cleared / r.object_count for r in logs if r.object_count > 0]
    firsts = [r.attempts[0].success for r in logs if r.attempts]
    plan = [a.planning_time for r in logs for a in r.attempts]
    integ = [a.integration_time for r in logs for a in r.attempts]
    nan = float("nan")
    return ExperimentMetrics(
        rounds=len(logs), grasps=grasps, successes=succ, objects=objects, cleared=cleared,
        sr=_pct(succ, grasps), dr=_pct(cleared, objects),
        sr_round_mean=100.0 * float(np.mean(sr_rounds)) if sr_rounds else nan,
        dr_round_mean=100.0 * float(np.mean(dr_rounds)) if dr_rounds else nan,
        first_grasp_sr=100.0 * float(np.mean(firsts)) if firsts else nan,
        no_grasp_rounds=sum(1 for r in logs if not r.attempts),
        planning_time_mean=float(np.mean(plan)) if plan else nan,
        planning_time_median=float(np.median(plan)) if plan else nan,
        integration_time_mean=float(np.mean(integ)) if integ else nan)


@dc.dataclass
class EgadSingleMetrics:
    """EGAD-Single per class: SR, DR (percent) and score (out of 100; overall out of 300)."""

    sr: dict[str, float]
    dr: dict[str, float]
    score: dict[str, float]
    rounds: dict[str, int]
    overall_score: float
    missing: list[str]  # class-table objects with no round log

    def to_dict(self) -> dict:
        return dc.asdict(self)


def egad_single_metrics(logs: Sequence[RoundLog],
                        classes: Mapping[str, tuple[str, float]]) -> EgadSingleMetrics:
    """Per-class metrics; ``classes`` maps an object name (``A0-small``) to (class, weight).

    Objects of the table without a round (an unfinished run) count as not cleared in the
    score and are listed in ``missing``; each round holds one object (its first name).
    """
    by_name = {r.object_names[0]: r for r in logs if r.object_names}
    sr, dr, score, rounds = {}, {}, {}, {}
    for cls in EGAD_CLASSES:
        names = [n for n, (c, _) in classes.items() if c == cls]
        rs = [by_name[n] for n in names if n in by_name]
        att = sum(len(r.attempts) for r in rs)
        sr[cls] = _pct(sum(r.successes for r in rs), att)
        dr[cls] = _pct(sum(r.cleared for r in rs), sum(r.object_count for r in rs))
        score[cls] = float(sum(classes[n][1] for n in names
                               if n in by_name and by_name[n].cleared > 0))
        rounds[cls] = len(rs)
    missing = sorted(n for n in classes if n not in by_name)
    return EgadSingleMetrics(sr, dr, score, rounds, float(sum(score.values())), missing)
