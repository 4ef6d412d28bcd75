"""Data generation: small pile / packed datasets, determinism, kill -9 resume, pruning, Ray."""

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from miscgrasp_drake.datagen import candidates as cand
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.pipeline import audit_pruning, generate_scene
from miscgrasp_drake.datagen.runner import run
from miscgrasp_drake.datagen.storage import ConfigMismatchError, DatasetWriter, load_scene
from miscgrasp_drake.dataset_format import ALL_COLUMNS, SCENE_ARRAYS, read_labels
from miscgrasp_drake.geometry import GripperSpec
from miscgrasp_drake.learning.dataset import GraspDataset


def small_config(scene_type: str, **kw) -> DataGenConfig:
    """CI-sized: 3 scenes, few grasp points, small quotas, few occupancy samples."""
    base = dict(scene_type=scene_type, num_scenes=3, seed=7, grasp_points=14, positives=2,
                negatives=6, occupancy_points=1000, scale_mode="vgn-" + (
                    "packed" if scene_type == "packed" else "pile"), progress=False)
    base.update(kw)
    return DataGenConfig(**base)


@pytest.fixture(scope="module", params=["pile", "packed"])
def dataset(request, tmp_path_factory):
    config = small_config(request.param)
    out = tmp_path_factory.mktemp(f"dg_{request.param}")
    t0 = time.perf_counter()
    summary = run(config, out)
    print(f"\n{request.param}: {summary.text()} [{time.perf_counter() - t0:.1f} s]")
    return config, out, summary


def test_dataset_has_three_scenes_both_labels_and_reads_back(dataset):
    config, out, summary = dataset
    rows = read_labels(out)
    ids = sorted({r["scene_id"] for r in rows})
    assert len(ids) == 3 and summary.counts["scenes"] == 3
    labels = {r["label"] for r in rows}
    assert labels == {0, 1}, f"labels present: {labels}"
    with open(out / "grasps.csv") as f:
        assert tuple(next(csv.reader(f))) == ALL_COLUMNS
    for r in rows:
        assert np.isclose(np.linalg.norm([r["qx"], r["qy"], r["qz"], r["qw"]]), 1, atol=1e-4)
        assert 0 <= r["width"] <= 0.0851 and r["grasp_type"] in ("power", "pinch")
    arrays, scene = load_scene(out, ids[0])
    assert arrays["tsdf"].shape == (40, 40, 40) and arrays["tsdf"].dtype == np.float32
    assert arrays["X_TC"].shape[1:] == (4, 4) and len(arrays["depth_images"]) == 6
    assert arrays["occupancy"].any() and arrays["occupancy_points"].shape == (1000, 3)
    assert scene.scene_id == ids[0] and scene.active_objects
    assert set(arrays) == set(SCENE_ARRAYS)  # the format names every array it writes
    # The trainer's reader reads the generator's files through the same format module.
    ds = GraspDataset([out], split="all")
    assert len(ds) == 3 and ds.tsdf(0).shape == (40, 40, 40)
    assert (ds.workspace.size, ds.resolution) == (config.workspace_size, config.resolution)
    assert [ds.scene_id(i) for i in range(3)] == ids
    assert sum(len(ds.grasps(i).labels) for i in range(3)) == len(rows)
    assert ds.occupancy(0)[0].shape == (1000, 3)
    assert not list(out.rglob(".*.tmp"))


def test_same_seed_regenerates_identical_labels(dataset):
    config, out, _ = dataset
    first = [r for r in read_labels(out) if r["scene_id"].endswith("000000")]
    again = generate_scene(config, 0)
    assert again.ok and len(again.rows) == len(first)
    for a, b in zip(first, again.rows, strict=True):
        for k in ("qx", "qy", "qz", "qw", "x", "y", "z", "width"):
            assert a[k] == pytest.approx(b[k], abs=2e-6), k
        assert (a["label"], a["outcomes"]) == (b["label"], b["outcomes"])


def test_mismatched_config_in_existing_dir_is_refused(dataset):
    config, out, _ = dataset
    with pytest.raises(ConfigMismatchError, match="grasp_points"):
        DatasetWriter(out, DataGenConfig(**{**config.to_dict(), "grasp_points": 99}))
    # Execution settings may change on resume.
    DatasetWriter(out, DataGenConfig(**{**config.to_dict(), "workers": 2, "num_scenes": 5}))


def test_kill_9_mid_run_resumes_to_exactly_n_scenes(tmp_path):
    config = small_config("pile")
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "miscgrasp_drake.cli", "generate-data", str(out),
           "--scene-type", "pile", "--scenes", "3", "--seed", "7", "--grasp-points", "14",
           "--positives", "2", "--negatives", "6", "--occupancy-points", "1000",
           "--scale-mode", "vgn-pile", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "labels").is_dir() and list((out / "labels").glob("*.csv")):
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert 1 <= len(list((out / "labels").glob("*.csv"))) < 3
    summary = run(config, out)  # the same command again
    assert summary.counts["scenes"] == 3 and summary.new_scenes < 3
    rows = read_labels(out)
    keys = [(r["scene_id"], r["x"], r["y"], r["z"], r["qx"]) for r in rows]
    assert len(keys) == len(set(keys)), "duplicate rows"
    assert len({r["scene_id"] for r in rows}) == 3
    assert sorted(p.stem for p in (out / "scenes").glob("*.npz")) == sorted(
        {r["scene_id"] for r in rows})
    assert not list(out.rglob(".*.tmp"))
    # The scene finished after the kill equals a fresh generation of it (seeded per scene).
    ref = generate_scene(config, 2)
    assert [r["outcomes"] for r in rows if r["scene_id"] == ref.scene_id] == [
        r["outcomes"] for r in ref.rows]


def test_pruned_candidates_fail_in_physics():
    config = small_config("pile", seed=3)
    stats = [audit_pruning(config, i, max_candidates=15) for i in range(2)]
    checked = sum(s["checked"] for s in stats)
    agreement = sum(s["failed"] for s in stats) / checked
    print(f"\npruning agreement: {agreement:.3f} over {checked} pruned candidates")
    assert checked >= 10 and agreement >= 0.8


@pytest.mark.slow
def test_ray_local_cluster_gives_identical_labels(dataset, tmp_path):
    pytest.importorskip("ray")
    config, out, _ = dataset
    ray_cfg = DataGenConfig(**{**config.to_dict(), "ray_address": "local", "workers": 2})
    run(ray_cfg, tmp_path / "ray")
    assert (tmp_path / "ray" / "grasps.csv").read_text() == (out / "grasps.csv").read_text()


# -- units -----------------------------------------------------------------------------------
def test_widest_run_middle_wraps_around_the_half_circle():
    f = cand.widest_run_middle
    assert f([0, 0, 0, 0, 0, 0]) is None
    assert f([0, 1, 1, 1, 0, 0]) == 2
    assert f([1, 1, 0, 0, 0, 1]) == 0  # run 5, 0, 1 wraps: middle is 0
    assert f([1, 0, 1, 1, 0, 0]) == 2  # widest of two runs, lower middle of an even run
    assert f([1, 1, 1, 1, 1, 1]) == 2


def test_candidate_frames_approach_against_the_normal():
    n = np.array([0.3, -0.2, 0.9])
    n /= np.linalg.norm(n)
    yaws = cand.yaw_angles(6)
    assert np.allclose(yaws, np.arange(6) * np.pi / 6)
    for R in cand.candidate_rotations(n, yaws):
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1)
        assert np.allclose(R[:, 2], -n)
    pts, nrm, depth = cand.sample_grasp_points(np.zeros((3, 3)), np.tile(n, (3, 1)), 5,
                                               np.random.default_rng(0), GripperSpec())
    fd = GripperSpec().finger_depth
    assert np.allclose(pts, nrm * (fd - depth)[:, None])
    assert np.all((depth >= -0.1 * fd) & (depth <= 1.1 * fd))
