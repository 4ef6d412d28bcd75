"""Data-generation throughput: the release generator against the new one, and label truth.

    MISCGRASP_OBJECTS_ROOT=../shared/objects .venv/bin/python benchmarks/bench_datagen.py \
        [--scenes 4] [--replay 200]

Per scene type (pile, packed), on the same run seed, scene indices and object sets
(procedural + the VGN training set of that type), two arms one after the other in one
process: ``release`` (VGN's sampler, 120 points × 6 yaws, 8 + 64 labels kept, stop when both
quotas are full: the config of the released checkpoints) and ``antipodal``
(``models/datagen/antipodal.yaml``: 16 VGN points + 64 antipodal proposals, every labelled
candidate kept, 3 sweep poses in pre-pruning). Reports labels/s, positives per core-second,
trials per positive, and the agreement of ``--replay`` labels of the new arm (positives and
negatives, pruned free negatives included) replayed each in a fresh world
(``datagen.compact.replay_labels``). Writes ``benchmarks/results/datagen.{md,csv}``.

``--pruning`` runs the earlier pre-pruning study instead (``datagen_pruning.{md,csv}``):
pruning on/off on the same candidates, 1 vs 2 workers.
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


ANTIPODAL_CONFIG = Path(__file__).resolve().parents[1] / "models" / "datagen" / "antipodal.yaml"


def compare_generators(scenes: int, replay: int, seed: int = 11) -> None:
    import json
    import random

    import yaml

    from miscgrasp_drake.datagen.compact import replay_labels
    from miscgrasp_drake.datagen.storage import read_labels

    rows, notes = [], []
    new_cfg = yaml.safe_load(ANTIPODAL_CONFIG.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        replay_rows = []
        for scene_type in ("pile", "packed"):
            base = DataGenConfig(scene_type=scene_type, num_scenes=scenes, seed=seed,
                                 object_sets=("procedural", f"vgn-{scene_type}-train"),
                                 occupancy_points=0, save_depth=False, progress=False)
            new = DataGenConfig.from_dict({**base.to_dict(), **new_cfg})
            for name, cfg in (("release", base), ("antipodal", new)):
                out = Path(tmp) / f"{scene_type}_{name}"
                summary = run(cfg, out)
                c = summary.counts
                cpu = sum(json.loads(p.read_text()).get("cpu_seconds", 0.0)
                          for p in (out / "scenes").glob("*.stats.json"))
                rows.append({
                    "scene_type": scene_type, "generator": name, "scenes": summary.new_scenes,
                    "labels": c["grasps"], "positives": c["positives"], "trials": c["trials"],
                    "cpu_s": cpu, "cpu_s_per_scene": cpu / max(summary.new_scenes, 1),
                    "labels_per_core_s": c["grasps"] / cpu,
                    "positives_per_core_s": c["positives"] / cpu,
                    "trials_per_positive": c["trials"] / max(c["positives"], 1),
                    "positive_share": c["positives"] / max(c["grasps"], 1)})
                print(rows[-1], flush=True)
                if name == "antipodal":
                    replay_rows += [dict(r, _root=str(out)) for r in read_labels(out)]
        # Replay a sample: half positives, half negatives (pruned free negatives among them).
        rnd = random.Random(0)
        pos = [r for r in replay_rows if r["label"] == 1]
        neg = [r for r in replay_rows if r["label"] == 0]
        sample = rnd.sample(pos, min(len(pos), replay // 2))
        sample += rnd.sample(neg, min(len(neg), replay - len(sample)))
        agree, kinds = [], []
        for root in sorted({r["_root"] for r in sample}):
            part = [r for r in sample if r["_root"] == root]
            agree += replay_labels(root, part)
            kinds += [("positive" if r["label"] else "pruned negative" if r["n_trials"] == 0
                       else "trialled negative") + f" ({r['proposal']})" for r in part]
    for r in rows:
        if r["generator"] == "antipodal":
            ref = next(x for x in rows if x["scene_type"] == r["scene_type"]
                       and x["generator"] == "release")
            r["positives_per_core_s_ratio"] = (r["positives_per_core_s"]
                                               / max(ref["positives_per_core_s"], 1e-9))
        else:
            r["positives_per_core_s_ratio"] = 1.0
    by_kind = {}
    for k, a in zip(kinds, agree, strict=True):
        n, m = by_kind.get(k, (0, 0))
        by_kind[k] = (n + 1, m + int(a))
    notes.append(
        f"Same run seed {seed}, scene indices 0..{scenes - 1} and object sets per type; one "
        "process, one after the other; core-seconds are the CPU time of the generating "
        "process (all its threads), so other jobs on the machine do not inflate them. Label "
        "truth: "
        f"{sum(agree)} of {len(agree)} replayed labels of the antipodal arm agree "
        f"({sum(agree) / max(len(agree), 1):.1%}) when each is re-run alone in a fresh world; "
        "by kind: " + "; ".join(f"{k} {m}/{n}" for k, (n, m) in sorted(by_kind.items())) + ".")
    write_table("datagen", "Data generation: release generator vs antipodal proposals", rows,
                " ".join(notes))


def pruning_study(args) -> None:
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
    write_table("datagen_pruning", "Data generation: pre-pruning and workers", rows, notes)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--replay", type=int, default=200)
    ap.add_argument("--pruning", action="store_true", help="the pre-pruning study instead")
    ap.add_argument("--grasp-points", type=int, default=20, help="(--pruning)")
    ap.add_argument("--scene-type", default="pile", help="(--pruning)")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if args.pruning:
        pruning_study(args)
    else:
        compare_generators(args.scenes, args.replay)


if __name__ == "__main__":
    main()
