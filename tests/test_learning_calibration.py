"""Detection-threshold calibration and the threshold a checkpoint carries."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from miscgrasp_drake.learning.calibration import calibrate_threshold, threshold_table
from miscgrasp_drake.learning.checkpoint import (
    FORMAT,
    PAPER_THRESHOLD,
    CheckpointError,
    checkpoint_threshold,
)
from miscgrasp_drake.learning.networks import build_network


def test_calibration_picks_the_best_f_half_on_a_hand_made_case():
    # Positives score 0.62–0.8, negatives mostly below 0.6 with two strays at 0.72 and 0.9.
    q = np.array([0.8, 0.75, 0.7, 0.66, 0.62, 0.9, 0.72, 0.55, 0.4, 0.3, 0.2, 0.1])
    y = np.array([1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0], dtype=bool)
    rows = {r["threshold"]: r for r in threshold_table(q, y)}
    assert rows[0.6]["precision"] == pytest.approx(5 / 7) and rows[0.6]["recall"] == 1.0
    assert rows[0.7]["precision"] == pytest.approx(2 / 4)  # 0.9, 0.8, 0.75, 0.72 > 0.7
    cal = calibrate_threshold(q, y)
    # F0.5 at 0.55 and 0.60: 1.25·(5/7)/(0.25·5/7 + 1) = 0.7576; the tie goes to the higher.
    assert cal["threshold"] == 0.6 and cal["f0.5"] == pytest.approx(0.7576, abs=1e-4)
    with pytest.raises(ValueError):
        calibrate_threshold(q, np.zeros_like(y))


def test_checkpoint_threshold_reads_the_header_or_falls_back(tmp_path):
    net = build_network("vgn", resolution=16)
    tensors = {k: v.contiguous() for k, v in net.state_dict().items()}
    meta = {"format": FORMAT, "net_config": json.dumps(net.config.to_dict()),
            "train_config": "{}", "step": "1"}
    plain = tmp_path / "plain.safetensors"
    save_file(tensors, str(plain), metadata=meta)
    assert checkpoint_threshold(plain)[0] == PAPER_THRESHOLD
    cal = tmp_path / "cal.safetensors"
    save_file(tensors, str(cal), metadata={**meta, "detection_calibration": json.dumps(
        {"threshold": 0.65, "method": "max F0.5 on validation labels"})})
    t, source = checkpoint_threshold(cal)
    assert t == 0.65 and "F0.5" in source
    # The threshold travels with the loaded network (the diagram gets a network, not a path).
    from miscgrasp_drake.learning.checkpoint import load_network

    assert checkpoint_threshold(load_network(cal))[0] == 0.65
    assert checkpoint_threshold(load_network(plain))[0] == PAPER_THRESHOLD
    bad = tmp_path / "bad.safetensors"
    save_file(tensors, str(bad), metadata={**meta, "detection_calibration": json.dumps(
        {"threshold": 1.5})})
    with pytest.raises(CheckpointError, match="outside"):
        checkpoint_threshold(bad)
    assert torch.is_tensor(next(iter(tensors.values())))


def test_checked_detection_uses_its_own_round_calibrated_threshold(tmp_path):
    from miscgrasp_drake.learning.checkpoint import load_network, write_header_entry
    from miscgrasp_drake.learning.detection import DetectionOptions
    from miscgrasp_drake.planning import network_planner

    net = build_network("vgn", resolution=16)
    tensors = {k: v.contiguous() for k, v in net.state_dict().items()}
    path = tmp_path / "release.safetensors"
    save_file(tensors, str(path), metadata={
        "format": FORMAT, "net_config": json.dumps(net.config.to_dict()), "train_config": "{}",
        "step": "1", "detection_calibration": json.dumps({"threshold": 0.6, "method": "F0.5"})})
    # Without a round calibration, checked detection falls back to the label-calibrated one.
    assert checkpoint_threshold(path, checks=True)[0] == 0.6
    write_header_entry(path, "checked_detection_calibration",
                       {"threshold": 0.25, "method": "isotonic success on tuning rounds"})
    assert checkpoint_threshold(path)[0] == 0.6
    t, source = checkpoint_threshold(path, checks=True)
    assert t == 0.25 and "checked" in source
    assert checkpoint_threshold(load_network(path), checks=True)[0] == 0.25
    # The weights are untouched by the header rewrite.
    loaded = load_network(path).state_dict()
    assert all(torch.equal(loaded[k], v) for k, v in tensors.items())
    assert network_planner(path).threshold == 0.6
    assert network_planner(path, detection=DetectionOptions.checked()).threshold == 0.25


@pytest.mark.parametrize("preset, threshold", [("paper", None), ("checked", None),
                                               ("checked", 0.42)])
def test_every_caller_detects_a_release_at_the_same_threshold(preset, threshold, tmp_path,
                                                              monkeypatch):
    """The closed loop, ``GraspInference``, both ``NetworkPlanner``s and ``miscgrasp
    evaluate`` resolve one threshold for a released checkpoint (``detection_threshold``):
    the explicit one, else the header's calibration for the detection. (A network in memory
    was once detected at the paper's 0.9 whatever its header held.)"""
    from miscgrasp_drake import DIAGRAMS_DIR, MODELS_DIR, cli
    from miscgrasp_drake.closed_loop import build_declutter_diagram
    from miscgrasp_drake.errors import UserError
    from miscgrasp_drake.evaluation import clutter_removal
    from miscgrasp_drake.geometry import Workspace
    from miscgrasp_drake.learning.checkpoint import (
        detection_calibration,
        detection_threshold,
        load_network,
    )
    from miscgrasp_drake.learning.detection import DetectionOptions
    from miscgrasp_drake.objects.registry import load_object_set
    from miscgrasp_drake.planning import NetworkPlanner, network_planner
    from miscgrasp_drake.scenario import load_scenario
    from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene
    from miscgrasp_drake.systems.grasp_inference import GraspInference

    release = MODELS_DIR / "checkpoints" / "miscgrasp_skip_40.safetensors"
    detection = DetectionOptions.checked() if preset == "checked" else DetectionOptions()
    expected = threshold if threshold is not None else detection_calibration(
        release, checks=preset == "checked")["threshold"]
    assert detection_threshold(release, detection, threshold)[0] == expected
    net = load_network(release)
    ws = Workspace(origin=(0.0, 0.0, 0.0), size=net.config.workspace_size,
                   resolution=net.config.resolution)
    found = {
        "NetworkPlanner": network_planner(release, detection=detection,
                                          threshold=threshold).threshold,
        "from_network": NetworkPlanner.from_network(net, detection=detection,
                                                    threshold=threshold).threshold,
        "GraspInference": GraspInference(net, workspace=ws, detection=detection,
                                         threshold=threshold).detector.planner.threshold,
    }
    scenario = load_scenario(DIAGRAMS_DIR / "sim_ur5_robotiq.yaml",
                             scenario_text="grasping: {wrist_scan: null}")
    scenario.grasping.detection, scenario.grasping.quality_threshold = detection, threshold
    scene, assets = build_scene(load_object_set("procedural"),
                                SceneConfig(scene_type="single"), seed=0)
    handles = build_declutter_diagram(scenario, scene, assets, net=net)
    found["closed loop"] = handles.inference.detector.planner.threshold
    seen = {}

    def run_experiment(planner, exp, out, **kwargs):
        seen["planner"] = planner
        raise UserError("stop here")

    monkeypatch.setattr(clutter_removal, "run_experiment", run_experiment)
    args = ["evaluate", "--checkpoint", str(release), "--detection", preset, "--scene", "pile",
            "--objects", "procedural", "--rounds", "1", "--workers", "1",
            "--out", str(tmp_path)]
    assert cli.main(args + ([] if threshold is None else ["--threshold", str(threshold)])) == 2
    found["evaluate"] = seen["planner"].threshold
    assert found == dict.fromkeys(found, expected)
