"""Objects at rest: how far the demo's piles drift while nothing touches them.

A settled pile should stay where it settled while the wrist camera scans it; when it does
not, the TSDF fuses a moving scene and objects walk off the table before the first grasp
(the demo's cone, seed 0). Point contact between two rigid bodies gives one contact point
per convex piece, so a cone on its side or a prism on a face rocks from step to step; a
compliant hydroelastic table gives each resting face a pressure patch. This measures the
station's physics (table contact × discrete contact approximation, 5 ms) on the demo's
piles (five objects asked, seeds 0–7) between t = 1 s and t = 8 s of the round (the scan),
side by side, and the data-generation world's (``sim.world.GraspWorld``, rigid table,
lagged, 10 ms) over 6 s on the same piles.

    .venv/bin/python benchmarks/bench_rest.py [--seeds 8]

Results in ``benchmarks/results/rest.md``.
"""

import argparse
import re
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import write_table

from miscgrasp_drake import MODELS_DIR
from miscgrasp_drake.cli import DEFAULT_SCENARIO
from miscgrasp_drake.closed_loop import rest_drift
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.scenario import load_scenario
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene_retrying
from miscgrasp_drake.sim.world import GraspWorld

TABLE = MODELS_DIR / "table" / "table.sdf"
RIGID = "<drake:rigid_hydroelastic/>"
COMPLIANT = "<drake:compliant_hydroelastic/>"


def table_variant(kind: str, folder: Path) -> str:
    """A copy of the shipped table whose top is ``rigid`` or ``compliant`` hydroelastic."""
    text = TABLE.read_text()
    if kind == "rigid":
        text = re.sub(r"\s*<drake:hydroelastic_modulus>[^<]*</drake:hydroelastic_modulus>", "",
                      text.replace(COMPLIANT, RIGID))
    elif RIGID in text:
        text = text.replace(RIGID, COMPLIANT + "<drake:hydroelastic_modulus>1e7"
                                   "</drake:hydroelastic_modulus>")
    path = folder / f"table_{kind}.sdf"
    path.write_text(text)
    return path.as_uri()


def build_piles(seeds: int) -> list:
    """The demo's piles (scene, assets), built once for every variant."""
    piles = []
    for seed in range(seeds):
        scene, assets, _ = build_scene_retrying(
            load_object_set("procedural"), SceneConfig(scene_type="pile", fixed_count=5), seed)
        piles.append((scene, assets))
    return piles


def station_drift(table_uri: str, approx: str, piles: list) -> tuple[np.ndarray, float]:
    scenario = load_scenario(DEFAULT_SCENARIO, scenario_text="plant_config: "
                             f"{{discrete_contact_approximation: {approx}}}")
    for d in scenario.directives:
        if d.add_model is not None and d.add_model.name == "table":
            d.add_model.file = table_uri
    wall = time.perf_counter()
    drift = np.concatenate([rest_drift(scenario, scene, assets, start=1.0, end=8.0)
                            for scene, assets in piles])
    return drift, time.perf_counter() - wall


def world_drift(piles: list) -> tuple[np.ndarray, float]:
    drift, wall = [], time.perf_counter()
    for scene, assets in piles:
        world = GraspWorld(scene, assets, SceneConfig().world, renderer=False)
        p0 = [world.object_pose(i).translation().copy() for i in scene.active_objects]
        world.advance(6.0)
        drift += [np.linalg.norm(world.object_pose(i).translation() - p)
                  for i, p in zip(scene.active_objects, p0, strict=True)]
    return np.asarray(drift), time.perf_counter() - wall


def row(case: str, d: np.ndarray, wall: float) -> dict:
    mm = 1000 * d
    return {"case": case, "objects": len(d), "median drift (mm)": round(float(np.median(mm)), 2),
            "max drift (mm)": round(float(mm.max()), 1) if np.isfinite(mm).all() else "diverged",
            "> 5 mm": int(np.sum(mm > 5)), "> 20 mm": int(np.sum(mm > 20)),
            "wall (s)": round(wall, 1)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=8)
    args = ap.parse_args()
    piles, rows = build_piles(args.seeds), []
    with tempfile.TemporaryDirectory() as tmp:
        for table in ("rigid", "compliant"):
            uri = table_variant(table, Path(tmp))
            for approx in ("lagged", "sap"):
                d, wall = station_drift(uri, approx, piles)
                rows.append(row(f"station, {table} table, {approx} 5 ms (scan, 7 s)", d, wall))
                print(rows[-1], flush=True)
    d, wall = world_drift(piles)
    rows.append(row("data-generation world, rigid table, lagged 10 ms (6 s)", d, wall))
    print(rows[-1])
    write_table("rest", "Objects at rest: drift of untouched piles", rows,
                f"The demo's piles (procedural set, five objects asked, seeds 0–{args.seeds - 1}); "
                "drift = displacement of each object's origin while nothing touches it. The "
                "station's scenario (`diagrams/sim_ur5_robotiq.yaml`) uses the compliant table "
                "(1e7 Pa) and SAP at 5 ms. Reproduce: .venv/bin/python benchmarks/bench_rest.py")


if __name__ == "__main__":
    main()
