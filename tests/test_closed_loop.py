"""The closed loop: the declutter policy, the executive system, and the full UR5 diagram."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.math import RigidTransform

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.closed_loop import (
    RoundResult,
    _RemovalTracker,
    build_declutter_diagram,
    format_round,
    resolve_checkpoint,
    run_declutter_round,
)
from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.planning import TopDownPlanner
from miscgrasp_drake.scenario import ScenarioError, load_scenario
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene

SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"

#: The benchmark's top-down heuristic as the diagram's plumbing check: one grasp, the palm
#: 1 cm above the highest surface voxel whatever its normal, the fingertips clear of the table
#: (the former ``learning.heuristics.top_down_planner``, grasp for grasp).
TOP_DOWN = TopDownPlanner(depth=0.01, max_grasps=1, min_normal_z=-1.0, table_clearance=0.005)

#: The plumbing checks fuse the three fixed cameras (the shipped scenario scans with the wrist
#: camera, which takes longer and is tested in test_wrist_scan.py).
FIXED_CAMERAS = "grasping: {wrist_scan: null}"


def test_missing_checkpoint_fails_at_build_time():
    s = load_scenario(SCENARIO, scenario_text="grasping: {checkpoint: /no/such/model.safetensors}")
    with pytest.raises(ScenarioError, match=r"checkpoint file not found.*no/such"):
        resolve_checkpoint(s.grasping.checkpoint)
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="single"), seed=0)
    with pytest.raises(ScenarioError, match="checkpoint file not found"):
        build_declutter_diagram(s, scene, assets)


def test_checkpoint_uris_resolve_in_one_place_as_drake_resolves_them():
    """``load_network`` takes the scenario's ``package://`` URIs itself, through the one
    resolver ``resolve_checkpoint`` uses (``checkpoint.checkpoint_path``, Drake-free), which
    agrees with Drake's package map of the models."""
    import torch
    from pydrake.multibody.plant import MultibodyPlant

    from miscgrasp_drake.learning.checkpoint import (
        CheckpointError,
        checkpoint_path,
        load_network,
    )
    from miscgrasp_drake.robot_plant import make_parser

    url = "package://miscgrasp_models/checkpoints/vgn_40.safetensors"
    drake = Path(make_parser(MultibodyPlant(0.0)).package_map().ResolveUrl(url))
    path = resolve_checkpoint(url)
    assert path == checkpoint_path(url) and path.resolve() == drake.resolve()
    net, same = load_network(url), load_network(path)
    assert net.detection_calibrations == same.detection_calibrations
    assert all(torch.equal(v, same.state_dict()[k]) for k, v in net.state_dict().items())
    with pytest.raises(CheckpointError, match="package://miscgrasp_models/.*not in "
                                              "package://other"):
        load_network("package://other/model.safetensors")
    with pytest.raises(ScenarioError, match="checkpoint file not found.*package://other"):
        resolve_checkpoint("package://other/model.safetensors")


def test_unknown_fusion_camera_is_named():
    # The scenario refuses it, with the wrist scan on or off (issue 36: it was ignored while
    # the wrist scan observed) ...
    for scan in ("null", "{}"):
        with pytest.raises(ScenarioError, match=r"grasping.cameras: unknown camera\(s\) "
                                                r"\['ceiling'\]"):
            load_scenario(SCENARIO, scenario_text=f"grasping: {{wrist_scan: {scan}, "
                                                  f"cameras: [scene_camera, ceiling]}}")
    # ... and so does the diagram, for a scenario changed after loading.
    s = load_scenario(SCENARIO, scenario_text="grasping: {wrist_scan: null}")
    s.grasping.cameras.append("ceiling")
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="single"), seed=0)
    with pytest.raises(ScenarioError, match="ceiling"):
        build_declutter_diagram(s, scene, assets, planner=lambda tsdf: [])


def test_closed_loop_removes_objects_with_a_top_down_planner():
    """The whole UR5 diagram (fusion → planner → executive → station) clears objects."""
    scenario = load_scenario(SCENARIO, scenario_text=FIXED_CAMERAS)
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="pile", fixed_count=3), seed=0)
    result = run_declutter_round(scenario, scene, assets, planner=TOP_DOWN,
                                 max_sim_time=60.0)
    assert result.objects == 3
    assert result.removed >= 1, result
    assert result.successes >= 1 and result.attempts[0]["outcome"] == "SUCCESS", result
    assert result.stop_reason in ("WORKSPACE_CLEAR", "FAILURE_LIMIT", "NO_GRASP")
    assert np.isfinite(result.wall_time)
    # Objects are removed only by successful grasps, one each; the rest that left fell.
    assert result.removed <= result.successes
    assert result.removed + result.fallen <= result.objects
    for a in result.attempts:
        assert len(a["removed"]) == (1 if a["outcome"] == "SUCCESS" else 0), a
    assert sorted(result.removed_objects) == sorted(n for a in result.attempts
                                                    for n in a["removed"])


class _FakePlant:
    """Object poses for ``_RemovalTracker`` (model instance ``object_NN`` → body NN)."""

    def __init__(self, xy):
        self.xy = {i: np.asarray(p, float) for i, p in enumerate(xy)}

    def GetModelInstanceByName(self, name):
        return int(name.split("_")[1])

    def GetBodyByName(self, name, instance):
        return instance

    def EvalBodyPoseInWorld(self, context, body):
        return RigidTransform([*self.xy[body], 0.05])


def test_a_round_counts_only_grasped_objects_as_removed_and_reports_fallen_ones():
    """Issue 16: an object that falls out of the workspace (dropped, knocked off) is not
    removed; the declutter rate counts objects removed by successful grasps, as the
    benchmark does."""
    ws = Workspace(origin=(0.3, -0.2, 0.0), size=0.4, resolution=40)
    names = ["ring", "cone", "disk", "prism"]
    scene = SimpleNamespace(active_objects=[0, 1, 2, 3],
                            objects=[SimpleNamespace(name=n) for n in names])
    plant = _FakePlant([(0.4, 0.0), (0.5, 0.1), (0.6, -0.1), (0.45, -0.05)])
    tracker = _RemovalTracker(plant, None, scene, ws, place_position=[0.45, 0.42, 0.25])
    log = []
    tracker.poll(log)
    plant.xy[3] = np.array([0.45, -0.3])  # prism slides off while the pile settles
    tracker.poll(log)
    log.append({"outcome": None})
    plant.xy[0] = np.array([0.75, 0.0])  # ring: lifted, then dropped outside
    tracker.poll(log)
    log[0]["outcome"] = "DROPPED"
    tracker.poll(log)
    log.append({"outcome": None})
    plant.xy[1] = np.array([0.46, 0.41])  # cone: carried to the place position
    plant.xy[2] = np.array([0.72, -0.1])  # disk: knocked off by the same grasp
    tracker.poll(log)
    log[1]["outcome"] = "SUCCESS"
    tracker.poll(log)
    attempts = [dict(a, time=1.0 + 5 * k, quality=0.8, position=[0.4, 0.0, 0.05])
                for k, a in enumerate(log)]
    removed, fallen = tracker.annotate(attempts)
    assert removed == ["cone"] and fallen == ["prism", "ring", "disk"]
    assert attempts[0]["removed"] == [] and attempts[0]["fell"] == ["ring"]
    assert attempts[1]["removed"] == ["cone"] and attempts[1]["fell"] == ["disk"]
    result = RoundResult(attempts, 4, len(removed), "FAILURE_LIMIT", 12.0, 3.0,
                         fallen=len(fallen), removed_objects=removed, fallen_objects=fallen)
    assert result.declutter_rate == pytest.approx(0.25)
    table = format_round(result)
    assert "removed by grasps 1, fallen 3" in table and "declutter rate 25.0 %" in table
    assert "removed cone, fell disk" in table and "fell before the first attempt: 1" in table



def test_a_diverging_simulation_ends_the_round_with_a_named_reason(monkeypatch):
    """NaN poses from contact (seen once in eight VGN rounds) end the round, not the run."""
    from pydrake.systems.analysis import Simulator

    scenario = load_scenario(SCENARIO, scenario_text=FIXED_CAMERAS)
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="pile", fixed_count=3), seed=0)
    advance = Simulator.AdvanceTo

    def diverge_after_12s(self, t):
        if t > 12.0:
            raise RuntimeError("SceneGraph encountered a non-finite value (e.g., NaN or "
                               "infinity) on a pose input port.")
        return advance(self, t)

    monkeypatch.setattr(Simulator, "AdvanceTo", diverge_after_12s)
    result = run_declutter_round(scenario, scene, assets, planner=TOP_DOWN,
                                 max_sim_time=60.0)
    assert result.stop_reason == "SIMULATION_DIVERGED"
    assert result.sim_time == pytest.approx(12.0)
    assert result.removed == result.successes


#: Seeds of the released checkpoint's closed-loop check, and how many of those rounds must
#: remove an object by a grasp. A bar that a working checkpoint and detection clear by a
#: margin (the shipped scenario, wrist scan and checked detection: with
#: miscgrasp_skip_infonce_all_40 and miscgrasp_skip_40 at their thresholds 6 of these 6 and
#: 8 of 8 seeds 0-7; with the VGN release 4 of 6 at 0.4 and
#: 3 of 6 at its own 0.55; VGN with the paper's detection and the fixed cameras 3 of 6),
#: not a tuned figure of one checkpoint.
RELEASE_SEEDS = range(6)
RELEASE_MIN_ROUNDS = 4


def test_released_checkpoint_removes_objects_in_the_closed_loop():
    """The main job with the released MISCGrasp checkpoint (whatever the scenario names:
    ``grasping.checkpoint``) on six 3-object piles: objects removed by successful grasps in
    at least RELEASE_MIN_ROUNDS rounds, by the protocol's rules."""
    from miscgrasp_drake.learning.checkpoint import detection_threshold, load_network

    scenario = load_scenario(SCENARIO)
    net = load_network(resolve_checkpoint(scenario.grasping.checkpoint),
                       device=scenario.grasping.device)
    g = scenario.grasping
    threshold, _ = detection_threshold(net, g.detection, g.quality_threshold)
    results = []
    for seed in RELEASE_SEEDS:
        scene, assets = build_scene(load_object_set("procedural"),
                                    SceneConfig(scene_type="pile", fixed_count=3), seed)
        result = run_declutter_round(scenario, scene, assets, net=net, max_sim_time=60.0)
        assert result.objects == len(scene.active_objects) >= 1  # a pile may lose one
        # A diverging contact (Drake's NaN poses) ends a round by name; it must stay rare.
        # The test's 60 s of simulated time may end a round that is still removing objects.
        assert result.stop_reason in ("WORKSPACE_CLEAR", "FAILURE_LIMIT", "NO_GRASP",
                                      "TIME_LIMIT", "SIMULATION_DIVERGED"), result
        assert result.removed <= result.successes, result
        assert all(a["quality"] is None or a["quality"] >= threshold for a in result.attempts)
        results.append(result)
    rounds = sum(r.removed >= 1 for r in results)
    summary = [(r.removed, r.fallen, r.stop_reason, [a["outcome"] for a in r.attempts])
               for r in results]
    print(summary)
    assert rounds >= RELEASE_MIN_ROUNDS, summary
    assert sum(r.stop_reason == "SIMULATION_DIVERGED" for r in results) <= 1, summary


def test_an_untouched_pile_stays_where_it_settled_in_the_station():
    """The demo's seed-0 pile (ring, triangular prism, cone) must rest while the arm scans:
    on a rigid table each rigid object touched it at one point per convex piece and rocked,
    and the cone walked 85 mm in 7 s and off the table before the first grasp
    (``benchmarks/results/rest.md``: ≤ 1.5 mm for every object of seeds 0–7 now)."""
    from miscgrasp_drake.closed_loop import rest_drift

    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="pile", fixed_count=5), seed=0)
    drift = rest_drift(load_scenario(SCENARIO), scene, assets, start=1.0, end=8.0)
    assert len(drift) == 3 and drift.max() < 0.004, drift


@pytest.mark.parametrize("pregrasp", [None, 0.1])
def test_detection_sweeps_the_body_from_the_scenarios_pregrasp(pregrasp, monkeypatch):
    """One pre-grasp: ``grasping.protocol.pregrasp_distance`` moves the arm's pre-grasp and
    the start of detection's swept-body check (not a copy in ``GripperSpec``)."""
    import miscgrasp_drake.geometry.keypoints as keypoints
    import miscgrasp_drake.learning.inference as inference
    from miscgrasp_drake.grasp_protocol import GraspProtocol
    from miscgrasp_drake.learning.networks import build_network

    text = "grasping: {wrist_scan: null, quality_threshold: 0.0, detection: {body_check: true}"
    text += "}" if pregrasp is None else f", protocol: {{pregrasp_distance: {pregrasp}}}}}"
    s = load_scenario(SCENARIO, scenario_text=text)
    expected = GraspProtocol().pregrasp_distance if pregrasp is None else pregrasp
    assert s.grasping.protocol.pregrasp_distance == expected
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="single"), seed=0)
    h = build_declutter_diagram(s, scene, assets, net=build_network("vgn", resolution=40))
    swept = []
    real = keypoints.swept_points_W

    def spy(R, p, pts_G, back):
        swept.append(float(np.max(back)))
        return real(R, p, pts_G, back)

    monkeypatch.setattr(keypoints, "swept_points_W", spy)
    ws = h.workspace
    c = (np.arange(ws.resolution) + 0.5) * ws.voxel_size
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    d = np.sqrt((x - 0.2) ** 2 + (y - 0.2) ** 2 + (z - 0.03) ** 2) - 0.03  # a ball
    tsdf = np.clip(0.5 + 0.5 * d / (4 * ws.voxel_size), 0.0, 1.0).astype(np.float32)
    tsdf[d > 4 * ws.voxel_size] = 0.0

    def volumes(net, grid, **kwargs):  # an untrained network's widths are all too small
        n = grid.shape[0]
        rotation = np.zeros((n, n, n, 4), np.float32)
        rotation[..., 0] = 1.0  # top-down: R_x(π)
        return (np.where(np.abs(d) < ws.voxel_size, 0.95, 0.0).astype(np.float32), rotation,
                np.full((n, n, n), 0.05, np.float32))

    monkeypatch.setattr(inference, "predict_volumes", volumes)
    h.inference.detect(tsdf)
    # Every check that sweeps from a pre-grasp starts at the protocol's (the table check
    # reads the fingers at the grasp alone: 0).
    assert set(swept) - {0.0} == {expected}, "detection checked no grasp" if not swept else ""
    assert h.inference.detector.planner.gripper.pregrasp_distance == expected


def test_the_scenarios_runtime_reaches_the_diagrams_detection():
    """``grasping.runtime`` is the runtime of the diagram's ``GraspInference`` (the one place
    the closed loop builds its planner), compiled before anything runs."""
    pytest.importorskip("openvino")
    from miscgrasp_drake.learning.networks import build_network

    s = load_scenario(SCENARIO, scenario_text="grasping: {wrist_scan: null, runtime: openvino}")
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="single"), seed=0)
    h = build_declutter_diagram(s, scene, assets, net=build_network("vgn", resolution=40))
    planner = h.inference.detector.planner
    assert planner.runtime == "openvino"
    assert planner._compiled is not None  # compiled when the diagram was built
    assert load_scenario(SCENARIO).grasping.runtime == "torch"
