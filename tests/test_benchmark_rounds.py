"""Clutter-removal rounds in the simulator: identical scenes, resume, smoke runs, tables."""

import json

import numpy as np
import pytest

from miscgrasp_drake.evaluation.clutter_removal import (
    load_rounds,
    round_path,
    round_seed,
    run_experiment,
    run_round,
)
from miscgrasp_drake.evaluation.experiments import (
    custom_experiment,
    paper_experiment,
    resolve_object_set,
)
from miscgrasp_drake.evaluation.planners import FunctionPlanner, TopDownPlanner, network_planner

# Small, fast settings: few objects, short settling, at most two grasps per round.
FAST = dict(rounds=2, max_attempts=2, settle_time=0.3)


def _nothing(obs):
    return []


def test_two_planners_see_identical_scenes(objects_root):
    exp = custom_experiment("pile", "vgn-pile-test", count=3, scale="vgn-pile", **FAST)
    seed = round_seed(7, 0)
    a = run_round(TopDownPlanner(), seed, exp, objects_root=objects_root)
    b = run_round(FunctionPlanner(_nothing, name="none", resolution=16), seed, exp,
                  objects_root=objects_root)
    assert a.scene == b.scene and a.object_count == b.object_count > 0
    assert b.end_reason == "no_grasp" and b.attempts == []
    before = a.attempts[0].scene_before["objects"]  # the first attempt saw the initial scene
    assert [o["name"] for o in before] == [o["name"] for o in a.scene["objects"]]
    assert np.allclose([o["position"] for o in before], [o["position"] for o in a.scene["objects"]])


def test_egad_single_smoke_and_resume(objects_root, tmp_path):
    exp = paper_experiment("egad-single", **FAST)
    calls = []

    def counting(obs):
        calls.append(1)
        return TopDownPlanner()(obs)

    planner = FunctionPlanner(counting, name="top-down")
    logs = run_experiment(planner, exp, tmp_path, seed=0, objects_root=objects_root,
                          progress=False)
    assert [r.object_names for r in logs] == [["A0-small"], ["A0-medium"]]
    assert all(r.attempts for r in logs) and (tmp_path / "grasps.csv").is_file()
    first = round_path(tmp_path, 0).read_text()
    round_path(tmp_path, 1).unlink()  # as if killed during round 1
    n = len(calls)
    again = run_experiment(planner, exp, tmp_path, seed=0, objects_root=objects_root,
                           progress=False)
    assert round_path(tmp_path, 0).read_text() == first  # not rerun
    assert len(calls) - n == len(again[1].attempts)
    assert [r.scene for r in again] == [r.scene for r in logs]
    # A smaller --rounds on the larger run reports the first round; the folder's tidy
    # tables keep listing both, as the tools that read round files see them.
    assert len(run_experiment(planner, exp, tmp_path, seed=0, rounds=1,
                              objects_root=objects_root, progress=False)) == 1
    assert len((tmp_path / "rounds.csv").read_text().strip().splitlines()) == 1 + 2
    with pytest.raises(ValueError, match="another"):
        run_experiment(planner, exp, tmp_path, seed=1, objects_root=objects_root)


@pytest.mark.parametrize("name", ["pile-pile", "packed-packed"])
def test_multi_object_smoke(name, objects_root, tmp_path):
    exp = paper_experiment(name, object_count=3, **FAST)
    logs = run_experiment(TopDownPlanner(), exp, tmp_path, objects_root=objects_root,
                          progress=False)
    assert len(logs) == 2 and all(r.object_count > 0 for r in logs)
    assert all(r.end_reason in ("cleared", "no_grasp", "max_failures", "max_attempts")
               for r in logs)


def test_egad_adv_pile_object_set(objects_root):
    s = resolve_object_set(paper_experiment("egad-adv-pile"), objects_root)
    assert s.name == "egad+adv" and len(s) == 49 + 13


@pytest.mark.slow
def test_egad_adv_pile_smoke(objects_root, tmp_path):
    # Slow on a cold cache: EGAD meshes need a convex decomposition on first import.
    exp = paper_experiment("egad-adv-pile", object_count=3, **FAST)
    logs = run_experiment(TopDownPlanner(), exp, tmp_path, objects_root=objects_root,
                          progress=False)
    assert len(logs) == 2


def test_untrained_network_planner_round_and_tables(objects_root, tmp_path):
    from miscgrasp_drake.evaluation.tables import write_tables
    from miscgrasp_drake.learning.checkpoint import save_checkpoint
    from miscgrasp_drake.learning.networks import build_network

    net = build_network("vgn", resolution=16)
    ckpt = save_checkpoint(tmp_path / "run", net, step=0)
    planner = network_planner(ckpt)
    assert planner.resolution == 16 and planner.name == "vgn"
    exp = paper_experiment("egad-single", rounds=1)
    run_experiment(planner, exp, tmp_path / "runs" / exp.name / "vgn",
                   objects_root=objects_root, progress=False)
    logs = load_rounds(tmp_path / "runs" / exp.name / "vgn")
    assert len(logs) == 1 and logs[0].planner == "vgn"
    # Multi-object table from a scripted run folder + the EGAD table from a class file.
    classes = tmp_path / "classes.csv"
    classes.write_text("name,class,weight\nA0-small,easy,100\nA1-small,medium,100\n"
                       "A2-small,hard,100\n")
    pile = tmp_path / "runs" / "pile-pile" / "miscgrasp"
    pile.mkdir(parents=True)
    (pile / "run.json").write_text(json.dumps({"planner": "miscgrasp"}))
    logs[0].save(round_path(pile, 0))
    out = tmp_path / "results"
    written = write_tables(tmp_path / "runs", out, classes_csv=classes)
    names = {p.name for p in written}
    assert {"benchmark_multi_object.md", "benchmark_egad_single.md",
            "benchmark_results.png"} <= names
    md = (out / "benchmark_multi_object.md").read_text()
    assert "84.8" in md and "MISCGrasp" in md  # the paper's Pile-Pile SR alongside
    assert "202.9" in (out / "benchmark_egad_single.md").read_text()  # VGN (same data)
    assert np.isfinite(float((out / "benchmark_egad_single.csv").read_text().splitlines()[1]
                             .split(",")[-2]))
    # A second method on the same rounds: the EGAD-Single table gains its paired difference.
    twin = tmp_path / "runs" / exp.name / "vgn-twin"
    twin.mkdir()
    (twin / "run.json").write_text(json.dumps({"planner": "vgn-twin"}))
    logs[0].save(round_path(twin, 0))
    write_tables(tmp_path / "runs", out, classes_csv=classes, pairs=[("vgn", "vgn-twin")])
    egad = (out / "benchmark_egad_single.md").read_text()
    assert "| EGAD-Single | vgn − vgn-twin | 1 |" in egad and "0.0 [0.0, 0.0]" in egad


@pytest.mark.slow
def test_parallel_workers_give_the_same_rounds(objects_root, tmp_path):
    exp = paper_experiment("egad-single", **FAST)
    serial = run_experiment(TopDownPlanner(), exp, tmp_path / "serial",
                            objects_root=objects_root, progress=False)
    # worker_rounds=1: every round in a fresh process (the leak's bound must not move a round).
    parallel = run_experiment(TopDownPlanner(), exp, tmp_path / "parallel", workers=2,
                              objects_root=objects_root, progress=False, worker_rounds=1)
    assert [r.scene for r in parallel] == [r.scene for r in serial]
    assert [[a.outcome for a in r.attempts] for r in parallel] == \
        [[a.outcome for a in r.attempts] for r in serial]


def test_a_run_longer_than_a_workers_budget_gives_the_same_rounds(objects_root, tmp_path):
    """pydrake keeps every round's world, so a run of more than ``worker_rounds`` rounds goes
    to worker processes that are replaced (``worker_pool.RecyclingPool``); the rounds must
    not depend on the process they ran in, and the workers get the run's thread count."""
    exp = paper_experiment("egad-single", **FAST)
    serial = run_experiment(TopDownPlanner(), exp, tmp_path / "serial",
                            objects_root=objects_root, progress=False)
    recycled = run_experiment(TopDownPlanner(), exp, tmp_path / "recycled", workers=1,
                              worker_rounds=1, objects_root=objects_root, progress=False)
    assert [r.scene for r in recycled] == [r.scene for r in serial]
    assert [[(a.outcome, a.position) for a in r.attempts] for r in recycled] == \
        [[(a.outcome, a.position) for a in r.attempts] for r in serial]
