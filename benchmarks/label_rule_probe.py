"""Training labels under the benchmark's grasp rule: the generator's approach-collision
negatives (or its pruned ones) replayed with VGN's clutter-removal rule.

    .venv/bin/python benchmarks/label_rule_probe.py --data data/ap_pile,data/ap_packed \
        --scenes 20 --per-scene 10
    .venv/bin/python benchmarks/label_rule_probe.py --outcome pruned --name label_rule_probe_pruned

Data generation labels a grasp whose approach touches anything a failure (VGN's generator,
``GraspProtocol(allow_approach_contact=False)``); the benchmark closes the gripper where the
contact stopped the approach and judges the lift (VGN's clutter removal,
``evaluation.experiments.benchmark_grasp_protocol``). A network trained on the first rule
learns to score low every grasp the second would still win that way — for a flat object on
the table that is most of them, since its fingertips reach the table. This script replays a
sample of the stored ``collision_approach`` negatives (``--outcome``; ``pruned``: the negatives
never trialled because the TSDF predicts the gripper to collide) (the first scenes of each dataset that
hold one, evenly spaced, a fixed sample per scene) in a fresh world of their scene under both
rules: the strict replay checks the sample against its stored label, the other says what
share of those labels the benchmark's rule would call a success, by the height of the grasp
centre above the table. Writes ``benchmarks/results/<name>.md`` / ``.csv``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402

from miscgrasp_drake.errors import UserError  # noqa: E402

#: grasp-centre height bins above the table top (m)
HEIGHT_BINS = ((0.0, 0.02), (0.02, 0.04), (0.04, 0.4))


def stored_negatives(root: Path, scenes: int, per_scene: int,
                     outcome: str = "collision_approach") -> list[dict]:
    """The sample: up to ``per_scene`` evenly spaced negatives of ``outcome`` from each of
    the first ``scenes`` scenes of ``root`` that hold one (``grasps.csv`` order)."""
    by_scene: dict[str, list[dict]] = {}
    with open(root / "grasps.csv", newline="") as f:
        for row in csv.DictReader(f):
            if row["outcome"] == outcome and row["label"] == "0":
                by_scene.setdefault(row["scene_id"], []).append(row)
    out = []
    for sid in sorted(by_scene)[:scenes]:
        rows = by_scene[sid]
        take = np.linspace(0, len(rows) - 1, min(per_scene, len(rows))).round().astype(int)
        out += [rows[i] for i in sorted(set(take))]
    return out


def replay(root: Path, rows: list[dict], objects_root: str | None) -> list[dict]:
    """Each row's grasp in a fresh world of its scene, under the strict and the clutter-removal
    rule, and whether the TSDF check at the grasp pose alone collides: ``{"height", "strict",
    "allow", "allow_outcome", "tsdf_at_grasp"}`` per row."""
    from scipy.spatial.transform import Rotation

    from miscgrasp_drake.datagen.compact import _world_for
    from miscgrasp_drake.datagen.config import DataGenConfig
    from miscgrasp_drake.datagen.pipeline import scene_config
    from miscgrasp_drake.datagen.relabel import replay_grasps
    from miscgrasp_drake.dataset_format import read_metadata, scene_path
    from miscgrasp_drake.geometry import Workspace
    from miscgrasp_drake.geometry.keypoints import tsdf_collision_mask
    from miscgrasp_drake.grasp_protocol import benchmark_grasp_protocol
    from miscgrasp_drake.sim.scene import SceneDescription

    config = DataGenConfig.from_dict(read_metadata(root)["config"])
    out = []
    by_scene: dict[str, list[dict]] = {}
    for r in rows:
        by_scene.setdefault(r["scene_id"], []).append(r)
    spec = scene_config(config).world.gripper_spec
    workspace = Workspace(size=config.workspace_size, resolution=config.resolution)
    for n, (sid, items) in enumerate(sorted(by_scene.items())):
        scene = SceneDescription.load(scene_path(root, sid, ".json"))
        world, _ = _world_for(scene, config, objects_root, renderer=False)
        strict = replay_grasps(world, scene, items, benchmark_grasp_protocol(False))
        allow = replay_grasps(world, scene, items, benchmark_grasp_protocol(True))
        # The generator's pruning check at the grasp pose alone (no pre-grasp, no sweep), on
        # the volume it pruned with: a prune that this clears came from the approach.
        with np.load(scene_path(root, sid, ".npz")) as z:
            grid = np.asarray(z["tsdf"])
        R = Rotation.from_quat([[float(r[k]) for k in ("qx", "qy", "qz", "qw")]
                                for r in items]).as_matrix()
        p = np.array([[float(r[k]) for k in "xyz"] for r in items])
        at_grasp = tsdf_collision_mask(R, p, grid, workspace, spec, check_pregrasp=False,
                                       finger_samples=config.prune_finger_samples)
        for r, s, a, g in zip(items, strict, allow, at_grasp, strict=True):
            out.append({"height": float(r["z"]), "strict": s.success,
                        "strict_outcome": s.outcome.value, "allow": a.success,
                        "allow_outcome": a.outcome.value, "tsdf_at_grasp": bool(g)})
        print(f"{root.name} {n + 1}/{len(by_scene)} scenes, {len(out)} grasps", flush=True)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default="data/ap_pile,data/ap_packed",
                   help="generated dataset folders (with grasps.csv and scenes/), comma-separated")
    p.add_argument("--scenes", type=int, default=20, help="scenes per dataset")
    p.add_argument("--per-scene", type=int, default=10, help="negatives per scene")
    p.add_argument("--objects-root", default=None, help="object meshes (MISCGRASP_OBJECTS_ROOT)")
    p.add_argument("--outcome", default="collision_approach",
                   choices=("collision_approach", "collision_pregrasp", "nothing_grasped",
                            "slipped", "pruned"),
                   help="the stored outcome of the negatives replayed")
    p.add_argument("--name", default="label_rule_probe")
    args = p.parse_args(argv)
    results, started = [], time.perf_counter()
    for d in args.data.split(","):
        root = Path(d)
        if not (root / "grasps.csv").is_file():
            raise UserError(f"--data: {root} holds no grasps.csv (a generated dataset folder)")
        rows = stored_negatives(root, args.scenes, args.per_scene, args.outcome)
        results += [dict(r, dataset=root.name) for r in replay(root, rows, args.objects_root)]
    table = []
    groups = [(ds, lo, hi, None) for ds in sorted({r["dataset"] for r in results}) + ["all"]
              for lo, hi in HEIGHT_BINS + ((0.0, 0.4),)]
    groups += [("all", 0.0, 0.4, True), ("all", 0.0, 0.4, False)]
    for ds, lo, hi, at_grasp in groups:
        sel = [r for r in results if (ds == "all" or r["dataset"] == ds)
               and lo <= r["height"] < hi
               and (at_grasp is None or r["tsdf_at_grasp"] == at_grasp)]
        if sel:
            table.append({
                "dataset": ds,
                "grasp centre above table (cm)": ("all" if (lo, hi) == (0.0, 0.4)
                                                  else f"{100 * lo:g}–{100 * hi:g}"),
                "TSDF collision at the grasp pose": {None: "either", True: "yes",
                                                     False: "no"}[at_grasp],
                "negatives replayed": len(sel),
                "still fail, strict rule (%)": round(100 * float(np.mean(
                    [not r["strict"] for r in sel])), 1),
                "succeed under the benchmark's rule (%)": round(100 * float(np.mean(
                    [r["allow"] for r in sel])), 1)})
    notes = (f"The first {args.scenes} scenes of each dataset that hold a `{args.outcome}` "
             f"negative, up to {args.per_scene} of them a scene, each replayed from the settled "
             "scene under the generator's rule (a touched approach fails) and the benchmark's "
             "(it closes where contact stopped it). Heights are of the grasp centre above the "
             "workspace floor (the table top). TSDF collision at the grasp pose: the "
             "generator's pruning check of the stored volume at the grasp alone (no pre-grasp "
             "or sweep poses). "
             f"{len(results)} grasps in {time.perf_counter() - started:.0f} s. Reproduce: "
             f"`.venv/bin/python benchmarks/label_rule_probe.py --data {args.data} "
             f"--scenes {args.scenes} --per-scene {args.per_scene}"
             + ("" if args.outcome == "collision_approach" else f" --outcome {args.outcome}")
             + ("" if args.name == "label_rule_probe" else f" --name {args.name}") + "`.")
    if args.outcome == "pruned":
        notes += (" Pruned negatives were never trialled (the TSDF predicts the gripper to "
                  "collide at the grasp or along its approach): the strict column says how "
                  "often that prediction is a failure when trialled.")
    what = ("Approach-collision" if args.outcome == "collision_approach"
            else f"`{args.outcome}`")
    path = write_table(args.name, f"{what} labels under the benchmark's grasp rule", table, notes)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
