"""Data-generation throughput: pre-pruning on/off on the same seeds, 1 vs 2 workers.

    .venv/bin/python benchmarks/bench_datagen.py [--scenes 3] [--grasp-points 20]

With ``stop_when_balanced`` off both arms try the same grasp candidates (same seeds), so
the difference is exactly the trials that pruning saves (and the labels it flips, reported
as "positives"). Writes ``benchmarks/results/datagen.md`` and ``.csv``.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import logging
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402

from miscgrasp_drake.datagen.config import DataGenConfig  # noqa: E402
from miscgrasp_drake.datagen.pipeline import audit_pruning, prepare_scene  # noqa: E402
from miscgrasp_drake.datagen.runner import run  # noqa: E402


def _row(name, config, summary, extra=None):
    c = summary.counts
    return {"arm": name, "scene_type": config.scene_type, "workers": config.workers,
            "scenes": summary.new_scenes, "labels": summary.new_labels,
            "positives": c["positives"], "trials": c["trials"],
            "pruned_fraction": c["pruned"] / max(c["candidates"], 1),
            "wall_s": summary.wall_s, "scenes_per_s": summary.scenes_per_s,
            "labels_per_s": summary.labels_per_s,
            "trials_per_label": c["trials"] / max(c["grasps"], 1),
            "trials_per_positive": c["trials"] / max(c["positives"], 1),
            "s_per_positive": summary.wall_s / max(c["positives"], 1), **(extra or {})}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--grasp-points", type=int, default=20)
    ap.add_argument("--scene-type", default="pile")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    base = DataGenConfig(scene_type=args.scene_type, num_scenes=args.scenes, seed=11,
                         grasp_points=args.grasp_points, stop_when_balanced=False,
                         positives=10**6, negatives=10**6, occupancy_points=0,
                         save_depth=False, progress=False)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, cfg in (("prune", base), ("no prune", dc.replace(base, prune=False)),
                          ("prune, 2 workers", dc.replace(base, workers=2))):
            summary = run(cfg, Path(tmp) / name.replace(" ", "_").replace(",", ""))
            rows.append(_row(name, cfg, summary))
            print(rows[-1], flush=True)
    audits = [audit_pruning(base, i, max_candidates=20) for i in range(args.scenes)]
    agreement = sum(a["failed"] for a in audits) / max(sum(a["checked"] for a in audits), 1)
    # Cost of the high-resolution TSDF: the fusion share of prepare_scene at 120³ vs 160³.
    fuse = {}
    for res in (120, 160):
        cfg = dc.replace(base, highres_resolution=res, prune=False)
        t0 = time.perf_counter()
        for i in range(args.scenes):
            prepare_scene(cfg, i)
        fuse[res] = (time.perf_counter() - t0) / args.scenes
    notes = (f"Procedural set, {args.scene_type}, 40³ grid, {args.grasp_points} grasp points × 6 "
             f"yaws per scene, all candidates labelled (no early stop), seeds 0..{args.scenes - 1}"
             f" of run seed 11; 2 shared CPU cores, nice'd, so wall times are noisy and the "
             f"2-worker arm competes with other jobs. Pruning agreement (pruned candidates "
             f"whose physics trial fails, {sum(a['checked'] for a in audits)} checked): "
             f"{agreement:.3f}. Scene preparation (build, render 6 views, fuse 40³ + high-res, "
             f"sample, prune): {fuse[120]:.2f} s/scene with 120³, {fuse[160]:.2f} s with 160³.")
    write_table("datagen", "Data generation: pre-pruning and workers", rows, notes)


if __name__ == "__main__":
    main()
