"""Precision and recall of checkpoints on the validation scenes, at several quality thresholds.

    .venv/bin/python models/tools/validate_thresholds.py models/checkpoints/*.safetensors \
        [--data data/train_pile,data/train_packed] [--val-fraction 0.1] [--seed 0]

Uses the training split (same data, fraction and seed give the same held-out scenes) and
prints a Markdown table: the detection threshold of the closed loop is chosen from it.
"""

from __future__ import annotations

import argparse

import torch

from miscgrasp_drake.learning.checkpoint import load_network
from miscgrasp_drake.learning.config import to_network_input
from miscgrasp_drake.learning.dataset import GraspDataset

THRESHOLDS = (0.5, 0.7, 0.8, 0.9)


def qualities(net, data: GraspDataset) -> tuple[torch.Tensor, torch.Tensor]:
    qs, ys = [], []
    with torch.no_grad():
        for i in range(len(data)):
            b = data.scene_batch(i)
            x = to_network_input(b["tsdf"], net.config.input_convention)
            q = torch.sigmoid(net.forward_at(x, b["points"])["quality"])
            valid = b["valid"] > 0.5
            qs.append(q[valid])
            ys.append(b["labels"][valid] > 0.5)
    return torch.cat(qs), torch.cat(ys)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--data", default="data/train_pile,data/train_packed")
    ap.add_argument("--val-fraction", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    data = GraspDataset(args.data.split(","), split="val", val_fraction=args.val_fraction,
                        seed=args.seed)
    header = "| checkpoint | max quality | " + " | ".join(
        f"t={t}: predicted / precision / recall" for t in THRESHOLDS) + " |"
    print(header)
    print("|" + "---|" * (2 + len(THRESHOLDS)))
    for path in args.checkpoints:
        q, y = qualities(load_network(path), data)
        cells = []
        for t in THRESHOLDS:
            p = q > t
            tp = int((p & y).sum())
            cells.append(f"{int(p.sum())} / {tp / max(1, int(p.sum())):.3f} / "
                         f"{tp / max(1, int(y.sum())):.3f}")
        print(f"| `{path}` | {float(q.max()):.3f} | " + " | ".join(cells) + " |")
    print(f"\n{len(data)} validation scenes, {len(q)} grasps, {int(y.sum())} positive")


if __name__ == "__main__":
    main()
