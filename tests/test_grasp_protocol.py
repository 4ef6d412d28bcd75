"""One grasp protocol (issue 16): the trial, the benchmark loop and the arm's executive read
the same definition, set from the scenario, with one stop rule and one outcome enum."""

import dataclasses as dc

import numpy as np
import pytest

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.evaluation import clutter_removal
from miscgrasp_drake.evaluation.experiments import ExperimentConfig, paper_experiment
from miscgrasp_drake.geometry import GripperSpec
from miscgrasp_drake.grasp_protocol import GraspProtocol, Outcome, RoundPolicy, StopReason
from miscgrasp_drake.scenario import GraspingConfig, ScenarioError, load_scenario
from miscgrasp_drake.sim import trial
from miscgrasp_drake.systems.grasp_executive import ExecutiveConfig

SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"
S, M, D = Outcome.SUCCESS, Outcome.MISS, Outcome.DROPPED


def test_the_trial_the_benchmark_and_the_executive_share_one_protocol():
    p = GraspProtocol()
    # data generation and the benchmark: the same protocol but for the approach rule
    assert dc.replace(ExperimentConfig("x", ("x",)).trial, allow_approach_contact=False) == p
    assert ExecutiveConfig().protocol == p == GraspingConfig().protocol  # the arm
    assert load_scenario(SCENARIO).grasping.protocol == p  # the scenario file: VGN's values
    assert GripperSpec().pregrasp_distance == p.pregrasp_distance  # what pruning checks
    assert trial.Outcome is Outcome  # one outcome enum
    assert clutter_removal.END_FAILURES == StopReason.FAILURE_LIMIT.value  # one stop enum


def test_the_scenario_sets_the_executive_protocol_in_one_place():
    s = load_scenario(SCENARIO, scenario_text="grasping: {protocol: {lift_distance: 0.07, "
                                              "force_limit: 60.0, max_consecutive_failures: 3}}")
    cfg = ExecutiveConfig.from_grasping(s.grasping)
    assert cfg.protocol == s.grasping.protocol
    assert (cfg.protocol.lift_distance, cfg.protocol.force_limit) == (0.07, 60.0)
    policy = RoundPolicy.for_protocol(cfg.protocol, cfg.max_attempts)
    assert policy.max_consecutive_failures == 3
    # The same protocol object drives the trial: its lift ends 7 cm back along the approach.
    down = np.array([0.0, 0.0, -1.0])
    assert np.allclose(cfg.protocol.lift_position([0.1, 0.1, 0.05], down), [0.1, 0.1, 0.12])
    experiment = ExperimentConfig("x", ("x",), trial=s.grasping.protocol)
    assert experiment.trial.lift_distance == 0.07


def test_a_bad_protocol_value_names_the_field():
    with pytest.raises(ScenarioError, match="grasping.protocol.force_limit"):
        load_scenario(SCENARIO, scenario_text="grasping: {protocol: {force_limit: 1.0e5}}")
    with pytest.raises(ScenarioError, match="max_consecutive_failures"):
        load_scenario(SCENARIO, scenario_text="grasping: {protocol: "
                                              "{max_consecutive_failures: 0}}")


def test_lift_direction_and_verdicts():
    p = GraspProtocol()
    assert np.allclose(p.lift_direction([0.0, 0.0, -1.0]), [0, 0, 1])  # from above: back
    tilted = np.array([np.sin(0.5), 0.0, -np.cos(0.5)])  # 29° from vertical: back along it
    assert np.allclose(p.lift_direction(tilted), -tilted)
    assert np.allclose(p.lift_direction([1.0, 0.0, 0.0]), [0, 0, 1])  # side: straight up
    w = 0.085
    assert p.judge_closed(0.005, w, True) is M  # shut: nothing held
    assert p.judge_closed(0.03, w, False) is M  # open but nothing detected / between pads
    assert p.judge_closed(0.03, w, True) is None  # go on and lift
    assert p.judge_lifted(0.03, w, True) is S and p.judge_lifted(0.003, w, True) is D


def test_consecutive_failure_rule_retries_then_stops():
    p = RoundPolicy(max_consecutive_failures=2, max_attempts=10)
    assert p.observe(workspace_clear=False, grasp_found=True)
    p.record(M)
    assert p.check(workspace_clear=False)  # one failure: retry
    p.record(S)
    assert p.consecutive_failures == 0 and p.successes == 1
    p.record(M)
    p.record(D)
    assert (p.attempts, p.successes, p.failures) == (4, 1, 3)
    assert p.check(workspace_clear=True) is False  # a clear workspace is checked first
    assert p.stop_reason is StopReason.WORKSPACE_CLEAR
    q = RoundPolicy(max_consecutive_failures=2, max_attempts=10)
    q.record(M)
    q.record(D)
    assert not q.check(workspace_clear=False) and q.stop_reason is StopReason.FAILURE_LIMIT
    assert not q.observe(workspace_clear=False, grasp_found=True)  # stays stopped
    one = RoundPolicy(max_consecutive_failures=1, max_attempts=10)
    one.record(Outcome.UNREACHABLE)
    assert not one.check(workspace_clear=False)
    cap = RoundPolicy(max_consecutive_failures=5, max_attempts=2)
    cap.record(S)
    cap.record(S)
    assert not cap.check(workspace_clear=False) and cap.stop_reason is StopReason.ATTEMPT_LIMIT
    none = RoundPolicy()
    assert not none.observe(workspace_clear=False, grasp_found=False)
    assert none.stop_reason is StopReason.NO_GRASP


def test_the_benchmark_failure_limit_lives_in_the_protocol():
    assert paper_experiment("egad-single").trial.max_consecutive_failures == 1
    assert paper_experiment("pile-pile").trial.max_consecutive_failures == 2
    e = ExperimentConfig("x", ("x",), max_consecutive_failures=3)
    assert e.trial.max_consecutive_failures == 3 and "max_consecutive_failures" not in e.to_dict()
    assert dc.replace(e, rounds=2).trial.max_consecutive_failures == 3
    # A run begun before the move resumes: its top-level limit compares as the protocol's.
    defaults = dc.asdict(ExperimentConfig("x", ("x",)))
    old = {**defaults, "max_consecutive_failures": 2,
           "trial": {k: v for k, v in defaults["trial"].items()
                     if k not in ("pregrasp_distance", "max_consecutive_failures")}}
    assert clutter_removal._upgrade_experiment(old, defaults) == defaults


def test_the_benchmark_allows_approach_contact_and_data_generation_does_not():
    from miscgrasp_drake.evaluation.cli import _experiment
    from miscgrasp_drake.evaluation.experiments import benchmark_grasp_protocol

    assert not GraspProtocol().allow_approach_contact  # sim.trial's default: data generation
    assert GraspProtocol().approach_stopped() is Outcome.COLLISION_APPROACH
    assert GraspProtocol(allow_approach_contact=True).approach_stopped() is None
    assert paper_experiment("pile-pile").trial == benchmark_grasp_protocol()
    assert benchmark_grasp_protocol().allow_approach_contact

    class Args:
        scene = None; experiment = "pile-pile"; protocol = "paper"  # noqa: E702
        max_failures = None; approach_contact = "fail"; rescan = False  # noqa: E702

    assert not _experiment(Args()).trial.allow_approach_contact
    Args.approach_contact = "allow"
    assert _experiment(Args()).trial.allow_approach_contact


def test_a_run_from_before_the_approach_rule_resumes_only_under_the_strict_rule(tmp_path):
    import json

    from miscgrasp_drake.evaluation.clutter_removal import RunMismatchError, run_experiment
    from miscgrasp_drake.evaluation.experiments import benchmark_grasp_protocol
    from miscgrasp_drake.planning import TopDownPlanner

    strict = ExperimentConfig("pile", ("procedural",), object_count=3, rounds=0,
                              trial=benchmark_grasp_protocol(False))
    run_experiment(TopDownPlanner(), strict, tmp_path, progress=False)
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["experiment"]["trial"]["allow_approach_contact"] is False
    del meta["experiment"]["trial"]["allow_approach_contact"]  # as an older run wrote it
    (tmp_path / "run.json").write_text(json.dumps(meta))
    run_experiment(TopDownPlanner(), strict, tmp_path, progress=False)
    with pytest.raises(RunMismatchError, match="allow_approach_contact"):
        run_experiment(TopDownPlanner(), strict.replace(trial=benchmark_grasp_protocol()),
                       tmp_path, progress=False)


def test_a_run_from_before_a_nested_field_resumes_with_it_at_its_default(tmp_path):
    """``EvalRig.radius`` came after runs that recorded the rig without it: such a run resumes
    (None is the distance it ran at); a run of another radius does not."""
    import json

    from miscgrasp_drake.evaluation.clutter_removal import RunMismatchError, run_experiment
    from miscgrasp_drake.planning import TopDownPlanner

    experiment = ExperimentConfig("pile", ("procedural",), object_count=3, rounds=0)
    run_experiment(TopDownPlanner(), experiment, tmp_path, progress=False)
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["experiment"]["rig"]["radius"] is None
    del meta["experiment"]["rig"]["radius"]  # as an older run wrote it
    (tmp_path / "run.json").write_text(json.dumps(meta))
    run_experiment(TopDownPlanner(), experiment, tmp_path, progress=False)
    farther = experiment.replace(rig=dc.replace(experiment.rig, radius=0.8))
    with pytest.raises(RunMismatchError, match="radius"):
        run_experiment(TopDownPlanner(), farther, tmp_path, progress=False)
