"""What detection's valid band and the geometric grasp check do to each checkpoint's grasps.

    .venv/bin/python benchmarks/bench_grasp_checks.py models/checkpoints/*.safetensors \
        [--scenes 50] [--threshold 0.7] [--top 5]

On settled 3-object procedural piles (the closed-loop test's scenes), each checkpoint's
detections on the six-view benchmark TSDF are tried one by one with the benchmark's grasp
trial, the scene reset before each, with three detections: VGN's band rule (the outside band
grown by ``round(N / 20)`` voxels), the default band (grown to one finger depth from the
surface, ``detection.gripper_band_dilation``), and the default band with the grasps that close
on no object voxel or collide removed (``learning.grasp_checks``). Prints and writes
``benchmarks/results/grasp_checks.{md,csv}``: top-1 success, success within the top k, the
precision of the top k, and why the tried grasps failed.
"""

from __future__ import annotations

import argparse
import collections
import csv
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from miscgrasp_drake.evaluation.clutter_removal import SimEnv
from miscgrasp_drake.evaluation.experiments import ExperimentConfig
from miscgrasp_drake.evaluation.planners import NetworkPlanner
from miscgrasp_drake.learning.detection import DetectionOptions, band_dilation_for
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.sim.scene_builders import SceneConfig, SceneError, build_scene
from miscgrasp_drake.sim.trial import execute_grasp
from miscgrasp_drake.sim.world import GraspWorld

OUT = Path(__file__).resolve().parent / "results"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--threshold", type=float, default=0.7)
    ap.add_argument("--top", type=int, default=5)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    torch.set_num_threads(1)
    exp = ExperimentConfig(name="grasp-checks", objects=("procedural",), object_count=3)
    objects = load_object_set("procedural")
    variants = {"VGN band": DetectionOptions(band_dilation=band_dilation_for(40)),
                "finger-depth band": DetectionOptions(),
                "finger-depth band + check": DetectionOptions(geometric_check=True)}
    planners = {(Path(c).stem, v): NetworkPlanner(c, threshold=args.threshold, detection=kw)
                for c in args.checkpoints for v, kw in variants.items()}
    tried = {k: [] for k in planners}  # per scene: list of outcome names of the top k
    skipped: list[int] = []
    start = time.perf_counter()
    for seed in tqdm(range(args.scenes), desc="scenes"):
        try:
            scene, assets = build_scene(objects, SceneConfig(scene_type="pile", fixed_count=3),
                                        seed=seed)
        except SceneError as e:  # e.g. every object rolled off the table while settling
            skipped.append(seed)
            tqdm.write(f"skipped seed {seed}: {e}")
            continue
        world = GraspWorld(scene, assets, exp.world, renderer=True)
        world.set_object_poses(scene)
        obs = SimEnv(world, scene, exp).observe(40, 4.0)
        for key, planner in planners.items():
            outcomes = []
            for grasp in planner(obs)[: args.top]:
                world.set_object_poses(scene)
                outcomes.append(execute_grasp(world, grasp, exp.trial).outcome.name)
            tried[key].append(outcomes)
    wall = time.perf_counter() - start

    rows = []
    for (name, variant), scenes in tried.items():
        flat = [o for s in scenes for o in s]
        failures = collections.Counter(o for o in flat if o != "SUCCESS")
        rows.append({
            "checkpoint": name, "detection": variant,
            "scenes": len(scenes),
            "no_grasp": sum(not s for s in scenes),
            "top1_success": np.mean([bool(s) and s[0] == "SUCCESS" for s in scenes]),
            f"success_in_top{args.top}": np.mean([ "SUCCESS" in s for s in scenes]),
            f"precision_top{args.top}": (np.mean([o == "SUCCESS" for o in flat])
                                         if flat else 0.0),
            "tried": len(flat),
            "failures": ", ".join(f"{k.lower()} {v}" for k, v in failures.most_common()),
        })
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "grasp_checks.csv", "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    k = args.top
    lines = [
        "# Detection variants: VGN's band, the finger-depth band, and the geometric check",
        "",
        f"{args.scenes - len(skipped)} settled 3-object procedural piles (seeds "
        f"0–{args.scenes - 1}), six-view "
        f"40³ TSDF, threshold {args.threshold}, the top {k} detections each tried once with "
        "the benchmark's grasp trial (scene reset before each). "
        f"`benchmarks/bench_grasp_checks.py` ({wall / 60:.1f} min on this machine)."
        + (f" Skipped seeds (no valid scene): {skipped}." if skipped else ""),
        "",
        f"| checkpoint | detection | scenes without a grasp | top-1 success | success in top "
        f"{k} | precision of top {k} | grasps tried | failures |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| `{r['checkpoint']}` | {r['detection']} | {r['no_grasp']} | "
                     f"{r['top1_success']:.2f} | {r[f'success_in_top{k}']:.2f} | "
                     f"{r[f'precision_top{k}']:.2f} | {r['tried']} | {r['failures']} |")
    text = "\n".join(lines) + "\n"
    (args.out / "grasp_checks.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
