"""Scenes and the grasp trial: pile construction time, grasp-trial wall time and real-time
factor, and the time-step choice of the free-floating hand.

    .venv/bin/python benchmarks/bench_sim.py

Object import times per object are in ``benchmarks/results/object_import.md``
(``benchmarks/sweep_object_import.py``).
"""

from __future__ import annotations

import time

import numpy as np
from _results import write_table

from miscgrasp_drake.geometry import Grasp
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.sim.scene import SceneDescription, SceneObject
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene
from miscgrasp_drake.sim.trial import execute_grasp
from miscgrasp_drake.sim.world import GraspWorld, WorldConfig

R_DOWN = np.diag([1.0, -1.0, -1.0])


def cube_trials(time_step: float, approximation: str, n: int = 5):
    """Centred top-down grasps of a 5 cm cube: wall time, sim time and slip while lifted."""
    procedural = load_object_set("procedural")
    asset = procedural["box_small"].load()
    scale = 0.05 / max(asset.extents)
    scene = SceneDescription("single", 0, [SceneObject("procedural", "box_small", scale,
                                                       (0.2, 0.2, 0.0255))])
    world = GraspWorld(scene, [asset], WorldConfig(
        time_step=time_step, discrete_contact_approximation=approximation), renderer=False)
    world.advance(0.3)
    settled = scene.with_poses(world.object_poses())
    walls, sims, successes = [], [], 0
    for _ in range(n):
        world.set_object_poses(settled)
        t0, w0 = world.time, time.perf_counter()
        r = execute_grasp(world, Grasp(R_DOWN, [0.2, 0.2, settled.objects[0].position[2]
                                                 + 0.025 + 0.012]))
        walls.append(time.perf_counter() - w0)
        sims.append(world.time - t0)
        successes += r.success
    return float(np.median(walls)), float(np.median(sims)), successes / n


def main():
    rows = []
    procedural = load_object_set("procedural")
    for n in (5, 10):
        times, kept = [], []
        for seed in range(3):
            start = time.perf_counter()
            scene, _ = build_scene(procedural, SceneConfig(scene_type="pile", fixed_count=n),
                                   seed)
            times.append(time.perf_counter() - start)
            kept.append(len(scene.active_objects))
        rows.append({"case": f"pile of {n} (procedural, paper scaling), 3 seeds",
                     "median wall (s)": float(np.median(times)),
                     "objects kept": f"{np.mean(kept):.1f} of {n}", "real-time factor": "",
                     "success": ""})
    for step, approx in ((0.005, "lagged"), (0.01, "lagged"), (0.01, "sap"), (0.02, "lagged")):
        wall, sim, rate = cube_trials(step, approx)
        rows.append({"case": f"grasp trial, 5 cm cube, {approx} {step * 1000:g} ms",
                     "median wall (s)": wall, "objects kept": "",
                     "real-time factor": sim / wall, "success": rate})
    write_table("sim", "Scenes and the free-floating grasp trial", rows,
                "Real-time factor = simulated / wall seconds of one trial (pre-grasp, approach, "
                "close, lift, hold). The default is lagged at 10 ms (`WorldConfig`).")


if __name__ == "__main__":
    main()
