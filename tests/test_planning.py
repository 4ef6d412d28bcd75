"""The one planner contract (planning.py): the diagram's observation of a TSDF, the top-down
heuristic, and the benchmark's re-exports."""

import numpy as np

from miscgrasp_drake.geometry import GripperSpec, Workspace
from miscgrasp_drake.planning import (
    Observation,
    Planner,
    TopDownPlanner,
    observation_from_tsdf,
    tsdf_surface,
)


def _ball_tsdf(ws: Workspace, centre, radius) -> np.ndarray:
    c = (np.arange(ws.resolution) + 0.5) * ws.voxel_size
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    d = np.sqrt((x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2) - radius
    return np.clip(0.5 + 0.5 * d / (4 * ws.voxel_size), 0.0, 1.0).astype(np.float32)


def test_tsdf_surface_points_lie_on_the_zero_crossing_with_outward_normals():
    ws = Workspace(origin=(0.3, -0.2, 0.1), size=0.3, resolution=40)
    centre, r = np.array([0.15, 0.15, 0.05]), 0.04
    points, normals = tsdf_surface(_ball_tsdf(ws, centre, r), ws)
    assert len(points) > 100
    radial = points - (centre + ws.origin)
    dist = np.linalg.norm(radial, axis=1)
    assert np.all(np.abs(dist - r) <= ws.voxel_size)  # the last voxels before the surface
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    assert np.all(np.sum(normals * radial / dist[:, None], axis=1) > 0.9)
    assert tsdf_surface(np.zeros((40, 40, 40), np.float32), ws)[0].shape == (0, 3)


def test_top_down_grasps_the_top_of_the_ball_and_keeps_the_fingertips_off_the_table():
    ws = Workspace(origin=(0.3, -0.2, 0.1), size=0.3, resolution=40)
    obs = observation_from_tsdf(_ball_tsdf(ws, (0.15, 0.15, 0.05), 0.04), ws)
    assert isinstance(obs, Observation) and isinstance(TopDownPlanner(), Planner)
    grasps = TopDownPlanner()(obs)
    assert 1 <= len(grasps) <= 10 and grasps[0].quality == 1.0
    assert [g.quality for g in grasps] == sorted((g.quality for g in grasps), reverse=True)
    top = obs.points[np.argmax(obs.points[:, 2])]
    assert np.allclose(grasps[0].position, top + [0, 0, 0.02])
    assert np.allclose(grasps[0].rotation, np.diag([1.0, -1.0, -1.0]))
    # A low object: the palm stops finger depth + clearance above the table (workspace floor).
    low = observation_from_tsdf(_ball_tsdf(ws, (0.15, 0.15, 0.015), 0.015), ws)
    g = TopDownPlanner(depth=0.01, max_grasps=1, table_clearance=0.005)(low)[0]
    assert g.position[2] == np.float64(0.1 + GripperSpec().finger_depth + 0.005)


def test_benchmark_planners_re_exports_the_planning_module():
    from miscgrasp_drake import planning
    from miscgrasp_drake.evaluation import planners

    for name in ("Observation", "TopDownPlanner", "NetworkPlanner", "FunctionPlanner",
                 "network_planner", "planner_name"):
        assert getattr(planners, name) is getattr(planning, name)


def test_a_benchmark_run_records_its_detection_and_refuses_another_on_resume(tmp_path):
    import json

    import pytest

    from miscgrasp_drake.evaluation.clutter_removal import RunMismatchError, run_experiment
    from miscgrasp_drake.evaluation.experiments import ExperimentConfig
    from miscgrasp_drake.learning.detection import DetectionOptions
    from miscgrasp_drake.learning.networks import build_network
    from miscgrasp_drake.planning import NetworkPlanner

    net = build_network("vgn", resolution=16)
    paper = NetworkPlanner.from_network(net, threshold=0.5)
    checked = NetworkPlanner.from_network(net, threshold=0.5,
                                          detection=DetectionOptions.checked())
    assert checked.config.detection.turns == 4 and paper.config.detection.turns == 1
    exp = ExperimentConfig(name="pile", objects=("procedural",), object_count=3, rounds=0)
    run_experiment(paper, exp, tmp_path, progress=False)  # no rounds: only run.json

    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["planner_config"]["detection"]["body_check"] is False
    assert meta["planner_config"]["threshold"] == 0.5
    run_experiment(paper, exp, tmp_path, progress=False)  # the same planner resumes
    with pytest.raises(RunMismatchError, match="detection"):
        run_experiment(checked, exp, tmp_path, progress=False)
    # A run recorded before a detection option existed resumes: it ran without it.
    del meta["planner_config"]["detection"]["deepen"]
    (tmp_path / "run.json").write_text(json.dumps(meta))
    run_experiment(paper, exp, tmp_path, progress=False)
    with pytest.raises(RunMismatchError, match="detection"):
        run_experiment(NetworkPlanner.from_network(net, threshold=0.5,
                                                   detection=DetectionOptions(deepen=True)),
                       exp, tmp_path, progress=False)


def test_a_run_resumes_after_a_calibration_is_recorded_but_not_after_new_weights(tmp_path):
    """A run compares the checkpoint's tensors, not its header: ``record_checked_threshold``
    rewriting the header with the same weights resumes (at the same threshold); other weights
    are refused, and a run recorded before the weights hash compares the whole file."""
    import json

    import pytest
    import torch

    from miscgrasp_drake.evaluation.clutter_removal import RunMismatchError, run_experiment
    from miscgrasp_drake.evaluation.experiments import ExperimentConfig
    from miscgrasp_drake.learning.checkpoint import save_checkpoint, write_header_entry
    from miscgrasp_drake.learning.networks import build_network
    from miscgrasp_drake.planning import NetworkPlanner

    torch.manual_seed(0)
    net = build_network("vgn", resolution=16)
    ckpt = save_checkpoint(tmp_path / "run", net, step=1)
    exp = ExperimentConfig(name="pile", objects=("procedural",), object_count=3, rounds=0)
    out = tmp_path / "bench"
    run_experiment(NetworkPlanner(str(ckpt), threshold=0.5), exp, out, progress=False)
    before = json.loads((out / "run.json").read_text())
    write_header_entry(ckpt, "checked_detection_calibration", {"threshold": 0.3})
    run_experiment(NetworkPlanner(str(ckpt), threshold=0.5), exp, out, progress=False)
    # A run from before the weights hash: the file's own hash, which the header changed.
    del before["weights_sha256"]
    (out / "run.json").write_text(json.dumps(before))
    with pytest.raises(RunMismatchError, match="checkpoint_sha256"):
        run_experiment(NetworkPlanner(str(ckpt), threshold=0.5), exp, out, progress=False)
    (out / "run.json").unlink()
    run_experiment(NetworkPlanner(str(ckpt), threshold=0.5), exp, out, progress=False)
    with torch.no_grad():
        next(net.parameters()).add_(1.0)
    save_checkpoint(tmp_path / "run", net, step=1)
    with pytest.raises(RunMismatchError, match="weights_sha256"):
        run_experiment(NetworkPlanner(str(ckpt), threshold=0.5), exp, out, progress=False)


def test_a_resumed_run_refuses_another_tsdf_backend_and_a_failed_start_leaves_no_run_json(
        tmp_path):
    import json

    import pytest

    from miscgrasp_drake.evaluation.clutter_removal import RunMismatchError, run_experiment
    from miscgrasp_drake.evaluation.experiments import ExperimentConfig
    from miscgrasp_drake.planning import TopDownPlanner

    exp = ExperimentConfig(name="pile", objects=("procedural",), object_count=3, rounds=0)
    run_experiment(TopDownPlanner(), exp, tmp_path / "a", progress=False)
    assert json.loads((tmp_path / "a" / "run.json").read_text())["tsdf_backend"] == "open3d"
    with pytest.raises(RunMismatchError, match="tsdf_backend 'open3d' → 'torch'"):
        run_experiment(TopDownPlanner(), exp, tmp_path / "a", progress=False,
                       tsdf_backend="torch")
    with pytest.raises(RunMismatchError, match="resolution"):
        run_experiment(TopDownPlanner(resolution=48), exp, tmp_path / "a", progress=False)
    broken = exp.replace(objects=("no-such-object-set",), rounds=1)
    with pytest.raises(Exception, match="no-such-object-set"):
        run_experiment(TopDownPlanner(), broken, tmp_path / "b", progress=False)
    assert not (tmp_path / "b" / "run.json").exists()


def test_evaluate_and_generate_data_refuse_a_folder_another_live_run_is_writing(tmp_path,
                                                                               capsys):
    from miscgrasp_drake.cli import main
    from miscgrasp_drake.errors import RunLock

    with RunLock(tmp_path / "pile-pile" / "top-down"):
        code = main(["evaluate", "--experiment", "pile-pile", "--planner", "top-down",
                     "--rounds", "1", "--out", str(tmp_path)])
    assert code == 2 and "another live run" in capsys.readouterr().err
    with RunLock(tmp_path / "data"):
        code = main(["generate-data", str(tmp_path / "data"), "--scenes", "1",
                     "--object-sets", "procedural", "--no-progress"])
    assert code == 2 and "another live run" in capsys.readouterr().err


def test_a_run_records_its_machine_and_a_resume_elsewhere_adds_the_other(tmp_path, caplog):
    import json
    import logging

    from miscgrasp_drake.evaluation.clutter_removal import run_experiment
    from miscgrasp_drake.evaluation.experiments import ExperimentConfig
    from miscgrasp_drake.machine import machine_record
    from miscgrasp_drake.planning import TopDownPlanner

    exp = ExperimentConfig(name="pile", objects=("procedural",), object_count=3, rounds=0)
    meta_file = tmp_path / "run.json"
    run_experiment(TopDownPlanner(), exp, tmp_path, progress=False)
    here = machine_record()
    assert json.loads(meta_file.read_text())["machines"] == [here]
    assert here["drake"] and here["torch"] and here["python"]
    run_experiment(TopDownPlanner(), exp, tmp_path, progress=False)  # the same machine
    assert json.loads(meta_file.read_text())["machines"] == [here]
    elsewhere = {**here, "cpu": "Some CPU, 2 cores, AVX2"}
    meta_file.write_text(json.dumps({**json.loads(meta_file.read_text()),
                                     "machines": [elsewhere]}))
    with caplog.at_level(logging.WARNING):
        run_experiment(TopDownPlanner(), exp, tmp_path, progress=False)
    assert json.loads(meta_file.read_text())["machines"] == [elsewhere, here]
    assert "a run begun on Some CPU, 2 cores, AVX2" in caplog.text
    # A run recorded before runs named their machine resumes, and names this one.
    meta_file.write_text(json.dumps({k: v for k, v in json.loads(meta_file.read_text()).items()
                                     if k != "machines"}))
    run_experiment(TopDownPlanner(), exp, tmp_path, progress=False)
    assert json.loads(meta_file.read_text())["machines"] == [here]
