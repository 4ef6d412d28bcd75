"""Training end to end on a tiny synthetic dataset: overfitting, checkpoints, resume, CLI."""

import argparse
import csv
import dataclasses
import json
import logging

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from miscgrasp_drake.errors import UserError
from miscgrasp_drake.learning.checkpoint import (
    FORMAT,
    CheckpointError,
    latest_checkpoint,
    load_network,
    read_checkpoint,
    save_checkpoint,
)
from miscgrasp_drake.learning.cli import config_from_args, register_cli
from miscgrasp_drake.learning.dataset import GraspDataset
from miscgrasp_drake.learning.inference import predict_volumes
from miscgrasp_drake.learning.networks import build_network
from miscgrasp_drake.learning.synthetic import write_box_dataset
from miscgrasp_drake.learning.train import TrainConfig, cpu_has_native_bf16, train, validate

torch.set_num_threads(1)  # the CI machine has 2 shared cores; 1 thread avoids contention
RES = 16


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_box_dataset(tmp_path_factory.mktemp("data"), n_scenes=2, resolution=RES)


def _overfit_config(model, data, out, **kw):
    base = dict(model=model, data=[str(data)], out=str(out), steps=40, scenes_per_batch=2,
                augment=False, val_fraction=0.0, lr_initial=1e-4, lr_max=1e-3, log_every=5,
                val_every=10**6, checkpoint_every=10**6, progress=False, seed=0)
    base.update(kw)
    return TrainConfig(**base)


def _log_rows(run_dir):
    with open(run_dir / "log.csv", newline="") as f:
        return list(csv.DictReader(f))


def _grasp_losses(run_dir):
    return [float(r["loss_grasp"]) for r in _log_rows(run_dir) if r["loss_grasp"]]


@pytest.fixture(scope="module")
def misc_run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("misc")
    return train(_overfit_config("miscgrasp", data, out)), data


@pytest.mark.parametrize("model", ["vgn"])
def test_vgn_overfits(model, data, tmp_path):
    result = train(_overfit_config(model, data, tmp_path / "run"))
    losses = _grasp_losses(result.run_dir)
    assert losses[-1] <= 0.5 * losses[0], losses


def test_giga_trains_with_occupancy(data, tmp_path):
    result = train(_overfit_config("giga", data, tmp_path / "run", steps=3, log_every=1,
                                   occupancy_points=256))
    rows = _log_rows(result.run_dir)
    assert len(rows) == 3 and all(float(r["loss_occupancy"]) > 0 for r in rows)
    assert load_network(result.run_dir).config.architecture == "giga"


def test_miscgrasp_overfits_with_contrast(misc_run):
    result, data = misc_run
    losses = _grasp_losses(result.run_dir)
    assert losses[-1] <= 0.5 * losses[0], losses
    rows = _log_rows(result.run_dir)
    contrast = [float(r["loss_contrast"]) for r in rows if r["loss_contrast"]]
    assert result.net.config.contrast == "nnclr"
    assert contrast and all(c >= 0.0 for c in contrast)  # a cross-entropy
    spread = [float(r["contrast_spread"]) for r in rows if r["contrast_spread"]]
    assert min(spread) > 0.005  # no collapse
    assert (result.run_dir / "training.png").stat().st_size > 0
    ds = GraspDataset([data], split="all")
    metrics = validate(result.net, ds, torch.device("cpu"))
    assert metrics["val_accuracy"] >= 0.9 and metrics["val_recall"] >= 0.9
    assert metrics["val_rotation_error_deg"] < 30.0


def test_checkpoint_round_trip_gives_identical_outputs(misc_run):
    result, data = misc_run
    net = load_network(result.run_dir)
    assert net.config == result.net.config
    x = torch.rand(1, 1, RES, RES, RES)
    result.net.eval()
    with torch.no_grad():
        a, b = net(x), result.net(x)
    for key in ("quality", "rotation", "width"):
        assert torch.equal(a[key], b[key])
    cfg, train_cfg, step, _ = read_checkpoint(result.checkpoint)
    assert step == 40 and train_cfg["model"] == "miscgrasp" and cfg.resolution == RES


def test_predict_volumes_on_the_trained_network(misc_run):
    result, data = misc_run
    net = load_network(result.checkpoint)
    net.train()
    ds = GraspDataset([data], split="all")
    q, rot, width = predict_volumes(net, ds.tsdf(0))
    assert net.training  # mode restored
    assert q.shape == (RES,) * 3 and rot.shape == (RES,) * 3 + (4,) and width.shape == q.shape
    assert q.min() >= 0 and q.max() <= 1
    assert np.allclose(np.linalg.norm(rot, axis=-1), 1.0, atol=1e-4)
    g = ds.grasps(0)
    idx = tuple(np.round(g.points[g.labels > 0]).astype(int).T)
    assert np.median(q[idx]) > 0.5
    vs = net.config.voxel_size
    assert np.median(np.abs(width[idx] - g.widths[g.labels > 0] * vs)) < 0.01  # metres
    q2, _, _ = predict_volumes(net, 2 * ds.tsdf(0) - 1, input_convention="signed")
    assert np.allclose(q, q2, atol=1e-6)


def _weights_with_metadata(src, dst, **meta_changes):
    cfg, train_cfg, step, tensors = read_checkpoint(src)
    meta = {"format": FORMAT, "net_config": json.dumps(cfg.to_dict()),
            "train_config": "{}", "step": "1"}
    meta.update(meta_changes)
    save_file(tensors, str(dst), metadata={k: v for k, v in meta.items() if v is not None})
    return cfg


class _Evil:
    def __reduce__(self):
        return (print, ("unpickled code ran",))


def test_bad_checkpoints_are_refused(misc_run, tmp_path, capsys):
    result, _ = misc_run
    src = result.checkpoint
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"\x00not a checkpoint" * 10)
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    cfg = read_checkpoint(src)[0]
    wrong_shapes = tmp_path / "shapes.safetensors"
    _weights_with_metadata(src, wrong_shapes, net_config=json.dumps(
        {**cfg.to_dict(), "fpn_channels": [16, 32, 64]}))
    wrong_arch = tmp_path / "arch.safetensors"
    _weights_with_metadata(src, wrong_arch, net_config=json.dumps(
        {**cfg.to_dict(), "architecture": "vgn", "name": "vgn"}))
    unknown_key = tmp_path / "key.safetensors"
    _weights_with_metadata(src, unknown_key, net_config=json.dumps(
        {**cfg.to_dict(), "future_option": 3}))
    no_meta = tmp_path / "nometa.safetensors"
    _weights_with_metadata(src, no_meta, format=None)
    pickled = tmp_path / "evil.pt"
    torch.save({"format": FORMAT, "net_config": cfg.to_dict(), "state_dict": _Evil()}, pickled)
    for path in (garbage, truncated, wrong_shapes, wrong_arch, unknown_key, no_meta, pickled,
                 tmp_path / "missing.safetensors", tmp_path):
        with pytest.raises(CheckpointError):
            load_network(path)
    assert "unpickled code ran" not in capsys.readouterr().out
    # A plain state-dict container is accepted.
    plain = tmp_path / "plain.pt"
    torch.save({"format": FORMAT, "net_config": cfg.to_dict(),
                "state_dict": result.net.state_dict()}, plain)
    assert load_network(plain).config == cfg
    # A safetensors checkpoint under another name (a copy named .pt, no suffix) is refused:
    # its calibrated detection threshold would silently fall back to 0.9 (issue 36).
    for name in ("release_copy", "release_copy.pt"):
        renamed = tmp_path / name
        renamed.write_bytes(src.read_bytes())
        with pytest.raises(CheckpointError, match="name it \\*.safetensors"):
            load_network(renamed)


def _resume_config(data, out):
    return TrainConfig(model="miscgrasp", data=[str(data)], out=str(out), steps=8,
                       scenes_per_batch=1, augment=True, val_fraction=0.0, checkpoint_every=4,
                       log_every=1, val_every=10**6, progress=False, seed=3,
                       net={"bank_size": 64})


def test_resume_after_interruption_matches_an_uninterrupted_run(data, tmp_path):
    ref = train(_resume_config(data, tmp_path / "ref"))

    def kill_at_6(step, losses):
        if step == 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(_resume_config(data, tmp_path / "run"), step_callback=kill_at_6)
    assert latest_checkpoint(tmp_path / "run")["step"] == 4
    resumed = train(_resume_config(data, tmp_path / "run"))
    assert resumed.start_step == 4 and resumed.step == 8
    steps = [int(r["step"]) for r in _log_rows(tmp_path / "run")]
    assert steps == list(range(1, 9))
    for (k, a), b in zip(ref.net.state_dict().items(), resumed.net.state_dict().values(),
                         strict=True):
        assert torch.allclose(a, b, atol=1e-6), k
    ref_bank = torch.load(latest_checkpoint(ref.run_dir)["state"], weights_only=True)
    run_bank = torch.load(latest_checkpoint(resumed.run_dir)["state"], weights_only=True)
    assert torch.allclose(ref_bank["contrast"]["bank.bank"], run_bank["contrast"]["bank.bank"],
                          atol=1e-6)
    # A different network in the same run directory is refused.
    with pytest.raises(CheckpointError):
        train(TrainConfig(model="vgn", data=[str(data)], out=str(tmp_path / "run"), steps=9,
                          progress=False))


def test_stop_at_ends_a_schedule_early_and_resuming_finishes_it_as_one_run(data, tmp_path):
    # "Step 4 of an 8-step one-cycle" is a recipe (models/tools/make_release.sh skip): the
    # stopped run holds that step's weights, and going on reaches the uninterrupted run's.
    ref = train(_resume_config(data, tmp_path / "ref"))
    cfg = _resume_config(data, tmp_path / "run")
    stopped = train(dataclasses.replace(cfg, stop_at=4))
    assert stopped.step == 4 and latest_checkpoint(tmp_path / "run")["step"] == 4
    finished = train(cfg)
    assert finished.start_step == 4 and finished.step == 8
    for (k, a), b in zip(ref.net.state_dict().items(), finished.net.state_dict().values(),
                         strict=True):
        assert torch.allclose(a, b, atol=1e-6), k
    with pytest.raises(ValueError, match="past the schedule"):
        train(dataclasses.replace(cfg, out=str(tmp_path / "late"), stop_at=9))


def test_split_seed_keeps_the_scenes_of_a_seed_study_fixed(tmp_path, monkeypatch):
    import miscgrasp_drake.learning.train as train_module

    data = write_box_dataset(tmp_path / "data", n_scenes=8, resolution=RES)
    splits = []
    real = train_module.GraspDataset

    def recording(roots, *, split="train", **kw):
        ds = real(roots, split=split, **kw)
        if split == "val":
            splits.append(sorted(s[1] for s in ds.scenes))
        return ds

    monkeypatch.setattr(train_module, "GraspDataset", recording)

    def run(seed, **kw):
        train(TrainConfig(model="vgn", data=[str(data)], out=str(tmp_path / f"r{len(splits)}"),
                          steps=1, val_fraction=0.3, seed=seed, progress=False,
                          scenes_per_batch=1, **kw))
        return splits[-1]

    # By default the training seed also draws the split: some seed moves a scene across.
    default = [run(seed) for seed in range(4)]
    assert any(v != default[0] for v in default[1:])
    # With split_seed every training seed validates on the same scenes as seed 0 did.
    assert all(run(seed, split_seed=0) == default[0] for seed in range(1, 4))


def test_train_config_yaml_and_cli(data, tmp_path):
    (tmp_path / "bad.yaml").write_text("steps: 3\nno_such_key: 1\n")
    with pytest.raises(ValueError):
        TrainConfig.from_yaml(tmp_path / "bad.yaml")
    (tmp_path / "cfg.yaml").write_text(
        f"steps: 100\nscenes_per_batch: 1\nval_fraction: 0.5\nval_every: 1\nseed: 4\n"
        f"data: {data}\n")
    parser = argparse.ArgumentParser(prog="miscgrasp")
    register_cli(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train", "--model", "vgn", "--out", str(tmp_path / "cli"),
                              "--config", str(tmp_path / "cfg.yaml"), "--steps", "2",
                              "--no-progress"])
    cfg = config_from_args(args)
    assert cfg.steps == 2 and cfg.model == "vgn" and cfg.seed == 4 and cfg.data == [str(data)]
    assert args.func(args) == 0
    rows = _log_rows(tmp_path / "cli")
    assert any(r["val_accuracy"] for r in rows)
    assert latest_checkpoint(tmp_path / "cli")["step"] == 2


def test_checkpoint_from_before_up_kernel_loads_with_kernel_2(tmp_path):
    """A checkpoint header without ``up_kernel`` (an older NetConfig) decodes with kernel-2
    up-convs."""
    torch.manual_seed(0)
    old = build_network("miscgrasp", resolution=16, up_kernel=2, bank_size=64).eval()
    path = save_checkpoint(tmp_path / "run", old, step=1)
    meta = read_checkpoint(path)[0].to_dict()
    del meta["up_kernel"]
    legacy = tmp_path / "legacy.safetensors"
    _weights_with_metadata(path, legacy, net_config=json.dumps(meta))
    net = load_network(legacy)
    assert net.config.up_kernel == 2
    x = torch.rand(1, 1, 16, 16, 16)
    with torch.no_grad():
        assert torch.equal(net(x)["quality"], old(x)["quality"])
    with pytest.raises(ValueError, match="up_kernel"):
        build_network("miscgrasp", up_kernel=3)


@pytest.mark.parametrize("hardest", [0, 16])
def test_geometric_negatives_lower_quality_in_free_space(tmp_path, hardest):
    """Labels only on the box (as real labels sit near surfaces) leave free space
    unsupervised; band voxels beyond a gripper's reach hold no grasp, and with geometric
    negatives (all failing band queries, or the hardest 16) the network scores them far lower
    than without."""
    from scipy import ndimage

    from miscgrasp_drake.learning.detection import tsdf_band_mask

    data = write_box_dataset(tmp_path / "data", n_scenes=2, resolution=RES, negatives=0)

    def free_space_quality(run):
        grid = GraspDataset([str(data)], split="all").tsdf(0)
        q, _, _ = predict_volumes(run.net, grid)
        voxel = 0.3 / RES
        reach = np.hypot(np.hypot(0.011, 0.0425), 0.04) / voxel  # far corner of the pads
        dist = ndimage.distance_transform_edt(grid > 0.5)  # voxels to the box's inside
        far = tsdf_band_mask(grid) & (dist > reach + 1)
        assert far.sum() > 20
        return float(q[far].mean())

    plain = train(_overfit_config("vgn", data, tmp_path / "plain"))
    with_empty = train(_overfit_config("vgn", data, tmp_path / "empty",
                                       geometric_queries_per_scene=64,
                                       geometric_hardest_per_scene=hardest))
    # (The synthetic positives are palm-inside-the-box grasps that the collision check
    # flags, so the geometric loss itself does not fall here; free space is what is tested.)
    fractions = [float(r["geometric_fraction"]) for r in _log_rows(tmp_path / "empty")
                 if r["geometric_fraction"]]
    assert min(fractions) > 0.2
    q_plain, q_empty = free_space_quality(plain), free_space_quality(with_empty)
    print(f"free-space quality: {q_plain:.3f} plain, {q_empty:.3f} with geometric negatives")
    assert q_empty < 0.5 * q_plain, (q_empty, q_plain)


def test_fine_tuning_starts_from_the_given_weights(misc_run, tmp_path):
    result, data = misc_run
    tuned = train(_overfit_config("miscgrasp", data, tmp_path / "ft", steps=1, lr_initial=1e-12,
                                  lr_max=1e-11, init_weights=str(result.checkpoint)))
    grid = GraspDataset([str(data)], split="all").tsdf(0)
    q0, _, _ = predict_volumes(load_network(result.checkpoint), grid)
    q1, _, _ = predict_volumes(tuned.net, grid)
    np.testing.assert_allclose(q1, q0, atol=1e-4)
    with pytest.raises(CheckpointError, match="different network"):
        train(_overfit_config("vgn", data, tmp_path / "bad", steps=1,
                              init_weights=str(result.checkpoint)))


def test_paper_cells_network_trains_on_crops_and_detects_on_whole_volumes(data, tmp_path):
    """Random crops in training (TrainConfig.crop_size), the whole grid at test time."""
    result = train(_overfit_config("miscgrasp-paper-cells", data, tmp_path / "run", steps=6,
                                   log_every=1, crop_size=8, labels_per_scene=32,
                                   augment=True))
    rows = _log_rows(result.run_dir)
    assert len(rows) == 6 and all(np.isfinite(float(r["loss"])) for r in rows)
    net = load_network(result.run_dir)
    assert net.config.stage_strides == (1, 2, 2)
    quality, _, _ = predict_volumes(net, GraspDataset([data], split="all").tsdf(0))
    assert quality.shape == (RES, RES, RES) and np.isfinite(quality).all()


def test_crop_size_must_fit_the_network(data, tmp_path):
    with pytest.raises(ValueError, match="top stride"):
        train(_overfit_config("miscgrasp", data, tmp_path / "a", steps=1, crop_size=12))
    with pytest.raises(ValueError, match="larger than the volume"):
        train(_overfit_config("miscgrasp-paper-cells", data, tmp_path / "b", steps=1,
                              crop_size=24))


def test_a_non_finite_loss_stops_training_without_a_checkpoint(data, tmp_path, monkeypatch):
    from miscgrasp_drake.learning import train as train_module

    calls = {"n": 0}
    real = train_module.grasp_losses

    def poisoned(pred, batch, weights=None):
        out = real(pred, batch) if weights is None else real(pred, batch, weights)
        calls["n"] += 1
        if calls["n"] == 3:
            out["loss_grasp"] = out["loss_grasp"] * float("nan")
        return out

    monkeypatch.setattr(train_module, "grasp_losses", poisoned)
    with pytest.raises(train_module.TrainingDivergedError, match="step 3: the loss is not finite"):
        train(_overfit_config("vgn", data, tmp_path / "run", steps=5, checkpoint_every=2))
    # The step-2 checkpoint is the last one, and its weights are finite.
    latest = latest_checkpoint(tmp_path / "run")
    assert latest["weights"].name == "step_00000002.safetensors"
    load_network(tmp_path / "run")


def test_a_checkpoint_with_non_finite_weights_is_refused(misc_run, tmp_path):
    result, _ = misc_run
    config, train_config, step, tensors = read_checkpoint(result.run_dir)
    tensors = {k: v.clone() for k, v in tensors.items()}
    name = next(k for k, v in tensors.items() if v.is_floating_point())
    tensors[name].view(-1)[0] = float("nan")
    bad = tmp_path / "bad"
    save_checkpoint(bad, build_network(config).eval(), step=1)
    weights = latest_checkpoint(bad)["weights"]
    header = json.loads(weights.read_bytes()[8:8 + int.from_bytes(
        weights.read_bytes()[:8], "little")]).get("__metadata__", {})
    save_file(tensors, weights, metadata=header)
    with pytest.raises(CheckpointError, match="non-finite"):
        load_network(weights)


def test_a_training_warning_is_logged_once(caplog):
    from miscgrasp_drake.learning.train import _warn_once

    warned: set[str] = set()
    with caplog.at_level(logging.WARNING, logger="miscgrasp_drake.learning.train"):
        for step in (100, 105):
            _warn_once(warned, "dead quality head", "step %d: dead", step)
            _warn_once(warned, "collapsed contrast", "step %d: collapsed", step)
    assert [r.getMessage() for r in caplog.records] == ["step 100: dead", "step 100: collapsed"]


@pytest.mark.skipif(not cpu_has_native_bf16(), reason="this CPU has no native bfloat16")
def test_cpu_bf16_training_learns_and_keeps_float32_weights(data, tmp_path):
    """``cpu_bf16``: the steps under bfloat16 autocast still overfit the tiny set, and what
    is saved (weights, validation) stays float32."""
    result = train(_overfit_config("vgn", data, tmp_path / "run", cpu_bf16=True,
                                   device="cpu"))
    losses = _grasp_losses(result.run_dir)
    assert losses[-1] <= 0.5 * losses[0], losses
    net = load_network(latest_checkpoint(result.run_dir)["weights"])
    assert all(p.dtype == torch.float32 for p in net.parameters())
    import yaml

    saved = yaml.safe_load((result.run_dir / "config.yaml").read_text())
    assert saved["train_config"]["cpu_bf16"] is True


def test_cpu_bf16_is_refused_where_it_would_be_emulated(data, tmp_path, monkeypatch):
    import miscgrasp_drake.learning.train as train_module

    monkeypatch.setattr(train_module, "cpu_has_native_bf16", lambda: False)
    with pytest.raises(UserError, match="no native bfloat16"):
        train(_overfit_config("vgn", data, tmp_path / "run", cpu_bf16=True, device="cpu"))
    assert not (tmp_path / "run" / "checkpoints").exists()
