"""The resolution choice, measured: the paper's network at its own 80³ grid against the same
network at the paper's cell sizes on a 40³ grid, on the same scenes, at equal steps.

Both runs of ``models/tools/train_paper_cells.sh probe`` train on the first 500 scenes of
each shipped set (the same split), with the same seed and the same 6,000-step one-cycle
schedule stopped at the same step, on random crops of the same physical size (24 cm: 48³ at
80³, 24³ at 40³). Per run: the step time, the training-split grasp loss of the last 100 steps,
the validation metrics the trainer logged on whole volumes, and the average precision of the
quality ranking on the 24 held-out scenes of another generator seed (each at its own grid:
``data/heldout_*`` at 40³, ``data/heldout80/*`` rebuilt at 80³ from the same description),
with a bootstrap interval over scenes. Writes ``benchmarks/results/paper_scales.{md,csv}``.

    .venv/bin/python benchmarks/paper_scales_probe.py runs/probe_40_paper_cells_crop24 \\
        runs/probe_80_crop48
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import torch
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402
from heldout_validation import average_precision  # noqa: E402

from miscgrasp_drake.learning.calibration import validation_scores  # noqa: E402
from miscgrasp_drake.learning.checkpoint import load_network  # noqa: E402
from miscgrasp_drake.learning.dataset import GraspDataset  # noqa: E402

HELDOUT = {40: "data/heldout_pile,data/heldout_packed",
           80: "data/heldout80/heldout_pile,data/heldout80/heldout_packed"}


def _log(run: Path) -> list[dict]:
    with open(run / "log.csv", newline="") as f:
        return list(csv.DictReader(f))


def _scene_scores(net, data) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for i in range(len(data)):
        sub = _OneScene(data, i)
        out.append(validation_scores(net, sub))
    return out


class _OneScene:
    """A one-scene view of a dataset for ``validation_scores``."""

    def __init__(self, data, index):
        self.data, self.index = data, index

    def __len__(self):
        return 1

    def scene_batch(self, _):
        return self.data.scene_batch(self.index)


def heldout_ap(net, roots: str, boot: int = 1000) -> tuple[float, float, float]:
    """AP over all held-out labels and a 95 % bootstrap interval over scenes."""
    data = GraspDataset(roots.split(","), split="all")
    per_scene = _scene_scores(net, data)
    q = np.concatenate([s[0] for s in per_scene])
    y = np.concatenate([s[1] for s in per_scene])
    ap = average_precision(q, y)
    rng = np.random.default_rng(0)
    draws = []
    for _ in range(boot):
        pick = rng.integers(len(per_scene), size=len(per_scene))
        qq = np.concatenate([per_scene[k][0] for k in pick])
        yy = np.concatenate([per_scene[k][1] for k in pick])
        draws.append(average_precision(qq, yy))
    lo, hi = np.nanpercentile(draws, [2.5, 97.5])
    return ap, lo, hi


def crop_gap(net, roots: list[str], crop: int, scenes: int = 30) -> tuple[float, float]:
    """Grasp loss of the same labels seen through a training crop and in the whole volume
    (the run's validation scenes): what training on crops costs at test time."""
    from miscgrasp_drake.learning.config import to_network_input
    from miscgrasp_drake.learning.dataset import collate
    from miscgrasp_drake.learning.losses import grasp_losses

    val = GraspDataset(roots, split="val", val_fraction=0.05, seed=0)
    cropped, whole = [], []
    with torch.no_grad():
        for i in range(min(scenes, len(val))):
            c = collate([val.sample(i, np.random.default_rng(i), augment=False, labels=128,
                                    crop=crop)])
            w = collate([val.sample(i, np.random.default_rng(i), augment=False, labels=128)])
            w["valid"], w["labels"] = c["valid"], c["labels"]  # the labels inside the crop
            for batch, out in ((c, cropped), (w, whole)):
                x = to_network_input(batch["tsdf"], net.config.input_convention)
                out.append(float(grasp_losses(net.forward_at(x, batch["points"]),
                                              batch)["loss_grasp"]))
    return float(np.mean(cropped)), float(np.mean(whole))


def row_of(run: Path) -> dict:
    meta = yaml.safe_load((run / "config.yaml").read_text())
    net_cfg, train_cfg = meta["net_config"], meta["train_config"]
    rows = _log(run)
    train_rows = [r for r in rows if r.get("loss_grasp")]
    val_rows = [r for r in rows if r.get("val_loss")]
    last_step = int(train_rows[-1]["step"])
    recent = [float(r["loss_grasp"]) for r in train_rows if int(r["step"]) > last_step - 100]
    seconds = float(train_rows[-1]["elapsed_s"]) - float(train_rows[0]["elapsed_s"])
    per_step = seconds / max(1, last_step - int(train_rows[0]["step"]))
    torch.set_num_threads(1)
    net = load_network(run).eval()
    ap, lo, hi = heldout_ap(net, HELDOUT[int(net_cfg["resolution"])])
    v = val_rows[-1] if val_rows else {}
    crop = int(train_cfg.get("crop_size") or 0)
    on_crop, on_whole = (crop_gap(net, train_cfg["data"], crop) if crop
                         else (float("nan"), float("nan")))
    return {"run": run.name, "network": net_cfg["name"], "grid": f"{net_cfg['resolution']}³",
            "stage strides": "/".join(str(s) for s in net_cfg.get("stage_strides", [2, 2, 2])),
            "crop": f"{train_cfg.get('crop_size') or net_cfg['resolution']}³",
            "steps": last_step, "s/step": round(per_step, 2),
            "train grasp loss (last 100)": round(float(np.mean(recent)), 4),
            "val loss": v.get("val_loss", ""), "val precision": v.get("val_precision", ""),
            "val recall": v.get("val_recall", ""),
            "val rotation error (deg)": v.get("val_rotation_error_deg", ""),
            "held-out AP": round(ap, 3), "AP 95 % interval": f"[{lo:.3f}, {hi:.3f}]",
            "val loss, crop → whole": f"{on_crop:.3f} → {on_whole:.3f}"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    args = ap.parse_args()
    rows = [row_of(r) for r in args.runs]
    write_table("paper_scales", "The paper's network: 80³ against the paper's cell sizes on 40³, "
                "equal steps", rows, notes=(
                    "Same scenes (the first 500 of ap_pile and of ap_packed, the same split), "
                    "seed, schedule (6,000-step one-cycle, peak 4e-4, stopped at the step "
                    "shown) and crop size in metres (24 cm). s/step: wall time of the run, "
                    "one thread, on a machine that also ran the other training job. val: the "
                    "trainer's last validation on whole volumes (40 scenes of the split). "
                    "Held-out AP: 24 scenes of generator seed 7 (training objects), each "
                    "network on its own grid; interval: 95 % bootstrap over scenes. "
                    "val loss, crop → whole: the grasp loss of the labels inside a training "
                    "crop of 30 validation scenes, seen through the crop and in the whole "
                    "volume (what training on crops costs at test time). "
                    "Reproduce: models/tools/train_paper_cells.sh probe; "
                    ".venv/bin/python benchmarks/paper_scales_probe.py " +
                    " ".join(str(r) for r in args.runs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
