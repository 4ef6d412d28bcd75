"""Result tables in the paper's layout (Tables I–II), with intervals and anchor rows.

Runs are read from ``RUN_ROOT/<experiment>/<method>/`` (``clutter_removal.run_experiment``
output folders). Written to ``out_dir`` (default ``benchmarks/results/`` of the current
directory):

* ``benchmark_multi_object.md`` / ``.csv``: the paper protocol's SR / DR per method for
  EGAD+Adv-Pile, Pile-Pile, Packed-Packed (Table II), each with its 95 % bootstrap interval
  over rounds and the number of rounds; the paired differences; the oracle's ceiling;
  first-grasp success and planning time;
* ``benchmark_giga.md`` / ``.csv``: the same for the ``giga`` protocol (Pile, Packed);
* ``benchmark_egad_single.md`` / ``.csv``: SR / DR per class and the score (Table I);
* ``benchmark_results.png``: SR and DR bars with their intervals, ours next to the anchors.

Rows: every method folder is a row (a learned checkpoint, ``top-down`` the heuristic,
``oracle`` the look-ahead ceiling). Folders named ``NAME@sK`` are training seed K of NAME:
they make one row whose number is the mean over seeds with a Student-t interval, and the
``seeds`` column says how many. Anchor rows follow ours: the MISCGrasp paper's Tables I–II
(PyBullet, 100 rounds, FACTS.md) and GIGA's own Table I for the giga protocol. They come from
other simulators and other checkpoints: a reference, not a target.
"""

from __future__ import annotations

import csv
import dataclasses as dc
import json
import logging
import math
import re
from pathlib import Path

import numpy as np

from miscgrasp_drake.atomic import atomic_write, atomic_write_path, atomic_write_text
from miscgrasp_drake.errors import UserError
from miscgrasp_drake.evaluation.clutter_removal import load_rounds
from miscgrasp_drake.evaluation.metrics import (
    BOOTSTRAP_METHOD,
    EGAD_CLASSES,
    NAN_INTERVAL,
    TOTALS_FILE,
    Interval,
    RunTotals,
    across_seeds,
    difference_across_seeds,
    egad_single_metrics,
    paired_comparison,
    summarize,
)

logger = logging.getLogger(__name__)

#: Relative to the current directory: the repository's results folder when run from its
#: root; an installed package lives in site-packages, where results do not belong.
DEFAULT_OUT = Path("benchmarks") / "results"
MULTI = ("egad-adv-pile", "pile-pile", "packed-packed")
GIGA_MULTI = ("pile-pile-giga", "packed-packed-giga")
#: The validation twins (``experiments.validation_experiment``: training objects, the
#: validation seed): every choice is made on these; the paper has no row for them.
VALIDATION_MULTI = ("pile-pile-val", "packed-packed-val")
TITLES = {"egad-adv-pile": "EGAD+Adv-Pile", "pile-pile": "Pile-Pile",
          "packed-packed": "Packed-Packed", "egad-single": "EGAD-Single",
          "pile-pile-giga": "Pile (giga)", "packed-packed-giga": "Packed (giga)",
          "pile-pile-val": "Pile-Pile (validation)",
          "packed-packed-val": "Packed-Packed (validation)"}
#: Methods that are not learned planners, and how the tables describe them.
REFERENCE_METHODS = {"top-down": "heuristic (top-down, no learning)",
                     "oracle": "ceiling (physics look-ahead oracle)"}
DEFAULT_PAIRS = (("miscgrasp", "vgn"),)

PAPER_SOURCE = "MISCGrasp paper, Table II (PyBullet, 100 rounds; FACTS.md)"
PAPER_EGAD_SOURCE = "MISCGrasp paper, Table I (PyBullet, 147 rounds; FACTS.md)"
GIGA_SOURCE = ("GIGA paper (Jiang et al., RSS 2021), its Table I: 5 objects, one side view, "
               "dex noise, PyBullet; numbers as quoted in issue 18")

#: Paper Table II (SR, DR) and Table I EGAD-Single score (FACTS.md headline numbers).
PAPER_MULTI: dict[str, dict[str, tuple[float, float]]] = {
    "MISCGrasp": {"egad-adv-pile": (75.2, 62.3), "pile-pile": (84.8, 68.2),
                  "packed-packed": (89.5, 83.2)},
    "VGN (same data)": {"egad-adv-pile": (66.0, 48.7), "pile-pile": (76.2, 50.6),
                        "packed-packed": (86.0, 82.6)},
    "VGN (VGN data)": {"egad-adv-pile": (58.0, 36.8), "pile-pile": (75.3, 47.6),
                       "packed-packed": (89.3, 77.3)},
    "GIGA (same data)": {"egad-adv-pile": (14.8, 4.6), "pile-pile": (22.8, 6.4),
                         "packed-packed": (20.1, 5.4)},
}
#: Paper Table II's ablation rows (SR, DR) that our networks match: the skip-connection
#: network (U-Net additions, no IT / ET, no contrast), the InfoNCE contrast, no contrast.
#: In the tables, not the plot; each of our rows is read against its match.
PAPER_ABLATIONS: dict[str, dict[str, tuple[float, float]]] = {
    "paper ablation: skip connection": {"egad-adv-pile": (76.9, 62.5),
                                        "pile-pile": (84.7, 61.3),
                                        "packed-packed": (89.6, 80.5)},
    "paper ablation: InfoNCE (w/ negatives)": {"egad-adv-pile": (74.6, 62.1),
                                               "pile-pile": (84.4, 64.6),
                                               "packed-packed": (91.9, 85.2)},
    "paper ablation: no contrast": {"egad-adv-pile": (73.1, 57.7), "pile-pile": (81.5, 68.0),
                                    "packed-packed": (89.6, 84.6)},
}
#: GIGA's published clutter removal (its Table I), SR / DR, under the giga protocol.
GIGA_MULTI_ANCHORS: dict[str, dict[str, tuple[float, float]]] = {
    "GIGA": {"pile-pile-giga": (69.8, 51.1), "packed-packed-giga": (87.9, 86.0)},
}
#: Paper Table I: per class (SR, DR) for easy, medium, hard, and the overall score.
PAPER_EGAD: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float],
                            float]] = {
    "MISCGrasp": ((97.4, 97.4), (87.1, 78.3), (78.1, 64.1), 234.2),
    "VGN (same data)": ((94.9, 94.9), (82.8, 69.6), (70.0, 53.8), 202.9),
    "VGN (VGN data)": ((92.3, 92.3), (83.3, 65.2), (79.2, 48.7), 194.3),
    "GIGA (same data)": ((88.9, 20.5), (48.9, 31.9), (51.9, 35.9), 87.3),
}
#: Our method label → the paper's row (kept for callers; anchors are always listed now).
PAPER_NAMES = {"miscgrasp": "MISCGrasp", "vgn": "VGN (same data)",
               "vgn-vgn-data": "VGN (VGN data)", "giga": "GIGA (same data)"}

_SEED = re.compile(r"^(?P<base>.+?)@s(?P<seed>\d+)(?P<variant>\+.*)?$")


def split_seed(method: str) -> tuple[str, int | None]:
    """``miscgrasp@s2`` → (``miscgrasp``, 2); ``miscgrasp@s2+checked`` (the names that
    ``benchmarks/run_calibrated_benchmark.sh`` gives a ``NAME@s2=`` argument's runs) →
    (``miscgrasp+checked``, 2); a name without a seed suffix → (name, None)."""
    m = _SEED.match(method)
    return (m["base"] + (m["variant"] or ""), int(m["seed"])) if m else (method, None)


def collect_runs(run_root: str | Path) -> dict[str, dict[str, list | RunTotals]]:
    """``{experiment: {method: [RoundLog, ...]}}`` for every run folder under ``run_root``;
    a folder that holds only its totals (``totals.json``) gives its ``RunTotals``."""
    out: dict[str, dict[str, list | RunTotals]] = {}
    for meta in sorted(Path(run_root).glob("*/*/run.json")):
        logs = load_rounds(meta.parent)
        if logs:
            out.setdefault(meta.parent.parent.name, {})[meta.parent.name] = logs
    for path in sorted(Path(run_root).glob(f"*/*/{TOTALS_FILE}")):
        experiment, method = path.parent.parent.name, path.parent.name
        if method in out.get(experiment, {}):
            continue  # the rounds themselves
        try:
            totals = RunTotals.from_dict(json.loads(path.read_text()))
        except (ValueError, TypeError) as err:
            raise UserError(f"{path}: not a run's totals ({err})") from None
        if totals.experiment != experiment or experiment not in MULTI + GIGA_MULTI:
            raise UserError(f"{path}: totals of {totals.experiment} in the folder of "
                            f"{experiment} (totals serve the multi-object tables: "
                            f"{', '.join(MULTI + GIGA_MULTI)})")
        out.setdefault(experiment, {})[method] = totals
    return out


def _f(x) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.1f}"


def _reference(method: str) -> str | None:
    """``top-down`` or ``oracle`` for the reference planners (their variants ``oracle-protocol``
    and ``top-down+strict`` included)."""
    base = split_seed(method)[0]
    return next((r for r in REFERENCE_METHODS
                 if base == r or base.startswith((r + "-", r + "+"))), None)


def _method_order(m: str) -> tuple:
    ref = _reference(m)
    return (ref is not None, list(REFERENCE_METHODS).index(ref) if ref else 0, m)


def _source(method: str) -> str:
    ref = _reference(method)
    return "ours (Drake), " + REFERENCE_METHODS[ref] if ref else "ours (Drake)"


def grouped(runs_e: dict[str, list]) -> dict[str, dict[int | None, list]]:
    """``{base method: {training seed: logs}}`` of one experiment's runs."""
    out: dict[str, dict[int | None, list]] = {}
    for m, logs in runs_e.items():
        base, seed = split_seed(m)
        out.setdefault(base, {})[seed] = logs
    return out


#: Why a round ended (``grasp_protocol.StopReason`` values) and the tables' words for it.
END_REASONS = {"cleared": "cleared", "max_failures": "two failures",
               "max_attempts": "attempt cap", "no_grasp": "no grasp",
               "simulation_diverged": "diverged", "time_limit": "time limit"}


def method_cell(by_seed: dict[int | None, list]) -> dict:
    """SR / DR intervals of one method on one experiment (over rounds, or over seeds)."""
    ms = {s: logs if isinstance(logs, RunTotals) else summarize(logs)
          for s, logs in by_seed.items()}
    if len(ms) == 1:
        (m,) = ms.values()
        sr, dr = m.sr_interval, m.dr_interval
    else:  # Student's t can leave [0, 100] with few seeds: clip to the possible rates
        sr, dr = (_clip(across_seeds([getattr(m, k) for m in ms.values()]))
                  for k in ("sr", "dr"))
    first = next(iter(ms.values()))
    return {"sr": sr, "dr": dr, "rounds": min(m.rounds for m in ms.values()),
            "seeds": len(ms), "first_sr": float(np.mean([m.first_grasp_sr for m in ms.values()])),
            "plan_ms": 1000 * float(np.mean([m.planning_time_mean for m in ms.values()])),
            "round_s": float(np.mean([m.round_time_mean for m in ms.values()])),
            "no_grasp_share": float(np.mean([m.no_grasp_share for m in ms.values()])),
            "end_shares": {reason: float(np.mean([100.0 * m.end_reasons.get(reason, 0)
                                                  / max(1, m.rounds) for m in ms.values()]))
                           for reason in END_REASONS},
            "metrics": first}


def _clip(iv: Interval, lo: float = 0.0, hi: float = 100.0) -> Interval:
    return dc.replace(iv, low=float(np.clip(iv.low, lo, hi)), high=float(np.clip(iv.high, lo, hi)))


def _interval_cols(prefix: str, iv: Interval) -> dict:
    return {f"{prefix}": iv.estimate, f"{prefix} low": iv.low, f"{prefix} high": iv.high}


def multi_object_rows(runs: dict[str, dict[str, list]],
                      experiments: tuple[str, ...] = MULTI,
                      anchors: dict | None = None, anchor_source: str = PAPER_SOURCE
                      ) -> list[dict]:
    """One row per method (seeds merged), then the anchor rows: SR / DR with intervals."""
    groups = {e: grouped(runs.get(e, {})) for e in experiments}
    methods = sorted({m for e in experiments for m in groups[e]}, key=_method_order)
    rows = []
    for m in methods:
        row = {"method": m, "source": _source(m)}
        for e in experiments:
            cell = method_cell(groups[e][m]) if m in groups[e] else None
            row.update(_interval_cols(f"{e} SR", cell["sr"] if cell else NAN_INTERVAL))
            row.update(_interval_cols(f"{e} DR", cell["dr"] if cell else NAN_INTERVAL))
            row[f"{e} rounds"] = cell["rounds"] if cell else 0
            row[f"{e} seeds"] = cell["seeds"] if cell else 0
            row[f"{e} interval"] = (cell["sr"].method if cell else "")
            row[f"{e} first-grasp SR"] = cell["first_sr"] if cell else float("nan")
            row[f"{e} plan ms"] = cell["plan_ms"] if cell else float("nan")
            row[f"{e} s/round"] = cell["round_s"] if cell else float("nan")
            row[f"{e} no-grasp rounds %"] = cell["no_grasp_share"] if cell else float("nan")
            for reason, word in END_REASONS.items():
                row[f"{e} ended {word} %"] = (cell["end_shares"][reason] if cell
                                              else float("nan"))
        rows.append(row)
    anchors = PAPER_MULTI if anchors is None else anchors
    for name, vals in anchors.items():
        row = {"method": name, "source": anchor_source}
        for e in experiments:
            sr, dr = vals.get(e, (float("nan"), float("nan")))
            nan = float("nan")
            row.update({f"{e} SR": sr, f"{e} SR low": nan, f"{e} SR high": nan,
                        f"{e} DR": dr, f"{e} DR low": nan, f"{e} DR high": nan,
                        f"{e} rounds": 100 if e in vals and anchor_source == PAPER_SOURCE
                        else "", f"{e} seeds": "", f"{e} interval": "",
                        f"{e} first-grasp SR": nan, f"{e} plan ms": nan, f"{e} s/round": nan,
                        f"{e} no-grasp rounds %": nan,
                        **{f"{e} ended {word} %": nan for word in END_REASONS.values()}})
        rows.append(row)
    return rows


def _cell(row: dict, key: str) -> str:
    est, lo, hi = row[key], row[f"{key} low"], row[f"{key} high"]
    return Interval(est, lo, hi, 0).format() if isinstance(est, float) and not \
        math.isnan(est) else "–"


def paired_rows(runs: dict[str, dict[str, list]], experiments: tuple[str, ...],
                pairs=DEFAULT_PAIRS, refused: list[str] | None = None) -> list[dict]:
    """A − B on the rounds both ran (identical scenes), SR and DR in percentage points.

    A name is a run folder (``vgn-3500@s1+checked``: that seed alone, paired bootstrap over
    rounds) or a method with training seeds (``vgn-3500+checked``: every ``@sK`` folder of it,
    the difference of seed means with a Student-t interval across seeds,
    ``metrics.difference_across_seeds``). A pair the runs cannot make is left out, and why
    is appended to ``refused`` when given."""
    rows = []
    for a, b in pairs:
        for e in experiments:
            runs_e, groups = runs.get(e, {}), grouped(runs.get(e, {}))
            # A run folder is itself; a method is all its @sK folders (one of them alone
            # when it has one seed so far).
            side = {m: {None: runs_e[m]} if m in runs_e else groups.get(m) for m in (a, b)}
            if not side[a] or not side[b]:
                continue
            try:
                if len(side[a]) > 1 or len(side[b]) > 1:
                    d = difference_across_seeds(side[a], side[b])
                    seeds = f"{len(side[a])}/{len(side[b])}"
                else:
                    (ra,), (rb,) = side[a].values(), side[b].values()
                    d, seeds = paired_comparison(ra, rb), "1/1"
            except ValueError as err:
                logger.warning("%s: %s − %s not paired: %s", e, a, b, err)
                if refused is not None:
                    refused.append(f"{TITLES.get(e, e)}, `{a}` − `{b}`: {err}")
                continue
            rows.append({"experiment": e, "a": a, "b": b, "rounds": d["sr"].n,
                         "seeds (A/B)": seeds,
                         "SR diff": d["sr"].estimate, "SR diff low": d["sr"].low,
                         "SR diff high": d["sr"].high, "DR diff": d["dr"].estimate,
                         "DR diff low": d["dr"].low, "DR diff high": d["dr"].high,
                         "interval": d["sr"].method})
    return rows


def oracle_rows(runs: dict[str, dict[str, list]], experiments: tuple[str, ...]) -> list[dict]:
    """The oracle's ceiling per experiment: why rounds end, trials per grasp, agreement."""
    rows = []
    for e in experiments:
        for m, logs in sorted(runs.get(e, {}).items()):
            if _reference(m) != "oracle" or isinstance(logs, RunTotals):
                continue
            s = summarize(logs)
            stats = [st for r in logs for st in r.planner_stats]
            found = [st["trials_to_success"] for st in stats if st.get("found")]
            ends = [r.planner_stats[-1] for r in logs
                    if r.end_reason == "no_grasp" and r.planner_stats]
            executed = [a for r in logs for a in r.attempts if a.lookahead == "success"]
            rows.append({
                "experiment": e, "method": m, "rounds": s.rounds,
                "SR": s.sr, "DR": s.dr,
                "no candidate succeeded %": 100.0 * sum(
                    1 for st in ends if st.get("trials", 0) > 0) / max(1, s.rounds),
                "no candidates %": 100.0 * sum(
                    1 for st in ends if st.get("trials", 0) == 0) / max(1, s.rounds),
                "trial cap reached %": 100.0 * sum(
                    1 for st in ends if st.get("unpruned", 0) > st.get("trials", 0))
                / max(1, s.rounds),
                "other ends": ", ".join(f"{k} {v}" for k, v in sorted(s.end_reasons.items())
                                        if k != "no_grasp") or "–",
                "median trials per grasp": float(np.median(found)) if found else float("nan"),
                "look-ahead = execution %": 100.0 * np.mean([a.success for a in executed])
                if executed else float("nan"),
                "s/round": s.round_time_mean})
    return rows


def egad_single_rows(logs_by_method: dict[str, list], classes) -> list[dict]:
    """Table I layout: per class SR / DR, and the overall score (out of 300), with intervals."""
    rows = []
    for m in sorted(logs_by_method, key=_method_order):
        r = egad_single_metrics(logs_by_method[m], classes)
        row = {"method": m, "source": _source(m)}
        for c in EGAD_CLASSES:
            for k, vals, ivs in (("SR", r.sr, r.sr_interval), ("DR", r.dr, r.dr_interval)):
                iv = ivs.get(c, NAN_INTERVAL)
                row[f"{c} {k}"], row[f"{c} {k} low"], row[f"{c} {k} high"] = \
                    vals[c], iv.low, iv.high
        row["score low"], row["score high"] = r.overall_interval.low, r.overall_interval.high
        row["score"] = r.overall_score
        row["rounds"] = sum(r.rounds.values())
        rows.append(row)
    for name, (*per_class, score) in PAPER_EGAD.items():
        nan = float("nan")
        row = {"method": name, "source": PAPER_EGAD_SOURCE}
        for c, (sr, dr) in zip(EGAD_CLASSES, per_class, strict=True):
            row.update({f"{c} SR": sr, f"{c} SR low": nan, f"{c} SR high": nan,
                        f"{c} DR": dr, f"{c} DR low": nan, f"{c} DR high": nan})
        row["score low"], row["score high"] = nan, nan
        row["score"], row["rounds"] = score, 147
        rows.append(row)
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    def write(f):
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    atomic_write(path, write)


def _md_table(header: list[str], body: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + \
        ["| " + " | ".join(r) + " |" for r in body]


NOTES = ("SR = successful / attempted grasps, DR = removed / all objects, both pooled over the "
         "rounds (VGN's convention, `evaluation/metrics.py`). In brackets: "
         f"{BOOTSTRAP_METHOD}, of the pooled rate; `n` is the number of rounds (× training "
         "seeds, where a row has several: then the number is the mean over seeds and the "
         "interval Student's t across them). Anchor rows: other simulators (PyBullet, Franka "
         "hand) and the authors' checkpoints trained on 5,000+ scenes per type; ours: Drake, "
         "free-floating Robotiq 2F-85, the checkpoints named in each run's `run.json`.")


def _multi_markdown(title: str, rows, experiments, pairs, oracle, protocol_note: str) -> str:
    header = ["method", "source"] + [f"{TITLES[e]} {k}" for e in experiments
                                     for k in ("SR", "DR")] + ["n (rounds × seeds)"]
    body = []
    for r in rows:
        ns = [f"{r[f'{e} rounds']}×{r[f'{e} seeds']}" if r[f"{e} seeds"] not in ("", 0)
              else (str(r[f"{e} rounds"]) if r[f"{e} rounds"] else "–") for e in experiments]
        body.append([r["method"], r["source"]]
                    + [_cell(r, f"{e} {k}") for e in experiments for k in ("SR", "DR")]
                    + [" / ".join(ns)])
    lines = [f"# {title}", "", protocol_note, ""] + _md_table(header, body) + ["", NOTES, ""]
    lines += _paired_markdown(pairs)
    if oracle:
        lines += ["## The harness's ceiling (oracle)", "",
                  "The oracle samples data generation's candidates (VGN points × 6 yaws and "
                  "antipodal proposals, keypoint pre-pruned) from the current state, tries at "
                  "most K of them with the benchmark's own grasp trial in a saved copy of the "
                  "world's state, and executes the first that succeeded (`evaluation/oracle.py`)."
                  " A round it ends with *no candidate succeeded* is a scene this gripper, "
                  "contact model and scaling do not let anyone clear (within K trials); "
                  "*look-ahead = execution* is the share of executed grasps that succeeded "
                  "again when executed.", ""]
        keys = ["rounds", "SR", "DR", "no candidate succeeded %", "no candidates %",
                "trial cap reached %", "other ends", "median trials per grasp",
                "look-ahead = execution %", "s/round"]
        lines += _md_table(["experiment", "method"] + keys, [
            [TITLES.get(o["experiment"], o["experiment"]), o["method"]]
            + [v if isinstance(v, str) else (str(v) if isinstance(v, int) else _f(v))
               for v in (o[k] for k in keys)] for o in oracle]) + [""]
    extra = ["## Timing and first grasps of our runs", "",
             "First-grasp success (%), mean planning time per grasp (ms), wall time per "
             "round (s) and the share of rounds that ended because the planner returned no "
             "grasp (%):", ""]
    extra += _md_table(["method"] + [f"{TITLES[e]} first SR / plan ms / s per round / "
                                     "no-grasp %" for e in experiments],
                       [[r["method"]] + [" / ".join(_f(r[f"{e} {k}"]) for k in (
                           "first-grasp SR", "plan ms", "s/round", "no-grasp rounds %"))
                           for e in experiments] for r in rows
                        if r["source"].startswith("ours")])
    words = [w for w in END_REASONS.values()
             if any(r.get(f"{e} ended {w} %", 0) > 0 for r in rows for e in experiments
                    if r["source"].startswith("ours"))]
    ends = ["", "## Why rounds end", "",
            "Share of rounds (%) that ended because the workspace was clear, after two failed "
            "grasps in a row, at the attempt cap, because the planner found no grasp, or "
            "because the simulation diverged (`grasp_protocol.StopReason`; reasons no round "
            "met are left out):", ""]
    ends += _md_table(["method", "experiment"] + words,
                      [[r["method"], TITLES[e]] + [_f(r[f"{e} ended {w} %"]) for w in words]
                       for r in rows if r["source"].startswith("ours") for e in experiments
                       if r[f"{e} rounds"]])
    return "\n".join(lines + extra + ends + [""])


PROTOCOL_NOTES = {
    "paper": "Protocol `paper` (MISCGrasp §IV): 10 objects per scene, six noise-free views "
             "(polar π/4), D435-like camera; `miscgrasp evaluate --protocol paper`.",
    "giga": "Protocol `giga` (GIGA's clutter removal): 5 objects, VGN's test sets and object "
            "scaling, one side view at GIGA's pose (polar π/3, azimuth −π/2, 0.6 m "
            "away), 540 px camera, GIGA's dex depth noise (`DexNoise.giga`); `miscgrasp "
            "evaluate --protocol giga`. The `*_giga_40` checkpoints train on this view with "
            "its noise (`models/tools/train_giga_protocol.sh`); the others on random 1–6 "
            "noise-free views with polar angle ≤ π/4 (MODEL_CARD.md), outside it.",
}


def _paired_markdown(pairs: list[dict]) -> list[str]:
    """The paired-differences section of a table (nothing without pairs)."""
    if not pairs:
        return []
    lines = ["## Paired differences (A − B, same scenes and seeds)", "",
             "Percentage points; both planners ran the same rounds (same scene seeds), "
             "so each bootstrap resample draws one set of rounds for both (paired "
             f"{BOOTSTRAP_METHOD}). A row whose seeds (A/B) column names several training "
             "seeds compares the methods' seed means instead, with a Student-t interval "
             "across the seeds (Welch's for two seeded sides; on the rounds all runs share, "
             "so the scenes' variance cancels and the seeds' remains). An interval that "
             "excludes 0 is a difference these rounds (and seeds) resolve.", ""]
    return lines + _md_table(["experiment", "A − B", "rounds", "seeds (A/B)", "SR diff",
                              "DR diff"], [
        [TITLES.get(p["experiment"], p["experiment"]), f"{p['a']} − {p['b']}",
         str(p["rounds"]), p["seeds (A/B)"],
         Interval(p["SR diff"], p["SR diff low"], p["SR diff high"], 0).format(),
         Interval(p["DR diff"], p["DR diff low"], p["DR diff high"], 0).format()]
        for p in pairs]) + [""]


class NothingToTabulateError(UserError, ValueError):
    """The runs hold none of the experiments the tables are made of."""


def _totals_note(runs: dict, experiments: tuple[str, ...]) -> str:
    """Which runs entered by their totals alone, and where those came from."""
    by_source: dict[str, dict[str, list[str]]] = {}
    for e in experiments:
        for m, run in sorted(runs.get(e, {}).items()):
            if isinstance(run, RunTotals):
                by_source.setdefault(run.source, {}).setdefault(m, []).append(TITLES.get(e, e))
    if not by_source:
        return ""
    lines = [f"- {source}: " + ", ".join(f"`{m}` ({' and '.join(exps)})"
                                         for m, exps in methods.items())
             for source, methods in by_source.items()]
    return ("\nRuns known by their totals alone (their rounds were not kept: they enter the "
            "seed means and the differences across seeds, not the paired bootstrap):\n\n"
            + "\n".join(lines) + "\n")


def _refused_note(refused: list[str]) -> str:
    """The pairs asked for that the runs could not make, each with its reason."""
    if not refused:
        return ""
    return ("\nPairs asked for and not shown:\n\n"
            + "\n".join(f"- {line}" for line in dict.fromkeys(refused)) + "\n")


def _nothing_to_tabulate(run_root, runs: dict, classes_csv) -> str:
    tabled = ("egad-single",) + MULTI + GIGA_MULTI + VALIDATION_MULTI
    if not runs:
        return f"{run_root}: no run holds a completed round"
    if "egad-single" in runs and not any(e in runs for e in MULTI + GIGA_MULTI
                                         + VALIDATION_MULTI):
        return (f"{run_root}: EGAD-Single runs need the class table {classes_csv}: run "
                f"`miscgrasp egad-classes` first (or give --classes)")
    return (f"{run_root}: no table covers its experiments ({', '.join(sorted(runs))}): the "
            f"tables are of the paper's experiments ({', '.join(tabled)}); a custom "
            f"experiment's figures are the last line `miscgrasp evaluate` printed, its rounds "
            f"in EXPERIMENT/NAME/rounds.csv and grasps.csv")


def write_tables(run_root: str | Path, out_dir: str | Path = DEFAULT_OUT, *,
                 classes_csv: str | Path | None = None, plot: bool = True,
                 pairs=DEFAULT_PAIRS) -> list[Path]:
    """All tables (and the plot) for the runs under ``run_root``; returns the written files."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = collect_runs(run_root)
    written = []
    for stem, exps, anchors, source, title, protocol in (
            ("benchmark_multi_object", MULTI, {**PAPER_MULTI, **PAPER_ABLATIONS}, PAPER_SOURCE,
             "Multi-object experiments (paper Table II layout)", "paper"),
            ("benchmark_giga", GIGA_MULTI, GIGA_MULTI_ANCHORS, GIGA_SOURCE,
             "Pile and Packed under GIGA's protocol", "giga"),
            ("benchmark_validation", VALIDATION_MULTI, {}, "",
             "Validation experiments (training objects, where choices are made)", "paper")):
        if not any(e in runs for e in exps):
            continue
        rows = multi_object_rows(runs, exps, anchors, source)
        refused: list[str] = []
        prs = paired_rows(runs, exps, pairs, refused)
        md = _multi_markdown(title, rows, exps, prs, oracle_rows(runs, exps),
                             PROTOCOL_NOTES[protocol])
        md += _totals_note(runs, exps) + _refused_note(refused)
        atomic_write_text(out / f"{stem}.md", md)
        _write_csv(out / f"{stem}.csv", rows)
        written += [out / f"{stem}.md", out / f"{stem}.csv"]
        if prs:
            _write_csv(out / f"{stem}_paired.csv", prs)
            written.append(out / f"{stem}_paired.csv")
        ors = oracle_rows(runs, exps)
        if ors:
            _write_csv(out / f"{stem}_oracle.csv", ors)
            written.append(out / f"{stem}_oracle.csv")
    if "egad-single" in runs:
        from miscgrasp_drake.evaluation.egad_classes import load_class_table

        classes_csv = Path(classes_csv) if classes_csv else out / "egad_classes.csv"
        if not classes_csv.is_file():
            logger.warning("no %s: run `miscgrasp egad-classes` first; EGAD-Single skipped",
                           classes_csv)
        else:
            classes = load_class_table(classes_csv)
            rows = egad_single_rows(runs["egad-single"], classes)
            header = ["method", "source"] + [f"{c} {k}" for c in EGAD_CLASSES
                                             for k in ("SR", "DR")] + ["score", "rounds"]
            body = [[r["method"], r["source"]] + [_cell(r, f"{c} {k}") for c in EGAD_CLASSES
                                                  for k in ("SR", "DR")]
                    + [_cell(r, "score"), str(r["rounds"])] for r in rows]
            md = "\n".join([
                "# EGAD-Single (paper Table I layout)", ""] + _md_table(header, body) + [
                "", NOTES + f" Classes and weights: `{classes_csv.name}` (score out of 300, "
                "100 per class); the score's interval resamples each class's objects and "
                "renormalises their weights, the overall one sums the classes' resamples.",
                ""] + _paired_markdown(paired_rows(runs, ("egad-single",), pairs)))
            atomic_write_text(out / "benchmark_egad_single.md", md)
            _write_csv(out / "benchmark_egad_single.csv", rows)
            written += [out / "benchmark_egad_single.md", out / "benchmark_egad_single.csv"]
    if not written:
        raise NothingToTabulateError(_nothing_to_tabulate(run_root, runs, classes_csv))
    if plot and any(e in runs for e in MULTI + GIGA_MULTI):
        written.append(plot_results(runs, out / "benchmark_results.png"))
    atomic_write_text(out / "benchmark_runs.json", json.dumps(
        {e: sorted(ms) for e, ms in runs.items()}, indent=1))
    for p in written:
        logger.info("wrote %s", p)
    return written


def plot_results(runs: dict[str, dict[str, list]], path: str | Path) -> Path:
    """SR / DR bars per multi-object experiment with their intervals; hatched: anchors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    exps = [e for e in MULTI + GIGA_MULTI if e in runs]
    rows = multi_object_rows(runs, tuple(exps), {**PAPER_MULTI, **GIGA_MULTI_ANCHORS})
    ours = [r for r in rows if r["source"].startswith("ours")]
    anchors = [r for r in rows if not r["source"].startswith("ours")
               and any(np.isfinite(r[f"{e} SR"]) for e in exps)]
    series = ours + anchors
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    width = 0.8 / max(1, len(series))
    for ax, k in zip(axes, ("SR", "DR"), strict=True):
        for j, r in enumerate(series):
            x = np.arange(len(exps)) + j * width
            y = np.array([r[f"{e} {k}"] for e in exps], float)
            lo = np.array([r[f"{e} {k} low"] for e in exps], float)
            hi = np.array([r[f"{e} {k} high"] for e in exps], float)
            err = np.vstack([np.where(np.isfinite(lo), y - lo, 0), np.where(np.isfinite(hi),
                                                                           hi - y, 0)])
            anchor = not r["source"].startswith("ours")
            ax.bar(x, np.nan_to_num(y), width, yerr=None if anchor else err, capsize=2,
                   hatch="//" if anchor else None, alpha=0.5 if anchor else 1.0,
                   label=r["method"] + (" (published)" if anchor else ""))
        ax.set_xticks(np.arange(len(exps)) + 0.4 - width / 2, [TITLES[e] for e in exps],
                      fontsize=8)
        ax.set_ylabel(f"{k} (%)")
        ax.set_ylim(0, 105)
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=min(5, len(labels)))
    fig.suptitle("Clutter removal: ours (Drake, 95 % bootstrap intervals) and published "
                 "numbers (hatched)")
    fig.tight_layout(rect=(0, 0.06 + 0.035 * math.ceil(len(labels) / 5), 1, 1))
    # The temp file's name ends in .tmp: the format comes from the destination's suffix.
    atomic_write_path(path, lambda tmp: fig.savefig(
        tmp, format=Path(path).suffix.lstrip(".") or "png", dpi=120))
    plt.close(fig)
    return Path(path)
