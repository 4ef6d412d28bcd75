"""Training throughput: label visits per second, the paper's batch against every label.

For each network, arms side by side in one run on the same real batches (same scenes,
same seed): ``before`` — the release config, 4 scenes × (8 positive + 16 negative) labels,
contiguous tensors, heads evaluated densely — and the changes one by one up to ``after``:
every stored label of the same 4 scenes (up to ``--labels``, padded) in one pass, the heads
evaluated only at the labelled voxels (``base.conv3d_at_voxels``, same values), and
``channels_last_3d``. A step is the trainer's
own: ``TrainModule`` forward (grasp losses, contrast with the memory bank), backward, Adam.
Prints a table and writes ``benchmarks/results/training.{md,csv}``.

    .venv/bin/python benchmarks/bench_training.py --data data/ap_pile,data/ap_packed
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402
from _timing import trainer_step  # noqa: E402

from miscgrasp_drake.learning.dataset import GraspDataset, collate  # noqa: E402
from miscgrasp_drake.learning.networks import build_network, net_config  # noqa: E402


def _step_time(model: str, data: GraspDataset, *, labels: int, channels_last: bool,
               sparse: bool, steps: int, seed: int = 0) -> tuple[float, float]:
    """(median seconds per step, mean real labels per step)."""
    torch.manual_seed(seed)
    cfg = net_config(model, resolution=data.resolution, workspace_size=data.workspace.size)
    net = build_network(cfg)
    net.sparse_heads = sparse
    train_step = trainer_step(net, seed=seed, other_scenes_only=True,
                              channels_last=channels_last)
    times, counts = [], []
    for step in range(steps + 1):  # step 0 warms up
        rng = np.random.default_rng([seed, step])
        scenes = rng.integers(len(data), size=4)
        batch = collate([data.sample(int(i), rng, labels=labels) for i in scenes])
        batch["scene"] = torch.from_numpy(scenes.astype(np.int64))
        t = time.perf_counter()
        train_step(batch)
        if step:
            times.append(time.perf_counter() - t)
            counts.append(float(batch["valid"].sum()))
    return statistics.median(times), float(np.mean(counts))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="dataset directories, comma-separated")
    ap.add_argument("--models", default="vgn,miscgrasp")
    ap.add_argument("--labels", type=int, default=256, help="label slots per scene (new arm)")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    data = GraspDataset([d for d in args.data.split(",") if d], split="all")
    rows = []
    for model in args.models.split(","):
        base_t, base_n = _step_time(model, data, labels=0, channels_last=False, sparse=False,
                                    steps=args.steps)
        # labels=0 uses the quotas: 8 + 16 per scene, as the release config.
        L = args.labels
        for name, labels, cl, sp in (
                ("before: quotas 8+16, dense heads", 0, False, False),
                (f"all labels ≤ {L}, dense heads", L, False, False),
                (f"all labels ≤ {L}, dense heads, channels_last", L, True, False),
                (f"all labels ≤ {L}, sparse heads", L, False, True),
                (f"after: all labels ≤ {L}, sparse heads, channels_last", L, True, True)):
            t, n = (base_t, base_n) if labels == 0 else _step_time(
                model, data, labels=labels, channels_last=cl, sparse=sp, steps=args.steps)
            rows.append({"network": model, "arm": name, "step_ms": t * 1e3,
                         "labels_per_step": n, "label_visits_per_s": n / t,
                         "ratio_vs_quotas": (n / t) / (base_n / base_t)})
            print(rows[-1], flush=True)
    write_table("training", "Training throughput: label visits per second", rows, notes=(
        f"{len(data)} scenes of {args.data}; batch 4 scenes; {args.threads} threads; median "
        f"of {args.steps} steps after one warm-up; a step is TrainModule forward (grasp "
        "losses, contrast with the bank) + backward + Adam. `labels_per_step` counts real "
        "(unpadded) labels. Reproduce: `.venv/bin/python benchmarks/bench_training.py "
        f"--data {args.data}`."))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
