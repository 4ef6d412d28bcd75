"""What the paper's cell sizes cost: the candidate networks of the paper-scales choice side by
side, training step and detection, on this machine.

Rows: the released skip ablation (40³, levels 20³/10³/5³), the paper's network on a 40³ grid
with its default strides (5³ top level, 8 cm cells), the paper's network at the paper's cell
sizes on 40³ (``miscgrasp-paper-cells``: 40³/20³/10³ levels) whole and on 24³ training crops,
and the paper's network at its own 80³ (whole and on 48³ crops: the same 24 cm), with VGN for
scale. Training step: batch 4 scenes, 128 labelled voxels each (the release recipe's
``labels_per_scene``; a crop keeps those inside it), the heads at the labels only, the
contrastive loss and bank update where the entry has one, backward and Adam — the trainer's
own ``TrainModule``. Detection: ``predict_volumes`` on one whole volume, 1 and 4 turns, at 1
and 2 threads. Writes ``benchmarks/results/paper_scales_cost.{md,csv}``.

    .venv/bin/python benchmarks/bench_paper_scales.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import busy_cores, busy_cores_note  # noqa: E402
from _results import write_table  # noqa: E402
from _timing import median_seconds, trainer_step  # noqa: E402

from miscgrasp_drake.learning.inference import predict_volumes  # noqa: E402
from miscgrasp_drake.learning.networks import build_network  # noqa: E402

#: (row label, registry name, grid, training crop or None)
CANDIDATES = (
    ("skip ablation (released architecture), 40³", "miscgrasp-skip-infonce", 40, None),
    ("paper's network, default strides on 40³ (5³ top)", "miscgrasp", 40, None),
    ("paper cells on 40³, whole volume", "miscgrasp-paper-cells", 40, None),
    ("paper cells on 40³, 24³ crops", "miscgrasp-paper-cells", 40, 24),
    ("paper's network at 80³, 48³ crops", "miscgrasp", 80, 48),
    ("paper's network at 80³, whole volume", "miscgrasp", 80, None),
    ("VGN, 40³", "vgn", 40, None),
)
LABELS = 128
BATCH = 4


def _levels(net, n: int) -> str:
    if not hasattr(net, "trunk"):
        return "—"
    with torch.no_grad():
        feats = net.trunk(torch.zeros(1, 1, n, n, n))[1]
    return "/".join(f"{f.shape[-1]}³" for f in feats)


def train_step_seconds(name: str, n: int, crop: int | None, repeats: int) -> float:
    torch.manual_seed(0)
    step = trainer_step(build_network(name, resolution=n), other_scenes_only=True)
    c = crop or n
    g = torch.Generator().manual_seed(0)
    batch = {"tsdf": torch.rand(BATCH, 1, c, c, c, generator=g),
             "points": torch.rand(BATCH, LABELS, 3, generator=g) * (c - 1),
             "rotations": torch.nn.functional.normalize(torch.randn(BATCH, LABELS, 4,
                                                                    generator=g), dim=-1),
             "widths": torch.rand(BATCH, LABELS, generator=g) * 8,
             "labels": (torch.rand(BATCH, LABELS, generator=g) < 0.3).float(),
             "valid": torch.ones(BATCH, LABELS), "scene": torch.arange(BATCH)}
    return median_seconds(lambda: step(batch), repeats)


def detect_seconds(name: str, n: int, turns: int, threads: int, repeats: int) -> float:
    torch.set_num_threads(threads)
    net = build_network(name, resolution=n).eval()
    grid = np.random.default_rng(0).random((n, n, n)).astype(np.float32)
    try:
        return median_seconds(lambda: predict_volumes(net, grid, turns=turns), repeats)
    finally:
        torch.set_num_threads(1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    busy = busy_cores()
    rows = []
    for label, name, n, crop in CANDIDATES:
        net = build_network(name, resolution=n)
        slow = n == 80 and crop is None
        step = train_step_seconds(name, n, crop, 1 if slow else args.repeats)
        row = {"network": label, "registry name": name, "grid": f"{n}³",
               "training input": f"{crop}³ crop" if crop else "whole",
               "levels": _levels(net, n),
               "parameters (M)": round(sum(p.numel() for p in net.parameters()) / 1e6, 2),
               "train step (s, 1 thread)": round(step, 2)}
        for turns, threads in ((1, 1), (4, 1), (4, 2)):
            row[f"detect {turns} turn{'s' * (turns > 1)}, {threads} thr (s)"] = round(
                detect_seconds(name, n, turns, threads, 1 if slow else args.repeats), 2)
        rows.append(row)
        print(row, flush=True)
    notes = ("Training step: batch 4 × 128 labelled voxels, TrainModule (grasp losses, "
             "contrast and bank update where the entry has one), backward, Adam; random "
             "inputs (the cost does not depend on the values); median of "
             f"{args.repeats} after a warm-up (1 for the whole 80³). Detection: "
             "predict_volumes on one whole volume (the dense heads), median likewise. "
             f"{busy_cores_note(busy).capitalize()}; above 0.5 on 2 cores, the 2-thread "
             "column is oversubscribed. Reproduce: .venv/bin/python benchmarks/bench_paper_scales.py")
    write_table("paper_scales_cost", "The paper's cell sizes: training and detection cost",
                rows, notes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
