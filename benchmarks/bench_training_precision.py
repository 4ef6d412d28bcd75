"""Training steps in float32 and under bfloat16 autocast on the CPU (``TrainConfig.cpu_bf16``),
side by side on the same real batches.

For each network its release recipe's step: VGN (channels-last, every label ≤ 128 a scene,
whole 40³ volumes), the skip ablation (every label ≤ 128 a scene, whole
volumes) and the paper's network at its cells (every label ≤ 128, random 24³ crops,
``train_paper_cells_40.yaml``); 4 scenes a batch, one thread, as the recipes train. The two
precisions alternate step by step on the same batches (this machine's speed drifts within
minutes; alternating puts the drift on both), and the table gives the medians and their
ratio. bfloat16 pays only where the CPU computes it natively (AVX512_BF16 or AMX;
``learning.train.cpu_has_native_bf16``); the script says which this CPU is. Writes
``benchmarks/results/cpu_bf16_training.{md,csv}``.

    .venv/bin/python benchmarks/bench_training_precision.py --data data/ap_pile,data/ap_packed
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import busy_cores  # noqa: E402
from _results import write_table  # noqa: E402
from _timing import trainer_step  # noqa: E402

from miscgrasp_drake.learning.dataset import GraspDataset, collate  # noqa: E402
from miscgrasp_drake.learning.networks import build_network, net_config  # noqa: E402
from miscgrasp_drake.learning.train import cpu_has_native_bf16  # noqa: E402

#: network → (labels a scene, crop, channels-last), as its recipe trains it.
RECIPES = {"vgn": (128, 0, True), "miscgrasp-skip-infonce": (128, 0, False),
           "miscgrasp-paper-cells": (128, 24, False)}


def step_times(model: str, data: GraspDataset, steps: int, seed: int = 0
               ) -> dict[bool, list[float]]:
    """Seconds of each step of ``model``'s recipe, float32 (False) and bfloat16 (True)
    taking turns on the same batches, after one warm-up step each."""
    labels, crop, channels_last = RECIPES[model]
    cfg = net_config(model, resolution=data.resolution, workspace_size=data.workspace.size)
    arms = {}
    for bf16 in (False, True):
        torch.manual_seed(seed)
        net = build_network(cfg)
        arms[bf16] = trainer_step(net, seed=seed, other_scenes_only=True,
                                  channels_last=channels_last, cpu_bf16=bf16)
    times: dict[bool, list[float]] = {False: [], True: []}
    for step in range(steps + 1):  # step 0 warms up
        rng = np.random.default_rng([seed, step])
        scenes = rng.integers(len(data), size=4)
        batch = collate([data.sample(int(i), rng, labels=labels, crop=crop) for i in scenes])
        batch["scene"] = torch.from_numpy(scenes.astype(np.int64))
        for bf16, step_fn in arms.items():
            t = time.perf_counter()
            step_fn(batch)
            if step:
                times[bf16].append(time.perf_counter() - t)
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="dataset directories, comma-separated")
    ap.add_argument("--models", default=",".join(RECIPES),
                    help="comma-separated networks (default: %(default)s)")
    ap.add_argument("--steps", type=int, default=6, help="timed steps an arm (default: 6)")
    args = ap.parse_args(argv)
    models = [m for m in args.models.split(",") if m]
    unknown = [m for m in models if m not in RECIPES]
    if unknown:
        raise SystemExit(f"--models: no recipe for {', '.join(unknown)} "
                         f"(known: {', '.join(RECIPES)})")
    torch.set_num_threads(1)
    native = cpu_has_native_bf16()
    data = GraspDataset([d for d in args.data.split(",") if d], split="all")
    busy = busy_cores()
    rows = []
    for model in models:
        times = step_times(model, data, args.steps)
        f32, bf16 = statistics.median(times[False]), statistics.median(times[True])
        labels, crop, channels_last = RECIPES[model]
        rows.append({"network": model,
                     "step": (f"≤ {labels} labels, "
                              f"{f'{crop}³ crops' if crop else 'whole volumes'}"
                              f"{', channels-last' if channels_last else ''}"),
                     "float32 (s)": f32, "bfloat16 autocast (s)": bf16,
                     "bfloat16 / float32": bf16 / f32})
        print(rows[-1], flush=True)
    busy_text = "an unknown share" if busy is None else f"{busy:.1f}"
    write_table("cpu_bf16_training", "Training steps: float32 and bfloat16 autocast on the CPU",
                rows, notes=(
        f"This CPU {'computes bfloat16 natively (AVX512_BF16 or AMX)' if native else 'has no native bfloat16: emulated, bfloat16 is slower here and TrainConfig.cpu_bf16 is refused'}. "
        f"A step is the trainer's (TrainModule forward with its losses and the contrast, "
        f"backward, Adam), one thread, 4 scenes of {args.data}; the precisions alternate on "
        f"the same batches; the median of {args.steps} steps after a warm-up. Other work "
        f"kept {busy_text} of the {os.cpu_count()} cores busy when the timing started "
        f"(compare rows of one run). What bfloat16 does to what a run learns: "
        f"`benchmarks/results/cpu_bf16_training_curve.md`. Reproduce: `.venv/bin/python "
        f"benchmarks/bench_training_precision.py --data {args.data}`."))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
