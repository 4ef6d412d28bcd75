"""Does a network's score see how deep the object sits between the pads? Held-out labels by
palm gap, checkpoints side by side, no simulation.

    .venv/bin/python benchmarks/heldout_depth.py \
        --data data/paper_view/heldout_pile,data/paper_view/heldout_packed \
        models/checkpoints/miscgrasp_skip_infonce_all_40.safetensors \
        models/checkpoints/miscgrasp_paper_cells_whole_40.safetensors

Each labelled grasp of the held-out scenes gets a palm gap from the TSDF alone: the distance
from the palm plane to the nearest inside-band voxel between the pads (the closing-volume
lattice of ``learning.grasp_checks``, voxel resolution; none: the grasp closes on air). In the
benchmark, executed grasps held only at the fingertips — the object 25 mm or more from the
palm — slip most (``grasp_contact_geometry.py``). Per checkpoint and gap bin: the labels' own
success rate, the mean score of the positive and of the negative labels, and the AP within
the bin; a network whose score ignores depth gives the failing shallow labels the scores of
deep ones.

Labels rank grasps across the scene; detection picks the best voxel among neighbours, and
along an approach the neighbours are the same grasp at other depths. So the second table
reads, for each positive label, the score of the voxels 1 and 2 cm back along its approach
(the same grasp held nearer the fingertips; nearest voxel): a network that sees depth
scores them lower. Writes ``benchmarks/results/<name>.md`` / ``.csv`` and
``<name>_shift.md`` / ``.csv``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402
from heldout_validation import average_precision  # noqa: E402

from miscgrasp_drake.errors import UserError  # noqa: E402
from miscgrasp_drake.geometry import GripperSpec  # noqa: E402
from miscgrasp_drake.learning.checkpoint import load_network  # noqa: E402
from miscgrasp_drake.learning.config import to_network_input  # noqa: E402
from miscgrasp_drake.learning.dataset import GraspDataset  # noqa: E402
from miscgrasp_drake.learning.grasp_checks import (  # noqa: E402
    closing_lattice,
    lattice_inside,
    quat_xyzw_to_matrix,
)

#: palm-gap bins (mm); the last holds the grasps whose closing volume holds nothing
GAP_BINS = ((0, 15), (15, 25), (25, 41))


def label_gaps(data: GraspDataset, voxel_size: float, gripper: GripperSpec) -> list[np.ndarray]:
    """Per scene, (M,) palm gap (m) of each labelled grasp; NaN where the pads close on air."""
    lattice = torch.from_numpy(closing_lattice(gripper, voxel_size)).float()
    out = []
    for i in range(len(data)):
        b = data.scene_batch(i)
        grid = b["tsdf"].float()
        unit = grid if data.tsdf_convention == "unit" else (grid + 1.0) / 2.0
        R = quat_xyzw_to_matrix(b["rotations"].float())
        inside = lattice_inside(unit, b["points"].float(), R, lattice)[0]  # (M, L)
        z = lattice[:, 2][None].expand_as(inside)
        gap = torch.where(inside, z, torch.full_like(z, np.inf)).amin(1) * voxel_size
        out.append(np.where(np.isfinite(gap.numpy()), gap.numpy(), np.nan))
    return out


#: shifts (m) back along the approach read for each positive label
BACK_SHIFTS = (0.0, 0.01, 0.02)


def scores(path: str, data: GraspDataset) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per scene, (M,) score of each label and (M, len(BACK_SHIFTS)) scores of its voxel
    moved back along its approach by each shift (nearest voxel, clamped to the grid)."""
    net = load_network(path).eval()
    at, back = [], []
    n = data.workspace.resolution
    with torch.no_grad():
        for i in range(len(data)):
            b = data.scene_batch(i)
            x = to_network_input(b["tsdf"], net.config.input_convention)
            approach = quat_xyzw_to_matrix(b["rotations"].float())[..., :, 2]  # (1, M, 3)
            pts = torch.cat([b["points"].float() - (d / data.workspace.voxel_size) * approach
                             for d in BACK_SHIFTS], dim=1).round().clamp(0, n - 1)
            q = torch.sigmoid(net.forward_at(x, pts)["quality"])[0].numpy()
            m = b["points"].shape[1]
            at.append(q[:m])
            back.append(q.reshape(len(BACK_SHIFTS), m).T)
    return at, back


def shift_rows(name: str, back: np.ndarray, y: np.ndarray) -> dict:
    pos = back[y]
    row = {"checkpoint": name, "positive labels": int(y.sum())}
    for k, d in enumerate(BACK_SHIFTS):
        row[f"score {1e3 * d:.0f} mm back"] = round(float(pos[:, k].mean()), 3)
    for k, d in enumerate(BACK_SHIFTS[1:], start=1):
        row[f"scored lower {1e3 * d:.0f} mm back %"] = round(
            100 * float((pos[:, k] < pos[:, 0]).mean()), 1)
    return row


def rows_for(name: str, q: np.ndarray, y: np.ndarray, gap: np.ndarray) -> list[dict]:
    rows = []
    bins = [(f"[{lo}, {hi}) mm", (gap * 1e3 >= lo) & (gap * 1e3 < hi)) for lo, hi in GAP_BINS]
    bins.append(("on air", np.isnan(gap)))
    for label, sel in bins:
        pos, neg = sel & y, sel & ~y
        rows.append({"checkpoint": name, "palm gap": label, "labels": int(sel.sum()),
                     "positive %": round(100 * float(y[sel].mean()), 1) if sel.any() else "",
                     "score of positives": round(float(q[pos].mean()), 3) if pos.any() else "",
                     "score of negatives": round(float(q[neg].mean()), 3) if neg.any() else "",
                     "AP in bin": (round(average_precision(q[sel], y[sel]), 3)
                                   if pos.any() and neg.any() else "")})
    return rows


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", help="checkpoint files or run directories")
    ap.add_argument("--data", required=True, help="held-out dataset folders, comma-separated")
    ap.add_argument("--name", default="heldout_depth")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    try:
        data = GraspDataset(args.data.split(","), split="all")
    except (UserError, ValueError) as e:
        raise SystemExit(f"heldout_depth: {e}") from None
    for path in args.checkpoints:
        if not Path(path).exists():
            raise SystemExit(f"heldout_depth: no checkpoint {path}")
    gaps = np.concatenate(label_gaps(data, data.workspace.voxel_size, GripperSpec()))
    labels = np.concatenate([data.grasps(i).labels > 0.5 for i in range(len(data))])
    table, shifted = [], []
    for path in args.checkpoints:
        at, back = scores(path, data)
        table += rows_for(Path(path).stem, np.concatenate(at), labels, gaps)
        shifted.append(shift_rows(Path(path).stem, np.concatenate(back), labels))
        print(f"{path}: done", flush=True)
    write_table(args.name, "Held-out labels by palm gap: does the score see depth?", table,
                notes=__doc__.split("\n\n", 2)[2].strip() + f"\n\n{len(data)} scenes "
                f"({args.data}), {len(labels)} labels. Reproduce: benchmarks/heldout_depth.py "
                f"--data {args.data} --name {args.name} " + " ".join(args.checkpoints))
    write_table(f"{args.name}_shift", "Positive labels moved back along their approach",
                shifted, notes=f"See `{args.name}.md`.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
