"""The totals of the seed study's runs whose rounds were not kept, from the tables they made.

Seeds 0 and 1 of the seed study (``run_seed_study.sh``) were benchmarked before the study
recorded its rounds in git. Their numbers survive in two machine-written tables: seed 0's
runs are the rows of ``results/calibrated_s23/benchmark_multi_object.csv`` (one run each),
and ``results/seeds_s23/runs/seeds_0_1_mean.csv`` (the study's table when it held those two
seeds) their mean, so seed 1's value of every mean column is ``2 × mean − seed 0``. This writes each run's
``totals.json`` (``evaluation.metrics.RunTotals``) into the study's records
(``results/seeds_s23/runs/EXPERIMENT/NAME@sK+checked/``; the heuristic as ``top-down``),
where ``run_seed_study.sh tables`` reads them beside the rounds of later seeds. A folder that
already holds rounds is left alone.

    .venv/bin/python benchmarks/seed_totals_from_tables.py
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from miscgrasp_drake.evaluation.metrics import TOTALS_FILE, Interval, RunTotals
from miscgrasp_drake.evaluation.tables import END_REASONS

RESULTS = Path(__file__).resolve().parent / "results"
NETWORKS = ("vgn-all", "miscgrasp-skip-infonce-all", "miscgrasp-paper-cells-whole")
EXPERIMENTS = ("pile-pile", "packed-packed")
RUN_SEED = 23  # the test seed of both tables
#: run totals field ← table column (after the experiment's name)
COLUMNS = {"sr": "SR", "dr": "DR", "first_grasp_sr": "first-grasp SR",
           "planning_time_mean": "plan ms", "round_time_mean": "s/round"}


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="") as f:
        return {row["method"]: row for row in csv.DictReader(f)}


def _values(row: dict[str, str], experiment: str) -> dict[str, float]:
    out = {k: float(row[f"{experiment} {c}"]) for k, c in COLUMNS.items()}
    out["planning_time_mean"] /= 1000.0  # the table's milliseconds
    out.update({f"end {reason}": float(row[f"{experiment} ended {word} %"])
                for reason, word in END_REASONS.items()})
    out["rounds"] = float(row[f"{experiment} rounds"])
    for k, c in (("sr", "SR"), ("dr", "DR")):  # a single run's bootstrap interval
        out[f"{k} low"], out[f"{k} high"] = (float(row[f"{experiment} {c} low"]),
                                             float(row[f"{experiment} {c} high"]))
    return out


def _totals(values: dict[str, float], experiment: str, planner: str, source: str,
            single_run: bool = True) -> RunTotals:
    """``single_run``: the row is one run's, so its intervals are that run's bootstrap."""
    rounds = int(values["rounds"])
    ends = {}
    for reason in END_REASONS:
        count = values[f"end {reason}"] * rounds / 100.0
        if abs(count - round(count)) > 1e-6:
            raise SystemExit(f"{planner} on {experiment}: {count} rounds ended {reason}: "
                             f"the table's shares are not of whole rounds")
        if round(count):
            ends[reason] = int(round(count))
    if sum(ends.values()) != rounds:
        raise SystemExit(f"{planner} on {experiment}: end reasons cover {sum(ends.values())} "
                         f"of {rounds} rounds")
    return RunTotals(experiment=experiment, planner=planner, run_seed=RUN_SEED, rounds=rounds,
                     sr=values["sr"], dr=values["dr"], first_grasp_sr=values["first_grasp_sr"],
                     planning_time_mean=values["planning_time_mean"],
                     round_time_mean=values["round_time_mean"], end_reasons=ends,
                     source=source, **({f"{k}_interval": Interval(
                         values[k], values[f"{k} low"], values[f"{k} high"], rounds)
                         for k in ("sr", "dr")} if single_run else {}))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed0-table", type=Path,
                    default=RESULTS / "calibrated_s23" / "benchmark_multi_object.csv")
    ap.add_argument("--mean-table", type=Path,
                    default=RESULTS / "seeds_s23" / "runs" / "seeds_0_1_mean.csv",
                    help="the table of the mean of seeds 0 and 1")
    ap.add_argument("--records", type=Path, default=RESULTS / "seeds_s23" / "runs")
    args = ap.parse_args(argv)
    seed0, mean = _rows(args.seed0_table), _rows(args.mean_table)
    s0_source = f"seed 0's row of {args.seed0_table.parent.name}/{args.seed0_table.name}"
    s1_source = (f"2 × the seed mean of {args.mean_table.parent.name}/{args.mean_table.name} "
                 f"(seeds 0 and 1) − seed 0's row of "
                 f"{args.seed0_table.parent.name}/{args.seed0_table.name}")
    for experiment in EXPERIMENTS:
        runs = {"top-down": _totals(_values(seed0["top-down"], experiment), experiment,
                                    "top-down", s0_source.replace("seed 0's row", "the row"))}
        for net in NETWORKS:
            m = f"{net}+checked"
            if int(float(mean[m][f"{experiment} seeds"])) != 2:
                raise SystemExit(f"{args.mean_table}: {m} on {experiment} is not a mean of "
                                 f"two seeds")
            v0, vm = _values(seed0[m], experiment), _values(mean[m], experiment)
            v1 = {k: 2.0 * vm[k] - v0[k] for k in v0}
            v1["rounds"] = v0["rounds"]
            runs[f"{net}@s0+checked"] = _totals(v0, experiment, f"{net}@s0+checked", s0_source)
            runs[f"{net}@s1+checked"] = _totals(v1, experiment, f"{net}@s1+checked", s1_source,
                                                single_run=False)
        for name, totals in runs.items():
            folder = args.records / experiment / name
            if (folder / "rounds").is_dir():
                print(f"kept {folder}: it holds rounds")
                continue
            folder.mkdir(parents=True, exist_ok=True)
            (folder / TOTALS_FILE).write_text(
                json.dumps(totals.to_dict(), indent=1, ensure_ascii=False) + "\n")
            print(f"{folder / TOTALS_FILE}: SR {totals.sr:.1f}, DR {totals.dr:.1f}")


if __name__ == "__main__":
    main()
