"""Turns a training checkpoint into a released one: float16 weights, same metadata, and
the detection threshold calibrated on the run's own validation scenes.

    .venv/bin/python models/tools/release_checkpoint.py runs/release_miscgrasp_40 \
        models/checkpoints/miscgrasp_40.safetensors [--no-calibration] \
        [--unseen-by datasets/ap_pile,datasets/ap_packed,...] \
        [--calibrate-on data/heldout_pile,data/heldout_packed]

Float16 halves the file (the released files stay a few MB to ~15 MB); ``load_network`` casts
back to float32. The script checks that the released file loads with ``load_network`` and
prints the largest quality difference against the float32 weights on a sample TSDF.
Calibration (``learning.calibration``): the run's validation split (its data, fraction and
seed from the checkpoint's ``train_config``) is scored with the released weights and the
threshold of best F0.5 is written into the header as ``detection_calibration``, which the
benchmark, ``GraspInference`` and the scenario use unless told otherwise.

A run fine-tuned from an earlier checkpoint (``--init-weights``) has validation scenes that
the earlier weights trained on. ``--unseen-by`` names the compact datasets (``datasets/``)
that the earlier weights were trained on: validation scenes listed there (same dataset name
and scene id) are left out of the calibration, so the threshold is chosen on scenes no
weights of the released file have seen. ``--calibrate-on`` instead names held-out dataset
directories (generated with another seed) whose every scene is used.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from miscgrasp_drake.learning.checkpoint import (
    FORMAT,
    atomic_write,
    load_network,
    read_checkpoint,
)
from miscgrasp_drake.learning.inference import predict_volumes


def _seen_scenes(compact_dirs: list[str]) -> set[tuple[str, str]]:
    from miscgrasp_drake.datagen.compact import read_compact

    seen = set()
    for d in compact_dirs:
        _, records, _ = read_compact(d)
        seen |= {(Path(d).name, r["scene_id"]) for r in records}
    return seen


def _calibration(path, train_config, unseen_by: list[str],
                 calibrate_on: list[str] | None = None) -> dict:
    from miscgrasp_drake.learning.calibration import calibrate_threshold, validation_scores
    from miscgrasp_drake.learning.dataset import GraspDataset

    if calibrate_on:
        data = GraspDataset(calibrate_on, split="all")
        q, y = validation_scores(load_network(path), data)
        cal = calibrate_threshold(q, y)
        cal["validation_scenes"] = len(data)
        cal["held_out_data"] = [Path(d).name for d in calibrate_on]
        return cal
    data = GraspDataset(train_config["data"], split="val",
                        val_fraction=train_config["val_fraction"], seed=train_config["seed"])
    seen = _seen_scenes(unseen_by)
    if seen:
        before = len(data.scenes)
        data.scenes = [s for s in data.scenes
                       if (data.infos[s[0]].root.name, s[1]) not in seen]
        print(f"calibration: {len(data.scenes)} of {before} validation scenes unseen by "
              f"{', '.join(unseen_by)}")
        if not data.scenes:
            raise SystemExit("no validation scene is left to calibrate on")
    q, y = validation_scores(load_network(path), data)
    cal = calibrate_threshold(q, y)
    cal["validation_scenes"] = len(data)
    if seen:
        cal["unseen_by"] = [Path(d).name for d in unseen_by]
    return cal


def main(src: str, dst: str, calibrate: bool = True, unseen_by: list[str] | None = None,
         calibrate_on: list[str] | None = None) -> None:
    config, train_config, step, tensors = read_checkpoint(src)
    half = {k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in
            tensors.items()}
    meta = {"format": FORMAT, "net_config": json.dumps(config.to_dict()),
            "train_config": json.dumps(train_config), "step": str(step)}
    out = Path(dst)
    atomic_write(out, lambda p: save_file(half, str(p), metadata=meta))
    if calibrate:
        cal = _calibration(out, train_config, unseen_by or [], calibrate_on)
        meta["detection_calibration"] = json.dumps(cal)
        atomic_write(out, lambda p: save_file(half, str(p), metadata=meta))
        print(f"{out}: detection threshold {cal['threshold']} ({cal['method']}: precision "
              f"{cal['precision']:.3f}, recall {cal['recall']:.3f} on {cal['grasps']} grasps "
              f"of {cal['validation_scenes']} validation scenes)")
    full, released = load_network(src), load_network(out)
    rng = np.random.default_rng(0)
    n = config.resolution
    grid = np.clip(rng.normal(0.5, 0.2, (n, n, n)), 0, 1).astype(np.float32)
    q_full = predict_volumes(full, grid)[0]
    q_rel = predict_volumes(released, grid)[0]
    print(f"{out}: {out.stat().st_size / 1e6:.1f} MB, step {step}, "
          f"max |Δquality| vs float32 = {np.abs(q_full - q_rel).max():.2e}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", help="training run directory or checkpoint")
    ap.add_argument("dst", help="released .safetensors file")
    ap.add_argument("--no-calibration", action="store_true")
    ap.add_argument("--unseen-by", default="", help="compact datasets, comma-separated")
    ap.add_argument("--calibrate-on", default="", help="held-out datasets, comma-separated")
    args = ap.parse_args()
    torch.set_num_threads(1)
    main(args.src, args.dst, calibrate=not args.no_calibration,
         unseen_by=[d for d in args.unseen_by.split(",") if d],
         calibrate_on=[d for d in args.calibrate_on.split(",") if d])
