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

Intervals (``bootstrap_interval``, ``paired_difference``): 95 % percentile bootstrap over
rounds. A bootstrap sample draws as many rounds as the run has, with replacement, and
recomputes the *pooled* rate (Σ numerators / Σ denominators over the drawn rounds), so the
interval is for the same statistic as the headline number. The paired difference resamples
the same round indices for both planners (they ran on identical scenes), which removes the
scene-to-scene variance that both share. The resampling RNG has a fixed seed
(``BOOTSTRAP_SEED``) and ``BOOTSTRAP_SAMPLES`` draws, so a table is reproducible to the digit.
Across training seeds (``across_seeds``) there are too few values to bootstrap: that interval
is Student's t on the per-seed rates.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Mapping, Sequence

import numpy as np

from miscgrasp_drake.evaluation.clutter_removal import RoundLog, round_seed

EGAD_CLASSES = ("easy", "medium", "hard")
#: Fixed seed and size of every bootstrap in the tables (reproducible intervals).
BOOTSTRAP_SEED = 18
BOOTSTRAP_SAMPLES = 10000
BOOTSTRAP_LEVEL = 0.95
BOOTSTRAP_METHOD = "95 % percentile bootstrap over rounds (10,000 resamples, seed 18)"


def _pct(num: float, den: float) -> float:
    return float(100.0 * num / den) if den > 0 else float("nan")


# -- intervals ---------------------------------------------------------------------------------
@dc.dataclass(frozen=True)
class Interval:
    """An estimate with its interval (same units as the estimate).

    ``n`` is the number of rounds (or seeds) the interval is over; ``method`` says how it was
    computed, for the table notes.
    """

    estimate: float
    low: float
    high: float
    n: int
    level: float = BOOTSTRAP_LEVEL
    method: str = BOOTSTRAP_METHOD

    def scaled(self, k: float) -> Interval:
        return dc.replace(self, estimate=k * self.estimate, low=k * self.low, high=k * self.high)

    def format(self, digits: int = 1) -> str:
        """``12.5 [8.1, 17.0]`` (``–`` when undefined; ``33.3 (1 round: no interval)`` for a
        bootstrap over one round, whose resamples are all that round)."""
        if not np.isfinite(self.estimate):
            return "–"
        if not (np.isfinite(self.low) and np.isfinite(self.high)):
            return f"{self.estimate:.{digits}f}"
        if self.n == 1 and "over rounds" in self.method:
            return f"{self.estimate:.{digits}f} (1 round: no interval)"
        return f"{self.estimate:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"

    def to_dict(self) -> dict:
        return dc.asdict(self)


NAN_INTERVAL = Interval(float("nan"), float("nan"), float("nan"), 0)


def bootstrap_indices(n: int, *, samples: int = BOOTSTRAP_SAMPLES,
                      seed: int = BOOTSTRAP_SEED) -> np.ndarray:
    """(samples, n) round indices drawn with replacement, from a fixed-seed generator."""
    return np.random.default_rng(seed).integers(0, n, size=(samples, n))


def _ratio_draws(num: np.ndarray, den: np.ndarray | None, idx: np.ndarray) -> np.ndarray:
    if den is None:
        return num[idx].mean(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return num[idx].sum(axis=1) / den[idx].sum(axis=1)


def _as_arrays(num, den):
    num = np.asarray(num, dtype=float).reshape(-1)
    if den is not None:
        den = np.asarray(den, dtype=float).reshape(-1)
        if den.shape != num.shape:
            raise ValueError(f"{len(num)} numerators but {len(den)} denominators")
    return num, den


def _percentiles(draws: np.ndarray, level: float) -> tuple[float, float]:
    draws = draws[np.isfinite(draws)]  # resamples whose denominator is 0 (no attempts)
    if len(draws) == 0:
        return float("nan"), float("nan")
    a = 100.0 * (1.0 - level) / 2.0
    lo, hi = np.percentile(draws, [a, 100.0 - a])
    return float(lo), float(hi)


def _estimate(num: np.ndarray, den: np.ndarray | None) -> float:
    if den is None:
        return float(num.mean()) if len(num) else float("nan")
    return float(num.sum() / den.sum()) if den.sum() > 0 else float("nan")


def bootstrap_interval(num: Sequence[float], den: Sequence[float] | None = None, *,
                       level: float = BOOTSTRAP_LEVEL, samples: int = BOOTSTRAP_SAMPLES,
                       seed: int = BOOTSTRAP_SEED) -> Interval:
    """Percentile-bootstrap interval over rounds of a pooled rate Σ num / Σ den.

    Args:
        num, den: one value per round (e.g. successes and attempts, or cleared and objects).
            Without ``den`` the statistic is the mean of ``num``.
        level: coverage (0.95).
        samples, seed: bootstrap resamples and the RNG seed (fixed: reproducible tables).

    Returns:
        ``Interval`` of the pooled rate (a fraction; ``.scaled(100)`` for percent).
    """
    num, den = _as_arrays(num, den)
    n = len(num)
    if n == 0:
        return dc.replace(NAN_INTERVAL, level=level)
    est = _estimate(num, den)
    lo, hi = _percentiles(_ratio_draws(num, den, bootstrap_indices(n, samples=samples,
                                                                   seed=seed)), level)
    return Interval(est, lo, hi, n, level)


def paired_difference(a_num: Sequence[float], a_den: Sequence[float] | None,
                      b_num: Sequence[float], b_den: Sequence[float] | None, *,
                      level: float = BOOTSTRAP_LEVEL, samples: int = BOOTSTRAP_SAMPLES,
                      seed: int = BOOTSTRAP_SEED) -> Interval:
    """Paired bootstrap of rate(A) − rate(B) over rounds both ran on the same scenes.

    Round ``i`` of A and round ``i`` of B must be the same scene (``pair_rounds``); each
    resample draws one set of round indices and recomputes both pooled rates on it.
    """
    a_num, a_den = _as_arrays(a_num, a_den)
    b_num, b_den = _as_arrays(b_num, b_den)
    if len(a_num) != len(b_num):
        raise ValueError(f"paired rounds differ in number: {len(a_num)} vs {len(b_num)}")
    n = len(a_num)
    if n == 0:
        return dc.replace(NAN_INTERVAL, level=level)
    idx = bootstrap_indices(n, samples=samples, seed=seed)
    draws = _ratio_draws(a_num, a_den, idx) - _ratio_draws(b_num, b_den, idx)
    lo, hi = _percentiles(draws, level)
    est = _estimate(a_num, a_den) - _estimate(b_num, b_den)
    return Interval(est, lo, hi, n, level, "paired " + BOOTSTRAP_METHOD)


def across_seeds(values: Sequence[float], *, level: float = BOOTSTRAP_LEVEL) -> Interval:
    """Mean ± Student-t interval of one number over training seeds (no interval for one)."""
    from scipy import stats

    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    method = f"mean and {100 * level:.0f} % Student-t interval over training seeds"
    if len(v) == 0:
        return Interval(float("nan"), float("nan"), float("nan"), 0, level, method)
    m = float(v.mean())
    if len(v) == 1:
        return Interval(m, float("nan"), float("nan"), 1, level, method)
    half = float(stats.t.ppf(0.5 + level / 2, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))
    return Interval(m, m - half, m + half, len(v), level, method)


def round_rates(logs: Sequence[RoundLog]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per-round (numerator, denominator) of SR (successes, attempts) and DR (cleared, objects)."""
    return {"sr": (np.array([r.successes for r in logs], float),
                   np.array([len(r.attempts) for r in logs], float)),
            "dr": (np.array([r.cleared for r in logs], float),
                   np.array([r.object_count for r in logs], float))}


def rate_intervals(logs: Sequence[RoundLog], **kw) -> dict[str, Interval]:
    """SR and DR of ``logs`` in percent, each with its bootstrap interval over the rounds."""
    return {k: bootstrap_interval(num, den, **kw).scaled(100.0)
            for k, (num, den) in round_rates(logs).items()}


def pair_rounds(logs_a: Sequence[RoundLog], logs_b: Sequence[RoundLog]
                ) -> tuple[list[RoundLog], list[RoundLog]]:
    """The rounds both runs completed, aligned by index; raises if their scenes differ."""
    by_b = {r.round_index: r for r in logs_b}
    a_out, b_out = [], []
    for ra in sorted(logs_a, key=lambda r: r.round_index):
        rb = by_b.get(ra.round_index)
        if rb is None:
            continue
        if ra.scene_seed != rb.scene_seed:
            raise ValueError(f"round {ra.round_index}: scene seeds differ ({ra.scene_seed} vs "
                             f"{rb.scene_seed}); the runs used different run seeds or "
                             f"experiments")
        a_out.append(ra)
        b_out.append(rb)
    return a_out, b_out


def paired_comparison(logs_a: Sequence[RoundLog], logs_b: Sequence[RoundLog],
                      **kw) -> dict[str, Interval]:
    """SR and DR of A − B in percentage points on their common rounds (paired bootstrap)."""
    a, b = pair_rounds(rounds_of(logs_a), rounds_of(logs_b))
    ra, rb = round_rates(a), round_rates(b)
    return {k: paired_difference(*ra[k], *rb[k], **kw).scaled(100.0) for k in ("sr", "dr")}


SEED_DIFFERENCE_METHOD = ("mean over training seeds and 95 % Student-t interval (Welch's "
                          "over both methods' seeds; one-sample over the per-seed paired "
                          "differences when one side has a single run), on the rounds all "
                          "runs share")


def difference_across_seeds(runs_a: Mapping[object, Sequence[RoundLog]],
                            runs_b: Mapping[object, Sequence[RoundLog]], *,
                            level: float = BOOTSTRAP_LEVEL) -> dict[str, Interval]:
    """SR and DR of A − B (percentage points) when A or B has several training seeds.

    ``runs_a`` / ``runs_b`` map a training seed to its run on one experiment: its rounds, or
    its ``RunTotals`` where only those were kept (then every run must hold exactly the
    rounds of those totals). Every run is cut to the rounds they all completed (same scenes,
    checked as ``pair_rounds`` does), so the scene-to-scene variance is common to all and cancels in the difference; what is left is
    the seeds' spread, the part the paper's single runs cannot show. Two seeded sides: Welch's
    t on the per-seed pooled rates (the seeds of A and B are independent trainings). A side
    with a single run (the heuristic, a one-seed checkpoint): the per-seed differences against
    it and a one-sample t. ``n`` of each interval is the number of rounds used.
    """
    from scipy import stats

    if len(runs_a) < 2 and len(runs_b) < 2:
        raise ValueError("difference_across_seeds needs several seeds on one side; "
                         "use paired_comparison for two single runs")
    all_runs = [*runs_a.values(), *runs_b.values()]
    with_rounds = [run for run in all_runs if not isinstance(run, RunTotals)]
    totals = [run for run in all_runs if isinstance(run, RunTotals)]
    common = set.intersection(*({r.round_index for r in logs} for logs in with_rounds),
                              *(set(range(t.rounds)) for t in totals))
    if not common:
        raise ValueError("the runs share no rounds")
    if with_rounds:
        reference = {r.round_index: r.scene_seed for r in with_rounds[0]}
        for logs in with_rounds[1:]:
            for r in logs:
                if r.round_index in common and r.scene_seed != reference[r.round_index]:
                    raise ValueError(f"round {r.round_index}: scene seeds differ "
                                     f"({r.scene_seed} vs {reference[r.round_index]})")
    for t in totals:
        t.check_pairs_with(with_rounds[0] if with_rounds else [], common)
        if any(u.run_seed != t.run_seed for u in totals):
            raise ValueError("run totals of different run seeds do not compare")

    def rates(logs) -> dict[str, float]:
        if isinstance(logs, RunTotals):
            return {"sr": logs.sr, "dr": logs.dr}
        kept = [r for r in logs if r.round_index in common]
        return {k: 100.0 * _estimate(num, den) for k, (num, den) in round_rates(kept).items()}

    ra = [rates(logs) for logs in runs_a.values()]
    rb = [rates(logs) for logs in runs_b.values()]
    out = {}
    for k in ("sr", "dr"):
        a = np.array([x[k] for x in ra])
        b = np.array([x[k] for x in rb])
        if len(a) == 1 or len(b) == 1:  # numpy broadcasts the single run over the seeds
            d = across_seeds(a - b, level=level)
            est, lo, hi = d.estimate, d.low, d.high
        else:
            va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
            est = float(a.mean() - b.mean())
            se = float(np.sqrt(va + vb))
            if se == 0.0:
                lo = hi = est
            else:
                df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
                half = float(stats.t.ppf(0.5 + level / 2, df)) * se
                lo, hi = est - half, est + half
        out[k] = Interval(est, lo, hi, len(common), level, SEED_DIFFERENCE_METHOD)
    return out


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
    sr_interval: Interval = NAN_INTERVAL  # percent, bootstrap over rounds
    dr_interval: Interval = NAN_INTERVAL
    end_reasons: dict[str, int] = dc.field(default_factory=dict)  # rounds per end reason
    round_time_mean: float = float("nan")  # wall seconds per round

    @property
    def no_grasp_share(self) -> float:
        """Percent of rounds that ended because the planner returned no grasp."""
        return _pct(self.end_reasons.get("no_grasp", 0), self.rounds)

    def to_dict(self) -> dict:
        return dc.asdict(self)


TOTALS_FILE = "totals.json"


@dc.dataclass(frozen=True)
class RunTotals:
    """A benchmark run known by its totals alone, its rounds not kept (``totals.json`` in a
    run folder, beside no ``rounds/``): enough for a seed-mean row and for differences across
    training seeds, which read one rate a seed, never for a paired bootstrap, which resamples
    rounds. ``source`` says where the numbers come from. Rates in percent, times in seconds;
    the rounds are ``0 … rounds − 1`` of run seed ``run_seed`` (``round_seed``)."""

    experiment: str
    planner: str
    run_seed: int
    rounds: int
    sr: float
    dr: float
    first_grasp_sr: float
    planning_time_mean: float
    round_time_mean: float
    end_reasons: dict[str, int]
    source: str
    sr_interval: Interval = NAN_INTERVAL
    dr_interval: Interval = NAN_INTERVAL

    @property
    def no_grasp_share(self) -> float:
        return _pct(self.end_reasons.get("no_grasp", 0), self.rounds)

    def to_dict(self) -> dict:
        """JSON fields; a single run's intervals as ``[low, high]`` where they are known."""
        d = dc.asdict(self)
        for k in ("sr", "dr"):
            iv = d.pop(f"{k}_interval")
            if np.isfinite(iv["low"]) and np.isfinite(iv["high"]):
                d[f"{k}_interval"] = [iv["low"], iv["high"]]
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> RunTotals:
        intervals = ("sr_interval", "dr_interval")
        fields = {f.name for f in dc.fields(cls)} - set(intervals)
        missing = sorted(fields - set(d))
        if missing:
            raise ValueError(f"run totals lack {', '.join(missing)}")
        kw = {k: d[k] for k in fields}
        for k in intervals:
            if k in d:
                low, high = (float(x) for x in d[k])
                kw[k] = Interval(float(d[k.split("_")[0]]), low, high, int(d["rounds"]),
                                 BOOTSTRAP_LEVEL, BOOTSTRAP_METHOD)
        return cls(**kw)

    @classmethod
    def from_rounds(cls, logs: Sequence[RoundLog], run_seed: int, source: str) -> RunTotals:
        """The totals of a run's rounds (``summarize``'s numbers)."""
        if not logs:
            raise ValueError("no rounds to total")
        if sorted(r.round_index for r in logs) != list(range(len(logs))):
            raise ValueError("totals are of rounds 0 … n − 1: the run has gaps")
        if any(r.scene_seed != round_seed(run_seed, r.round_index) for r in logs):
            raise ValueError(f"the rounds were not played with run seed {run_seed}")
        m = summarize(logs)
        return cls(experiment=logs[0].experiment, planner=logs[0].planner,
                   run_seed=int(run_seed), rounds=m.rounds, sr=m.sr, dr=m.dr,
                   first_grasp_sr=m.first_grasp_sr, planning_time_mean=m.planning_time_mean,
                   round_time_mean=m.round_time_mean, end_reasons=dict(m.end_reasons),
                   source=source, sr_interval=m.sr_interval, dr_interval=m.dr_interval)

    def check_pairs_with(self, logs: Sequence[RoundLog], common: set[int]) -> None:
        """Raises unless ``common`` is all of this run's rounds and ``logs`` (a run with its
        rounds) played the same scenes on them."""
        if common != set(range(self.rounds)):
            raise ValueError(f"{self.planner} holds totals over rounds 0–{self.rounds - 1} "
                             f"only: it compares with runs of exactly those rounds")
        other = sorted(r.round_index for r in logs if r.round_index in common
                       and r.scene_seed != round_seed(self.run_seed, r.round_index))
        if other:
            # A scene that fails to settle is rebuilt from a derived seed; whether it settles
            # can differ between processors, so runs from two machine kinds may part here.
            raise ValueError(f"{logs[0].planner} played round(s) "
                             f"{', '.join(map(str, other))} on other scenes than run seed "
                             f"{self.run_seed}'s, which {self.planner}'s totals assume "
                             f"(scenes rebuilt after failing to settle, or another run seed)")


def rounds_of(run: Sequence[RoundLog] | RunTotals) -> Sequence[RoundLog]:
    """The rounds of a run; a run of totals alone has none to resample or pair."""
    if isinstance(run, RunTotals):
        raise ValueError(f"{run.planner} holds totals only ({run.source}): no rounds to pair")
    return run


def summarize(logs: Sequence[RoundLog]) -> ExperimentMetrics:
    """SR / DR (pooled and per-round means, with bootstrap intervals), first-grasp success,
    end reasons and timings."""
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
    ci = rate_intervals(logs) if logs else {"sr": NAN_INTERVAL, "dr": NAN_INTERVAL}
    reasons: dict[str, int] = {}
    for r in logs:
        reasons[r.end_reason] = reasons.get(r.end_reason, 0) + 1
    return ExperimentMetrics(
        rounds=len(logs), grasps=grasps, successes=succ, objects=objects, cleared=cleared,
        sr=_pct(succ, grasps), dr=_pct(cleared, objects),
        sr_round_mean=100.0 * float(np.mean(sr_rounds)) if sr_rounds else nan,
        dr_round_mean=100.0 * float(np.mean(dr_rounds)) if dr_rounds else nan,
        first_grasp_sr=100.0 * float(np.mean(firsts)) if firsts else nan,
        no_grasp_rounds=sum(1 for r in logs if not r.attempts),
        planning_time_mean=float(np.mean(plan)) if plan else nan,
        planning_time_median=float(np.median(plan)) if plan else nan,
        integration_time_mean=float(np.mean(integ)) if integ else nan,
        sr_interval=ci["sr"], dr_interval=ci["dr"], end_reasons=reasons,
        round_time_mean=float(np.mean([r.wall_time for r in logs])) if logs else nan)


@dc.dataclass
class EgadSingleMetrics:
    """EGAD-Single per class: SR, DR (percent) and score (out of 100; overall out of 300)."""

    sr: dict[str, float]
    dr: dict[str, float]
    score: dict[str, float]
    rounds: dict[str, int]
    overall_score: float
    missing: list[str]  # class-table objects with no round log
    sr_interval: dict[str, Interval] = dc.field(default_factory=dict)  # percent
    dr_interval: dict[str, Interval] = dc.field(default_factory=dict)
    score_interval: dict[str, Interval] = dc.field(default_factory=dict)  # out of 100
    overall_interval: Interval = NAN_INTERVAL  # out of 300

    def to_dict(self) -> dict:
        return dc.asdict(self)


def egad_single_metrics(logs: Sequence[RoundLog],
                        classes: Mapping[str, tuple[str, float]]) -> EgadSingleMetrics:
    """Per-class metrics; ``classes`` maps an object name (``A0-small``) to (class, weight).

    Objects of the table without a round (an unfinished run) count as not cleared in the
    score and are listed in ``missing``; each round holds one object (its first name).

    Intervals: SR and DR per class by the bootstrap over the class's rounds; the score per
    class by resampling the class's objects (missing ones as not cleared) and renormalising
    their weights to 100, the overall score as the sum of independent per-class resamples.
    """
    by_name = {r.object_names[0]: r for r in logs if r.object_names}
    sr, dr, score, rounds = {}, {}, {}, {}
    sr_ci, dr_ci, score_ci, score_draws = {}, {}, {}, []
    for k, cls in enumerate(EGAD_CLASSES):
        names = [n for n, (c, _) in classes.items() if c == cls]
        rs = [by_name[n] for n in names if n in by_name]
        ci = rate_intervals(rs) if rs else {"sr": NAN_INTERVAL, "dr": NAN_INTERVAL}
        sr_ci[cls], dr_ci[cls] = ci["sr"], ci["dr"]
        w = np.array([classes[n][1] for n in names], float)
        c = np.array([float(n in by_name and by_name[n].cleared > 0) for n in names])
        if len(w):
            idx = bootstrap_indices(len(w), seed=BOOTSTRAP_SEED + 1 + k)
            draws = 100.0 * _ratio_draws(w * c, w, idx)
            lo, hi = _percentiles(draws, BOOTSTRAP_LEVEL)
            score_ci[cls] = Interval(float(w @ c), lo, hi, len(w),
                                     method="percentile bootstrap over the class's objects")
            score_draws.append(draws)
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
    overall = float(sum(score.values()))
    overall_ci = NAN_INTERVAL
    if score_draws:
        lo, hi = _percentiles(np.sum(score_draws, axis=0), BOOTSTRAP_LEVEL)
        overall_ci = Interval(overall, lo, hi, len(classes),
                              method="sum of per-class bootstraps over objects")
    return EgadSingleMetrics(sr, dr, score, rounds, overall, missing, sr_ci, dr_ci, score_ci,
                             overall_ci)
