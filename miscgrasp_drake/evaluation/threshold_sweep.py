"""Every detection threshold from one benchmark run, by truncating its rounds.

A round run at threshold T is, attempt for attempt, the first part of the same round run at any
lower threshold T₀, ending at the first executed grasp of quality < T (where detection at T
finds nothing: ``no_grasp``). Why this is exact:

* the benchmark executes the best grasp that passes the checks (``clutter_removal``);
  detection at T returns the same grasp when its quality is ≥ T and none otherwise —
  thresholding before NMS never changes which voxels above T are maxima, and the checks judge
  each grasp alone (``inference.detect_gripper_grasps``; best-first with ``max_grasps``);
* the simulation is deterministic (same seed, same result: ``test_determinism``), so until
  that grasp both rounds see the same scenes;
* the failure limit and the attempt cap count the same attempts.

``tests/test_threshold_sweep.py`` runs a round at two thresholds and checks the truncation
against the real run. One low-threshold run thus gives the whole success/declutter trade-off
of a checkpoint at the cost of its longest run, and a threshold can be *chosen* on one set of
runs (tuning scenes of the training objects) and *read* on another (the benchmark) without
running the benchmark again.

The rule that chooses (``choose_threshold``): fit the tuning runs' grasp success against
quality, non-decreasing (isotonic), and detect down to where a grasp becomes more likely to
fail than to succeed.
"""

from __future__ import annotations

import dataclasses as dc
import json
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from miscgrasp_drake.atomic import atomic_write_text
from miscgrasp_drake.errors import UserError
from miscgrasp_drake.evaluation.clutter_removal import (
    RoundLog,
    load_rounds,
    round_path,
    write_tables,
)
from miscgrasp_drake.evaluation.metrics import summarize
from miscgrasp_drake.grasp_protocol import StopReason

#: The thresholds a sweep reports by default.
SWEEP_GRID = tuple(round(t, 2) for t in np.arange(0.05, 0.951, 0.05))


def truncate_round(log: RoundLog, threshold: float) -> RoundLog:
    """``log`` as the same round run at ``threshold`` (≥ the run's own threshold)."""
    kept = []
    for a in log.attempts:
        if a.quality < threshold:
            break
        kept.append(a)
    if len(kept) == len(log.attempts):
        return log
    # The planner was called once per attempt and once more to find nothing.
    share = (len(kept) + 1) / (len(log.attempts) + 1)
    return dc.replace(log, attempts=kept, end_reason=StopReason.NO_GRASP.value,
                      wall_time=log.wall_time * share,
                      planner_stats=log.planner_stats[:len(kept) + 1])


def run_threshold(run_dir: str | Path) -> float:
    """The detection threshold a benchmark run used (its ``run.json``)."""
    meta_file = Path(run_dir) / "run.json"
    if not meta_file.is_file():
        raise UserError(f"{run_dir}: no run.json (not a `miscgrasp evaluate` run folder)")
    meta = json.loads(meta_file.read_text())
    if meta.get("experiment", {}).get("rescan"):
        raise UserError(f"{run_dir}: a run with --rescan cannot be read at another threshold "
                        f"(where it rescanned depends on the threshold it ran at)")
    t = (meta.get("planner_config") or {}).get("threshold")
    if t is None:
        raise UserError(f"{run_dir}: the run records no detection threshold (a heuristic "
                        f"planner?); only network runs can be swept")
    return float(t)


def _check_threshold(run_dir: Path, threshold: float) -> None:
    t0 = run_threshold(run_dir)
    if threshold < t0 - 1e-9:
        raise UserError(f"{run_dir} ran at threshold {t0:g}: thresholds below it cannot be "
                        f"read from its rounds (got {threshold:g})")


def sweep_rows(run_dir: str | Path, thresholds: Iterable[float] = SWEEP_GRID) -> list[dict]:
    """SR, DR (with their intervals), grasps and no-grasp ends at each threshold ≥ the run's."""
    run_dir = Path(run_dir)
    t0 = run_threshold(run_dir)
    logs = load_rounds(run_dir)
    if not logs:
        raise UserError(f"{run_dir}: no completed rounds")
    rows = []
    for t in sorted(thresholds):
        if t < t0 - 1e-9:
            continue
        s = summarize([truncate_round(r, t) for r in logs])
        rows.append({"threshold": float(t), "rounds": s.rounds, "grasps": s.grasps,
                     "SR": s.sr, "SR low": s.sr_interval.low, "SR high": s.sr_interval.high,
                     "DR": s.dr, "DR low": s.dr_interval.low, "DR high": s.dr_interval.high,
                     "no-grasp ends %": s.no_grasp_share})
    return rows


def attempt_outcomes(run_dirs: Sequence[str | Path]) -> tuple[np.ndarray, np.ndarray]:
    """Qualities and successes of every executed grasp of the runs (the tuning evidence)."""
    q, y = [], []
    for d in run_dirs:
        for r in load_rounds(d):
            for a in r.attempts:
                q.append(a.quality)
                y.append(a.success)
    return np.array(q, dtype=float), np.array(y, dtype=bool)


def isotonic_success(qualities: np.ndarray, successes: np.ndarray) -> np.ndarray:
    """P(success | quality) fitted non-decreasing in quality (pool-adjacent-violators), at
    each grasp in the order of ``np.argsort(qualities, kind="stable")``."""
    order = np.argsort(qualities, kind="stable")
    y = np.asarray(successes, dtype=float)[order]
    means, sizes = [], []
    for v in y:
        means.append(v)
        sizes.append(1)
        while len(means) > 1 and means[-2] > means[-1]:
            n = sizes[-2] + sizes[-1]
            m = (means[-2] * sizes[-2] + means[-1] * sizes[-1]) / n
            means[-2:], sizes[-2:] = [m], [n]
    return np.repeat(means, sizes)


def choose_threshold(qualities: np.ndarray, successes: np.ndarray, *,
                     grid: Sequence[float] = SWEEP_GRID, floor: float | None = None,
                     bin_width: float = 0.1) -> dict:
    """The lowest grid threshold above every grasp more likely to fail than to succeed.

    P(success | quality) is fitted non-decreasing in quality (``isotonic_success``: thin
    quality ranges borrow from their neighbours instead of deciding alone); the threshold is
    the lowest grid value above the best-scored grasp whose fitted success is < 50 %
    (``floor``, the runs' own threshold, when none is).

    Returns ``{"threshold", "rule", "bins": [{"from", "to", "grasps", "success %"}]}`` (the
    bins only for reading; the fit decides).
    """
    q, y = np.asarray(qualities, dtype=float), np.asarray(successes, dtype=bool)
    if len(q) == 0:
        raise UserError("no executed grasps to choose a threshold from")
    grid = sorted(t for t in grid if floor is None or t >= floor - 1e-9)
    fitted = isotonic_success(q, y)
    q_sorted = q[np.argsort(q, kind="stable")]
    bad = q_sorted[fitted < 0.5]
    if len(bad) == 0:
        chosen = float(grid[0])
    else:
        above = [t for t in grid if t > bad.max() + 1e-12]
        chosen = float(above[0]) if above else float(grid[-1])
    edges = np.arange(0.0, 1.0 + 1e-9, bin_width)
    bins = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (q >= lo) & (q < hi)
        if inside.any():
            bins.append({"from": float(lo), "to": float(hi), "grasps": int(inside.sum()),
                         "success %": 100.0 * float(y[inside].mean())})
    return {"threshold": chosen, "bins": bins,
            "rule": "lowest threshold above every grasp whose success, fitted non-decreasing "
                    "in quality, is < 50 %"}


def choose_from_runs(run_dirs: Sequence[str | Path], **kwargs) -> dict:
    """``choose_threshold`` on the executed grasps of tuning runs, floored at the highest
    threshold any of them ran at (nothing below it was observed)."""
    return choose_threshold(*attempt_outcomes(run_dirs),
                            floor=max(run_threshold(d) for d in run_dirs), **kwargs)


def derive_run(run_dir: str | Path, threshold: float, out_dir: str | Path,
               name: str | None = None) -> Path:
    """Writes the run at ``threshold`` read from ``run_dir`` as a run folder of its own (for
    ``benchmark-tables``), its ``run.json`` saying where it came from."""
    run_dir, out = Path(run_dir), Path(out_dir)
    _check_threshold(run_dir, threshold)
    if out.resolve() == run_dir.resolve():
        raise UserError("the derived run needs a folder of its own")
    meta = json.loads((run_dir / "run.json").read_text())
    meta["planner_config"]["threshold"] = float(threshold)
    if name:
        meta["planner"] = name
    meta["derived"] = {"from": str(run_dir), "threshold": float(threshold),
                       "method": "rounds truncated at the first grasp below the threshold "
                                 "(evaluation.threshold_sweep); wall times prorated"}
    logs = [truncate_round(r, threshold) for r in load_rounds(run_dir)]
    if name:
        logs = [dc.replace(r, planner=name) for r in logs]
    (out / "rounds").mkdir(parents=True, exist_ok=True)
    for r in logs:
        r.save(round_path(out, r.round_index))
    atomic_write_text(out / "run.json", json.dumps(meta, indent=1))
    write_tables(logs, out)
    return out
