"""Closed-loop declutter rounds of the arm's diagram, per scenario variant: the rows that
``bench_closed_loop.py`` and ``bench_wrist_scan.py`` tabulate."""

from __future__ import annotations

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.closed_loop import resolve_checkpoint, run_declutter_round
from miscgrasp_drake.learning.checkpoint import load_network
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.scenario import load_scenario
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene_retrying

SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"


def round_rows(mode: str, scenario_text: str, seeds: range, objects: int,
               extra_total=None) -> list[dict]:
    """One row per seed of ``mode`` (the demo scenario with ``scenario_text`` on top) and a
    total row; ``extra_total(scenario, net)`` adds text to the total row's outcomes."""
    object_set = load_object_set("procedural")
    scenario = load_scenario(SCENARIO, scenario_text=scenario_text)
    net = load_network(resolve_checkpoint(scenario.grasping.checkpoint), device="cpu")
    rows = []
    totals = dict(objects=0, removed=0, successes=0, attempts=0, sim=0.0, wall=0.0, cleared=0)
    for seed in seeds:
        # A pile that does not settle is rebuilt from a derived seed (the demo's rule).
        scene, assets, _ = build_scene_retrying(
            object_set, SceneConfig(scene_type="pile", fixed_count=objects), seed)
        r = run_declutter_round(scenario, scene, assets, net=net, max_sim_time=120.0)
        print(mode, seed, r.removed, [a["outcome"] for a in r.attempts], r.stop_reason,
              flush=True)
        rows.append(dict(mode=mode, seed=seed, objects=r.objects, removed=r.removed,
                         fallen=r.fallen, successes=r.successes, attempts=len(r.attempts),
                         outcomes=" ".join(a["outcome"] or "-" for a in r.attempts),
                         stop=r.stop_reason, sim_s=round(r.sim_time, 1),
                         wall_s=round(r.wall_time, 1)))
        for k, v in (("objects", r.objects), ("removed", r.removed), ("successes", r.successes),
                     ("attempts", len(r.attempts)), ("sim", r.sim_time), ("wall", r.wall_time),
                     ("cleared", int(r.removed > 0))):
            totals[k] += v
    summary = (f"SR {100 * totals['successes'] / max(1, totals['attempts']):.0f} %, "
               f"DR {100 * totals['removed'] / max(1, totals['objects']):.0f} %; objects "
               f"removed in {totals['cleared']} of {len(seeds)} rounds")
    if extra_total is not None:
        summary += "; " + extra_total(scenario, net)
    rows.append(dict(mode=mode, seed="all", objects=totals["objects"], removed=totals["removed"],
                     fallen="", successes=totals["successes"], attempts=totals["attempts"],
                     outcomes=summary, stop="", sim_s=round(totals["sim"], 1),
                     wall_s=round(totals["wall"], 1)))
    return rows
