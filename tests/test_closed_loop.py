"""The closed loop: the declutter policy, the executive system, and the full UR5 diagram."""

import numpy as np
import pytest

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.closed_loop import (
    build_declutter_diagram,
    resolve_checkpoint,
    run_declutter_round,
    workspace_in_world,
)
from miscgrasp_drake.learning.heuristics import top_down_planner
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.scenario import ScenarioError, load_scenario
from miscgrasp_drake.sim.scenes import SceneConfig, build_scene
from miscgrasp_drake.systems.grasp_executive import (
    AttemptOutcome,
    DeclutterPolicy,
    StopReason,
)

SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"
S, M, D = AttemptOutcome.SUCCESS, AttemptOutcome.MISS, AttemptOutcome.DROPPED


def test_policy_retries_after_a_failure_and_resets_the_streak():
    p = DeclutterPolicy(max_consecutive_failures=2)
    assert p.observe(workspace_clear=False, grasp_found=True)
    p.record(M)
    assert not p.done and p.consecutive_failures == 1
    assert p.observe(workspace_clear=False, grasp_found=True)  # retried
    p.record(S)
    assert p.consecutive_failures == 0 and p.successes == 1
    p.record(D)
    assert not p.done


def test_policy_stops_at_the_consecutive_failure_limit():
    p = DeclutterPolicy(max_consecutive_failures=2)
    for outcome in (S, M, D):
        p.record(outcome)
    assert p.done and p.stop_reason is StopReason.FAILURE_LIMIT
    assert (p.attempts, p.successes, p.failures) == (3, 1, 2)
    assert not p.observe(workspace_clear=False, grasp_found=True)
    single = DeclutterPolicy(max_consecutive_failures=1)
    single.record(M)
    assert single.stop_reason is StopReason.FAILURE_LIMIT


def test_policy_stops_when_clear_or_nothing_detected():
    p = DeclutterPolicy()
    p.record(S)
    assert not p.observe(workspace_clear=True, grasp_found=True)
    assert p.stop_reason is StopReason.WORKSPACE_CLEAR
    q = DeclutterPolicy()
    assert not q.observe(workspace_clear=False, grasp_found=False)
    assert q.stop_reason is StopReason.NO_GRASP


def test_missing_checkpoint_fails_at_build_time():
    s = load_scenario(SCENARIO, scenario_text="grasping: {checkpoint: /no/such/model.safetensors}")
    with pytest.raises(ScenarioError, match=r"checkpoint file not found.*no/such"):
        resolve_checkpoint(s.grasping.checkpoint)
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="single"), seed=0)
    with pytest.raises(ScenarioError, match="checkpoint file not found"):
        build_declutter_diagram(s, scene, assets)


def test_unknown_fusion_camera_is_named():
    s = load_scenario(SCENARIO, scenario_text="grasping: {cameras: [scene_camera, ceiling]}")
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="single"), seed=0)
    with pytest.raises(ScenarioError, match="ceiling"):
        build_declutter_diagram(s, scene, assets, planner=lambda tsdf: [])


def test_closed_loop_removes_objects_with_a_top_down_planner():
    """The whole UR5 diagram (fusion → planner → executive → station) clears objects."""
    scenario = load_scenario(SCENARIO)
    _, ws = workspace_in_world(scenario)
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="pile", fixed_count=3), seed=0)
    result = run_declutter_round(scenario, scene, assets, planner=top_down_planner(ws),
                                 max_sim_time=60.0)
    assert result.objects == 3
    assert result.removed >= 1, result
    assert result.successes >= 1 and result.attempts[0]["outcome"] == "SUCCESS", result
    assert result.stop_reason in ("WORKSPACE_CLEAR", "FAILURE_LIMIT", "NO_GRASP")
    assert np.isfinite(result.wall_time)



def test_a_diverging_simulation_ends_the_round_with_a_named_reason(monkeypatch):
    """NaN poses from contact (seen once in eight VGN rounds) end the round, not the run."""
    from pydrake.systems.analysis import Simulator

    scenario = load_scenario(SCENARIO)
    _, ws = workspace_in_world(scenario)
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="pile", fixed_count=3), seed=0)
    advance = Simulator.AdvanceTo

    def diverge_after_12s(self, t):
        if t > 12.0:
            raise RuntimeError("SceneGraph encountered a non-finite value (e.g., NaN or "
                               "infinity) on a pose input port.")
        return advance(self, t)

    monkeypatch.setattr(Simulator, "AdvanceTo", diverge_after_12s)
    result = run_declutter_round(scenario, scene, assets, planner=top_down_planner(ws),
                                 max_sim_time=60.0)
    assert result.stop_reason == "SIMULATION_DIVERGED"
    assert result.sim_time == pytest.approx(12.0)
    assert result.removed == result.successes


def test_released_checkpoint_removes_an_object_in_the_closed_loop():
    """The main job with the released MISCGrasp checkpoint and a fixed seed: the diagram
    scans, infers, grasps and removes at least one of three objects, by the protocol's rules.
    (Seeds 0-7 on this machine: objects removed by a grasp in 4 of 8 rounds; MODEL_CARD.md.)"""
    scenario = load_scenario(SCENARIO)
    resolve_checkpoint(scenario.grasping.checkpoint)  # shipped in models/checkpoints
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="pile", fixed_count=3), seed=0)
    result = run_declutter_round(scenario, scene, assets, max_sim_time=60.0)
    assert result.objects == 3
    assert result.removed >= 1, result
    assert result.successes >= 1, result
    assert result.stop_reason in ("WORKSPACE_CLEAR", "FAILURE_LIMIT", "NO_GRASP")
    assert all(a["quality"] is None or a["quality"] >= scenario.grasping.quality_threshold
               for a in result.attempts)
