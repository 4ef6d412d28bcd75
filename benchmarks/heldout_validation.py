"""Checkpoints side by side on held-out scenes that none of them trained on.

    .venv/bin/python benchmarks/heldout_validation.py --data data/heldout_pile,data/heldout_packed \
        models/checkpoints/vgn_40.safetensors runs/r4_vgn_40 ...

Held-out scenes come from the same generator with another seed (``models/tools/
make_release.sh heldout``), so every checkpoint is scored on scenes it never saw, unlike a
run's own validation split when a run is fine-tuned from earlier weights. Per checkpoint:
average precision of the quality ranking (threshold-free), precision and recall at 0.5, at
the checkpoint's own threshold and at the held-out F0.5 threshold, the rotation error of
positive labels (symmetric about the closing axis, degrees) and the width error (mm).
Writes ``benchmarks/results/<name>.md`` (``--name``, default ``heldout_validation``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402

from miscgrasp_drake.errors import UserError
from miscgrasp_drake.learning.calibration import calibrate_threshold, validation_scores
from miscgrasp_drake.learning.checkpoint import checkpoint_threshold, load_network
from miscgrasp_drake.learning.dataset import GraspDataset
from miscgrasp_drake.learning.runtimes import (
    OPENVINO_PRECISIONS,
    RUNTIMES,
    OpenVINONetwork,
    check_runtime,
)
from miscgrasp_drake.learning.train import validate


def average_precision(q: np.ndarray, y: np.ndarray) -> float:
    """Area under the precision–recall curve of ranking by ``q`` (positives ``y``)."""
    order = np.argsort(-q, kind="stable")
    hits = y[order].astype(float)
    if hits.sum() == 0:
        return float("nan")
    precision_at_k = np.cumsum(hits) / np.arange(1, len(hits) + 1)
    return float((precision_at_k * hits).sum() / hits.sum())


def precision_recall(q: np.ndarray, y: np.ndarray, t: float) -> tuple[float, float]:
    p = q >= t
    tp = int((p & y).sum())
    return tp / max(1, int(p.sum())), tp / max(1, int(y.sum()))


def row(path: str, data: GraspDataset, runtime: str = "torch", show_runtime: bool = False
        ) -> dict:
    net = load_network(path).eval()
    forward = None
    if runtime != "torch":
        forward = OpenVINONetwork(net, precision=OPENVINO_PRECISIONS[runtime])
    q, y = validation_scores(net, data, forward=forward)
    q, y = np.asarray(q, float), np.asarray(y, bool)
    own, _ = checkpoint_threshold(net)
    cal = calibrate_threshold(q, y)
    m = validate(net, data, torch.device("cpu"), max_scenes=len(data))
    precision = "f32" if forward is None else forward.precision
    out = {"checkpoint": path, **({"runtime": f"{runtime} ({precision})"} if show_runtime else {}),
           "AP": round(average_precision(q, y), 3),
           "own threshold": own, "held-out F0.5 threshold": cal["threshold"]}
    for name, t in (("0.5", 0.5), ("own", own), ("held-out F0.5", cal["threshold"])):
        p, r = precision_recall(q, y, t)
        out[f"P / R at {name}"] = f"{p:.3f} / {r:.3f}"
    out["rotation error (deg)"] = round(m["val_rotation_error_deg"], 1)
    out["width error (mm)"] = round(m["val_width_error_mm"], 1)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", help="checkpoint files or run directories")
    ap.add_argument("--data", required=True, help="held-out dataset directories, comma-separated")
    ap.add_argument("--name", default="heldout_validation",
                    help="result file name under benchmarks/results/ (default %(default)s)")
    ap.add_argument("--title", default="Checkpoints on held-out scenes (never trained on)")
    ap.add_argument("--runtimes", default="torch",
                    help="comma-separated runtimes of the quality scores, a row each "
                         f"({', '.join(RUNTIMES)}; the rotation and width errors are "
                         "PyTorch's) (default: %(default)s)")
    args = ap.parse_args()
    runtimes = [r for r in args.runtimes.split(",") if r]
    for r in runtimes:
        try:
            check_runtime(r, "--runtimes")
        except UserError as e:
            raise SystemExit(str(e)) from None
    torch.set_num_threads(1)
    data = GraspDataset(args.data.split(","), split="all")
    show = runtimes != ["torch"]
    rows = [row(p, data, r, show) for p in args.checkpoints for r in runtimes]
    n_grasps = sum(len(data.grasps(i).labels) for i in range(len(data)))
    n_pos = int(sum(data.grasps(i).labels.sum() for i in range(len(data))))
    name_flag = "" if args.name == "heldout_validation" else f" --name {args.name}"
    if show:
        name_flag += f" --runtimes {args.runtimes}"
    write_table(args.name, args.title, rows,
                notes=(f"{len(data)} held-out scenes ({args.data}), {n_grasps} labelled "
                       f"grasps, {n_pos} positive. AP: average precision of the quality "
                       "ranking over all labelled grasps. Reproduce: "
                       "benchmarks/heldout_validation.py --data " + args.data + name_flag + " " +
                       " ".join(args.checkpoints)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
