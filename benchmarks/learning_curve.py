"""What more data and more steps buy: held-out AP and Pile-Pile success of networks trained
on nested subsets of the shipped data for two step budgets.

    .venv/bin/python benchmarks/learning_curve.py --heldout data/heldout_pile,data/heldout_packed \
        --rounds 30 runs/lc/vgn_100_750 runs/lc/vgn_300_750 ... runs/lc/vgn_all_3000

Each run directory's name is ``<network>_<scenes>_<steps>[_s<seed>]`` (``models/tools/learning_curve.sh``
trains them: the first 50 / 150 scenes of each of ``ap_pile`` and ``ap_packed``, or all of
them, with ``train_cpu_40.yaml``, one thread). Per run: the average precision of the quality
ranking on held-out scenes of another generator seed (threshold-free; ``heldout_validation``)
and the Pile-Pile success and declutter rates of the clutter-removal benchmark on the
validation rounds of the seed discipline (``seeds.VALIDATION_SEED``, the training objects:
``experiments.validation_experiment``; the checked detection at threshold 0.4:
``DetectionOptions.checked()``), with 95 % bootstrap
intervals, and the first-grasp success (top-1: the fraction of rounds whose first grasp held).
Benchmark rounds are kept under ``--bench-out`` and resume. Rows of the existing table whose
(network, scenes, steps, seed) this call does not score are kept, so runs scored on another
machine stay in it. Writes ``benchmarks/results/learning_curve.{md,csv,png}``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS, write_table  # noqa: E402
from heldout_validation import average_precision  # noqa: E402

from miscgrasp_drake.errors import RunLock  # noqa: E402
from miscgrasp_drake.evaluation.clutter_removal import run_experiment  # noqa: E402
from miscgrasp_drake.evaluation.experiments import validation_experiment  # noqa: E402
from miscgrasp_drake.evaluation.metrics import summarize  # noqa: E402
from miscgrasp_drake.learning.calibration import validation_scores  # noqa: E402
from miscgrasp_drake.learning.checkpoint import load_network  # noqa: E402
from miscgrasp_drake.learning.dataset import GraspDataset  # noqa: E402
from miscgrasp_drake.learning.detection import DetectionOptions  # noqa: E402
from miscgrasp_drake.planning import NetworkPlanner  # noqa: E402
from miscgrasp_drake.seeds import VALIDATION_SEED  # noqa: E402

COLUMNS = ("network", "scenes", "train scenes", "steps", "seed", "held-out AP", "Pile-Pile SR",
           "Pile-Pile DR", "first-grasp SR", "rounds", "rounds on")
#: What the rows scored before the validation rounds existed were measured on.
OLD_ROUNDS = "seed 1, vgn-pile-test"


def parse_run(path: Path) -> tuple[str, str, int, int]:
    """(network, scenes label, steps, seed) from ``<network>_<scenes>_<steps>[_s<seed>]``."""
    name, seed = path.name.removesuffix(".safetensors"), 0
    head, _, tail = name.rpartition("_")
    if tail.startswith("s") and tail[1:].isdigit():
        name, seed = head, int(tail[1:])
    net, scenes, steps = name.rsplit("_", 2)
    return net, scenes, int(steps), seed


def run_name(net: str, scenes: str, steps: int, seed: int = 0) -> str:
    """The run directory name that ``parse_run`` reads (seed 0 carries no suffix)."""
    return f"{net}_{scenes}_{steps}" + (f"_s{seed}" if seed else "")


def point_estimate(cell: str) -> float:
    """The estimate of an interval cell ("47.6 [37.3, 57.6]"); NaN for an empty cell."""
    try:
        return float(str(cell).split()[0])
    except (IndexError, ValueError):
        return float("nan")


def train_scenes(run: Path) -> int | str:
    """The training split's size recorded in the run's ``config.yaml`` ('' for older runs)."""
    import yaml

    path = run / "config.yaml"
    meta = yaml.safe_load(path.read_text()) if path.exists() else {}
    return meta.get("train_scenes", "")


def existing_rows() -> list[dict]:
    """The current table's rows, in this version's columns (older tables lack some)."""
    path = RESULTS / "learning_curve.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.setdefault("seed", "0")
        for c in COLUMNS:
            r.setdefault(c, "")
        if r["rounds"] not in ("", "0") and not r["rounds on"]:
            r["rounds on"] = OLD_ROUNDS
        r["sr"] = point_estimate(r["Pile-Pile SR"])
    return rows


def _key(r: dict) -> tuple:
    return r["network"], str(r["scenes"]), int(r["steps"]), int(r["seed"] or 0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run directories <net>_<scenes>_<steps>")
    ap.add_argument("--heldout", required=True, help="held-out dataset dirs, comma-separated")
    ap.add_argument("--rounds", type=int, default=30,
                    help="Pile-Pile rounds per run (0: held-out AP only)")
    ap.add_argument("--seed", type=int, default=VALIDATION_SEED,
                    help="benchmark seed (default: the validation seed, %(default)s)")
    ap.add_argument("--threshold", type=float, default=0.4)
    ap.add_argument("--bench-out", type=Path, default=Path("out/learning_curve"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    heldout = GraspDataset(args.heldout.split(","), split="all")
    experiment = validation_experiment("pile-pile")
    rows = []
    for run in args.runs:
        net_name, scenes, steps, seed = parse_run(run)
        net = load_network(run).eval()
        q, y = validation_scores(net, heldout)
        ap_ = average_precision(np.asarray(q, float), np.asarray(y, bool))
        row = {"network": net_name, "scenes": scenes, "train scenes": train_scenes(run),
               "steps": steps, "seed": seed, "held-out AP": round(ap_, 3),
               "Pile-Pile SR": "", "Pile-Pile DR": "", "first-grasp SR": "", "rounds": 0,
               "rounds on": "", "sr": float("nan")}
        if args.rounds > 0:  # --rounds 0: the threshold-free held-out AP only (ablations)
            planner = NetworkPlanner.from_network(net, threshold=args.threshold,
                                                  truncation_voxels=4.0,
                                                  detection=DetectionOptions.checked())
            planner.name = run.name
            logs = run_experiment(planner, experiment, args.bench_out / run.name,
                                  seed=args.seed, rounds=args.rounds, progress=False)
            s = summarize(logs)
            row.update({"Pile-Pile SR": s.sr_interval.format(),
                        "Pile-Pile DR": s.dr_interval.format(),
                        "first-grasp SR": round(s.first_grasp_sr, 1), "rounds": len(logs),
                        "rounds on": f"seed {args.seed}, {','.join(experiment.objects)}",
                        "sr": s.sr})
        rows.append(row)
        print(rows[-1], flush=True)
    # Two scorings of different runs may finish together: the read-merge-write holds a lock
    # so that neither drops the other's rows.
    with RunLock(RESULTS, wait=True):
        _merge_and_write(rows, args, heldout_scenes=len(heldout))
    return 0


def _merge_and_write(rows: list[dict], args, *, heldout_scenes: int) -> None:
    scored = {_key(r) for r in rows}
    rows = [r for r in existing_rows() if _key(r) not in scored] + rows
    rows.sort(key=lambda r: (r["network"], int(r["steps"]), int(r["seed"] or 0),
                             r["scenes"] == "all", str(r["scenes"]).zfill(6)))
    table = [{c: r[c] for c in COLUMNS} for r in rows]
    write_table("learning_curve", "Learning curve at CPU scale (40³)", table, notes=(
        "scenes: the first N/2 scenes of each of ap_pile and ap_packed ('all': every scene "
        "they held when the run trained); train scenes: the run's training split (95 %, "
        "blank for runs older than the column); steps of 4 scenes × all their labels; "
        "seed: the training seed. first-grasp SR: rounds whose first grasp held (top-1). "
        f"Held-out AP on {heldout_scenes} scenes of another generator seed ({args.heldout}); "
        "Pile-Pile: the row's rounds on the seed and objects of 'rounds on' (the validation "
        f"seed {VALIDATION_SEED} on the training objects; rows on '{OLD_ROUNDS}' were scored "
        "on test-object rounds that the release tables also report, so they are not a "
        "validation measurement), blank: held-out AP only "
        f"(--rounds 0), checked detection at threshold {args.threshold}, 95 % bootstrap over "
        "rounds. Reproduce: "
        "benchmarks/learning_curve.py --heldout " + args.heldout + " " +
        " ".join(str(r) for r in args.runs) + " (rows of earlier calls are kept, with the "
        "held-out AP of the held-out files they were scored on)"))
    plot(rows, RESULTS / "learning_curve.png")


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    rows = [r for r in rows if int(r["seed"] or 0) == 0]  # one line per network and budget
    counts: dict = {}
    for r in rows:
        counts[r["network"], int(r["steps"])] = counts.get((r["network"], int(r["steps"])), 0) + 1
    rows = [r for r in rows if counts[r["network"], int(r["steps"])] >= 2]
    sizes = sorted({str(r["scenes"]) for r in rows}, key=lambda v: (v == "all", v.zfill(6)))
    x_of = {v: i for i, v in enumerate(sizes)}
    keys = sorted({(r["network"], int(r["steps"])) for r in rows})
    for net, steps in keys:  # one-off runs stay in the table; the plot shows curves
        sel = sorted((r for r in rows if (r["network"], int(r["steps"])) == (net, steps)),
                     key=lambda r: x_of[str(r["scenes"])])
        x = [x_of[str(r["scenes"])] for r in sel]
        style = "s--" if net.startswith("vgn") else "o-"
        label = f"{net}, {steps} steps"
        axes[0].plot(x, [float(r["held-out AP"]) for r in sel], style, label=label)
        axes[1].plot(x, [r["sr"] for r in sel], style, label=label)
    for a in axes:
        a.set_xticks(range(len(sizes)), sizes)
    axes[0].set(xlabel="training scenes", ylabel="held-out AP", title="quality ranking")
    axes[1].set(xlabel="training scenes", ylabel="Pile-Pile SR (%)", title="clutter removal")
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    raise SystemExit(main())
