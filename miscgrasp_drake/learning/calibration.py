"""Choosing a checkpoint's detection threshold on held-out scenes.

The paper detects at quality 0.9. A network trained at CPU scale may never reach 0.9 (networks
trained for a few thousand steps peak at 0.87–0.90 on validation), and then detection finds nothing: the
threshold belongs to the checkpoint, not to the method. ``calibrate_threshold`` scores the
labelled grasps of validation scenes and picks, on a fixed grid, the threshold with the best
F-beta (β = 0.5 by default: precision counts twice as much as recall, as a grasp executed on
a false positive costs a failed attempt while a missed good grasp usually has a neighbour).
"""

from __future__ import annotations

import numpy as np
import torch

from miscgrasp_drake.learning.base import gather_at_voxels
from miscgrasp_drake.learning.config import to_network_input

THRESHOLD_GRID = tuple(round(t, 2) for t in np.arange(0.50, 0.951, 0.05))


def validation_scores(net, data, max_scenes: int | None = None, forward=None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Predicted qualities (sigmoid) and labels of every labelled grasp of ``data``.

    ``forward``: the network's dense forward as another runtime runs it (a
    ``runtimes.OpenVINONetwork`` of ``net``), read at the grasps' voxels; None: ``net``'s own
    ``forward_at``."""
    qs, ys = [], []
    n = len(data) if max_scenes is None else min(len(data), max_scenes)
    with torch.no_grad():
        for i in range(n):
            b = data.scene_batch(i)
            x = to_network_input(b["tsdf"], net.config.input_convention)
            if forward is None:
                logits = net.forward_at(x, b["points"])["quality"]
            else:
                logits = gather_at_voxels(forward(x)["quality"], b["points"])[..., 0]
            q = torch.sigmoid(logits)
            valid = b["valid"] > 0.5
            qs.append(q[valid].numpy())
            ys.append((b["labels"][valid] > 0.5).numpy())
    return np.concatenate(qs), np.concatenate(ys)


def threshold_table(q: np.ndarray, y: np.ndarray, grid=THRESHOLD_GRID, beta: float = 0.5
                    ) -> list[dict]:
    """Precision, recall and F-beta of ``q > t`` against labels ``y`` for each t of ``grid``."""
    rows = []
    for t in grid:
        p = q > t
        tp = int((p & y).sum())
        precision = tp / int(p.sum()) if p.sum() else float("nan")
        recall = tp / int(y.sum()) if y.sum() else float("nan")
        f = ((1 + beta ** 2) * precision * recall / (beta ** 2 * precision + recall)
             if p.sum() and tp else 0.0)
        rows.append({"threshold": float(t), "predicted": int(p.sum()), "precision": precision,
                     "recall": recall, f"f{beta:g}": f})
    return rows


def calibrate_threshold(q: np.ndarray, y: np.ndarray, grid=THRESHOLD_GRID, beta: float = 0.5
                        ) -> dict:
    """The grid threshold with the best F-beta (ties: the higher threshold)."""
    if len(q) == 0 or not y.any():
        raise ValueError("calibration needs validation grasps with at least one positive")
    rows = threshold_table(q, y, grid, beta)
    key = f"f{beta:g}"
    best = max(rows, key=lambda r: (r[key], r["threshold"]))
    return {"threshold": best["threshold"], "method": f"max F{beta:g} on validation labels",
            "precision": best["precision"], "recall": best["recall"], key: best[key],
            "grasps": int(len(q)), "positives": int(y.sum()), "grid": list(grid)}
