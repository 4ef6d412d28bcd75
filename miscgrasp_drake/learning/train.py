"""Training loop: configs, optimisation, validation, logging, checkpoints and resume.

``train(TrainConfig(...))`` trains one registered network on one or more dataset dirs and
writes into ``out``: ``config.yaml``, ``log.csv`` (training and validation rows),
``training.png`` (loss and metric curves) and ``checkpoints/`` (see ``checkpoint.py``).
Re-running with the same ``out`` resumes from the latest checkpoint: weights, optimizer,
scheduler, grad scaler, contrastive head and memory bank, RNG and step. Batches are drawn
from a generator seeded by ``(seed, step, rank)``, so a resumed run sees the same batches
as an uninterrupted one.

Multi-GPU: launched by ``torchrun`` (``WORLD_SIZE > 1``) the network is wrapped in
DistributedDataParallel (NCCL on CUDA, gloo on CPU); each rank draws its own scenes, the
memory bank is updated with the positives of all ranks, rank 0 validates and writes.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F
import yaml
from torch import nn
from tqdm import tqdm

from miscgrasp_drake.errors import UserError
from miscgrasp_drake.geometry import GripperSpec, Workspace
from miscgrasp_drake.learning.checkpoint import (
    CheckpointError,
    atomic_write,
    latest_checkpoint,
    load_state_checked,
    load_training_state,
    read_checkpoint,
    save_checkpoint,
)
from miscgrasp_drake.learning.config import NetConfig, to_network_input
from miscgrasp_drake.learning.contrastive import (
    COLLAPSED_SPREAD,
    ContrastiveModule,
    embedding_spread,
)
from miscgrasp_drake.learning.dataset import FuseFn, GraspDataset, collate
from miscgrasp_drake.learning.grasp_checks import closing_lattice, geometric_failure_mask
from miscgrasp_drake.learning.losses import LossWeights, grasp_losses, rotation_error_deg
from miscgrasp_drake.learning.networks import build_network, net_config
from miscgrasp_drake.machine import cpu_has_native_bf16

log = logging.getLogger(__name__)

#: Below this share of active hidden units the quality head is taken for dead.
DEAD_HEAD_FRACTION = 0.01

LOG_COLUMNS = [
    "step", "lr", "loss", "loss_grasp", "loss_quality", "loss_rotation", "loss_width",
    "loss_occupancy", "loss_contrast", "contrast_spread", "loss_geometric",
    "geometric_fraction", "quality_head_active", "val_loss",
    "val_accuracy", "val_precision",
    "val_recall", "val_rotation_error_deg", "val_width_error_vox", "val_width_error_mm",
    "elapsed_s",
]


@dataclass
class TrainConfig:
    """Training settings; YAML files hold the same keys (unknown keys raise).

    Args:
        model: registry name of the network (``networks.available_networks()``).
        data: dataset directories.
        out: run directory (logs, plots, checkpoints).
        net: overrides of the registered ``NetConfig`` fields (resolution and workspace size
            come from the data unless given here).
        steps: optimisation steps; if None, ``epochs`` passes over the training scenes.
        epochs: used when ``steps`` is None (paper: about 100).
        stop_at: end the run at this step of its ``steps``-long schedule (checkpointed
            there); a later call with a larger ``stop_at``, or none, resumes the same
            schedule. A recipe such as "step 500 of a 750-step one-cycle" runs 500 steps.
        scenes_per_batch, positives_per_scene, negatives_per_scene: batch shape (paper 4, 8, 16).
        occupancy_points: occupancy queries per scene for networks with an occupancy head.
        lr_initial, lr_max, pct_start: one-cycle schedule (paper 4e-5 → 4e-4).
        contrast_weight: weight of the contrastive loss (paper 0.5).
        geometric_queries_per_scene: band voxels per scene where the network's own grasp is
            checked by geometry (empty closing volume, or gripper in collision;
            ``learning.grasp_checks``) and, if it fails, trained as a negative (0, the
            paper's training, turns it off).
        geometric_hardest_per_scene: train only this many highest-scoring failing grasps
            of each scene (hard negatives; 0: all failing grasps of the queries).
        geometric_weight: weight of that loss (BCE toward 0, averaged over those grasps).
        val_fraction: scenes held out for validation (paper 100 of 5,100).
        val_every, val_max_scenes: validation period (steps) and size.
        checkpoint_every, keep_checkpoints: checkpoint period (steps) and how many to keep.
        keep_weights_every: the weights of every step that is a multiple of this (> 0) are
            kept past ``keep_checkpoints`` (a learning curve's points from one run).
        log_every: steps averaged per training row of ``log.csv``.
        augment: VGN's rotation/shift augmentation.
        seed: seeds the initial weights, batches and dropout, and the split unless
            ``split_seed`` is given.
        split_seed: seeds the train/val split alone (None: ``seed``), so that runs of
            several training seeds can train on the same scenes (a seed study).
        device: ``auto`` (CUDA if available), ``cpu``, ``cuda``, ``cuda:1`` ...
        amp: mixed precision on CUDA (bf16 where supported, else fp16 with loss scaling).
        cpu_bf16: bfloat16 autocast of the training steps on the CPU (weights, optimiser and
            validation stay float32). Only where the CPU computes bfloat16 natively
            (AVX512_BF16 or AMX: ``cpu_has_native_bf16``), where a MISCGrasp step costs
            ≈ 0.6 of a float32 one and a VGN step 0.9
            (``benchmarks/results/cpu_bf16_training.md``); refused elsewhere, as emulated
            bfloat16 is slower than float32. Not the bits of a float32 run, and not yet
            measured over a whole schedule (``cpu_bf16_training_curve.md``: to step 4,000 of
            6,000 held-out AP within 0.008 of float32's, the rotation head 3–6° behind).
        num_threads: torch CPU threads (None leaves torch's default).
        resume: continue from ``out``'s latest checkpoint when there is one.
        init_weights: a checkpoint of the same network whose weights start a fresh run
            (fine-tuning; optimiser and schedule start anew). Ignored when resuming.
        progress: show a tqdm progress bar.
        grad_clip: max gradient norm (None: no clipping).
        labels_per_scene: > 0 trains on every label of each scene in one pass (up to this
            many, padded), instead of the ``positives_per_scene`` / ``negatives_per_scene``
            quotas: the dense pass dominates a step, so label visits per second grow almost
            in proportion (benchmarks/results/training.md).
        channels_last: run the network in ``channels_last_3d`` memory format (oneDNN's
            fast 3-D convolutions on CPU).
        contrast_other_scenes: the memory bank's nearest neighbour of a positive comes from
            another scene (``contrastive.NNMemoryBank``); False is the paper's lookup.
        rotation_weight: factor of the rotation loss (1 in the paper; ``LossWeights``).
        crop_size: > 0 trains on a random ``crop_size``³ cube of each (augmented) volume
            that holds a labelled voxel (``GraspDataset.sample``); validation and detection
            see whole volumes. A multiple of the network's top stride; 0: whole volumes.
        augment_rotation: with ``augment``, also turn scenes by k·90° about z (VGN). Off,
            only the z shift: measured at CPU scale, the turns keep VGN's rotation head at
            the constant-predictor loss (0.11–0.14 after 300 steps even on 6 scenes, against
            0.03 with a fixed turn), since an ordinary CNN must learn to turn its quaternion
            output with its input (MODEL_CARD.md).
    """

    model: str = "miscgrasp"
    data: list[str] = field(default_factory=list)
    out: str = "runs/miscgrasp"
    net: dict[str, Any] = field(default_factory=dict)
    steps: int | None = None
    epochs: float | None = 100.0
    stop_at: int | None = None
    scenes_per_batch: int = 4
    positives_per_scene: int = 8
    negatives_per_scene: int = 16
    occupancy_points: int = 2048
    lr_initial: float = 4e-5
    lr_max: float = 4e-4
    pct_start: float = 0.3
    contrast_weight: float = 0.5
    geometric_queries_per_scene: int = 0
    geometric_hardest_per_scene: int = 0
    geometric_weight: float = 1.0
    val_fraction: float = 0.02
    val_every: int = 1000
    val_max_scenes: int = 100
    checkpoint_every: int = 1000
    keep_checkpoints: int = 3
    keep_weights_every: int = 0
    log_every: int = 10
    augment: bool = True
    seed: int = 0
    split_seed: int | None = None
    device: str = "auto"
    amp: bool = True
    cpu_bf16: bool = False
    num_threads: int | None = None
    resume: bool = True
    init_weights: str | None = None
    progress: bool = True
    grad_clip: float | None = None
    labels_per_scene: int = 0
    channels_last: bool = False
    contrast_other_scenes: bool = False
    rotation_weight: float = 1.0
    augment_rotation: bool = True
    crop_size: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown TrainConfig keys: {sorted(unknown)}")
        d = dict(d)
        if isinstance(d.get("data"), str):
            d["data"] = [s for s in d["data"].split(",") if s]
        return cls(**d)

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrainConfig:
        return cls.from_dict(yaml.safe_load(Path(path).read_text()) or {})


@dataclass
class TrainResult:
    """What ``train`` returns: where it wrote, the steps run and the trained network."""

    run_dir: Path
    step: int
    start_step: int
    checkpoint: Path | None
    last_losses: dict[str, float]
    val_metrics: dict[str, float]
    net: nn.Module | None = None


class TrainingDivergedError(UserError, RuntimeError):
    """The training loss became non-finite: the run stops before that step's update."""


class TrainModule(nn.Module):
    """Network + contrastive module, so one DDP wrapper covers both."""

    def __init__(self, net: nn.Module, contrast: ContrastiveModule | None, contrast_weight: float,
                 geometric_weight: float = 1.0, geometric_hardest: int = 0,
                 channels_last: bool = False, loss_weights: LossWeights | None = None):
        super().__init__()
        self.loss_weights = loss_weights or LossWeights()
        self.channels_last = channels_last
        self.net = net
        self.contrast = contrast
        self.contrast_weight = contrast_weight
        self.geometric_weight = geometric_weight
        self.geometric_hardest = geometric_hardest
        cfg = net.config
        self.workspace = Workspace(size=cfg.workspace_size, resolution=cfg.resolution)
        self.register_buffer("lattice", torch.from_numpy(
            closing_lattice(GripperSpec(), cfg.workspace_size / cfg.resolution)).float(),
            persistent=False)

    def _geometric_losses(self, tsdf, band_points, q_band, rot_band) -> dict[str, torch.Tensor]:
        """BCE toward 0 on the band queries whose predicted grasp fails by geometry."""
        unit = tsdf if self.net.config.input_convention == "unit" else (tsdf + 1.0) / 2.0
        with torch.no_grad():  # the orientation is the network's, not a target
            fails = geometric_failure_mask(unit, band_points, rot_band.detach(), self.lattice,
                                           self.workspace).float()
        out = {"geometric_fraction": fails.mean()}
        logits = q_band.float()
        if 0 < self.geometric_hardest < logits.shape[1]:
            # Hard negatives: the failing grasps the network scores highest are the ones
            # detection would pick; uniform band voxels are mostly far, easy free space.
            ranked = torch.where(fails > 0, logits.detach(), torch.full_like(logits, -1e9))
            idx = ranked.topk(self.geometric_hardest, dim=1).indices
            logits, fails = logits.gather(1, idx), fails.gather(1, idx)
        bce = F.binary_cross_entropy_with_logits(logits, torch.zeros_like(fails),
                                                 reduction="none")
        out["loss_geometric"] = (fails * bce).sum() / fails.sum().clamp(min=1)
        return out

    def forward(self, batch: dict[str, torch.Tensor]):
        x = to_network_input(batch["tsdf"], self.net.config.input_convention)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last_3d)
        occ = batch.get("occupancy_points")
        points = batch["points"]
        band_points = batch.get("band_points")
        if band_points is not None:  # one forward pass for labelled and band queries
            points = torch.cat([points, band_points], dim=1)
        pred = self.net.forward_at(x, points, occ)
        if band_points is not None:
            m = batch["points"].shape[1]
            q_band, rot_band = pred["quality"][:, m:], pred["rotation"][:, m:]
            pred = {**pred, "quality": pred["quality"][:, :m],
                    "rotation": pred["rotation"][:, :m], "width": pred["width"][:, :m]}
        losses = grasp_losses(pred, batch, self.loss_weights)
        active = getattr(getattr(self.net, "heads", None), "active_fraction", {})
        if "quality" in active:
            losses["quality_head_active"] = active["quality"]
        z_pos = None
        total = losses["loss_grasp"]
        if band_points is not None:
            losses.update(self._geometric_losses(batch["tsdf"], band_points, q_band, rot_band))
            total = total + self.geometric_weight * losses["loss_geometric"]
        if self.contrast is not None:
            lc, z_pos = self.contrast.loss(pred["features"], batch["points"], batch["labels"],
                                           batch["valid"], batch.get("scene"),
                                           input_size=batch["tsdf"].shape[-1])
            losses["loss_contrast"] = lc
            losses["contrast_spread"] = embedding_spread(z_pos)
            total = total + self.contrast_weight * lc
        losses["loss"] = total
        return losses, z_pos


def _device(spec: str, local_rank: int) -> torch.device:
    if spec == "auto":
        spec = "cuda" if torch.cuda.is_available() else "cpu"
    if spec == "cuda":
        spec = f"cuda:{local_rank}"
    return torch.device(spec)


def _resolve_net_config(cfg: TrainConfig, data: GraspDataset) -> NetConfig:
    overrides = dict(cfg.net)
    overrides.setdefault("resolution", data.resolution)
    overrides.setdefault("workspace_size", data.workspace.size)
    overrides.setdefault("input_convention", data.tsdf_convention)
    if overrides["resolution"] != data.resolution:
        raise ValueError(f"net resolution {overrides['resolution']} ≠ data {data.resolution}")
    if overrides["input_convention"] != data.tsdf_convention:
        raise ValueError(f"net input_convention {overrides['input_convention']} ≠ data "
                         f"tsdf_convention {data.tsdf_convention}")
    return net_config(cfg.model, **overrides)


def validate(net: nn.Module, data: GraspDataset, device: torch.device,
             max_scenes: int = 100) -> dict[str, float]:
    """Quality accuracy/precision/recall (threshold 0.5), rotation (deg) and width errors."""
    was_training = net.training
    net.eval()
    tp = fp = tn = fn = 0
    rot_err, width_err, losses = [], [], []
    with torch.no_grad():
        for i in range(min(len(data), max_scenes)):
            batch = {k: v.to(device) for k, v in data.scene_batch(i).items()}
            x = to_network_input(batch["tsdf"], net.config.input_convention)
            pred = net.forward_at(x, batch["points"])
            losses.append(float(grasp_losses(pred, batch)["loss_grasp"]))
            y = batch["labels"] > 0.5
            p = pred["quality"] > 0.0  # sigmoid > 0.5
            tp += int((p & y).sum())
            fp += int((p & ~y).sum())
            tn += int((~p & ~y).sum())
            fn += int((~p & y).sum())
            if y.any():
                rot_err.append(rotation_error_deg(pred["rotation"][y].float(),
                                                  batch["rotations"][y].float()))
                width_err.append((pred["width"][y] - batch["widths"][y]).abs().float())
    net.train(was_training)
    n = tp + fp + tn + fn
    rot = torch.cat(rot_err) if rot_err else torch.zeros(0)
    wid = torch.cat(width_err) if width_err else torch.zeros(0)
    nan = float("nan")
    return {
        "val_loss": float(np.mean(losses)) if losses else nan,
        "val_accuracy": (tp + tn) / n if n else nan,
        "val_precision": tp / (tp + fp) if tp + fp else nan,
        "val_recall": tp / (tp + fn) if tp + fn else nan,
        "val_rotation_error_deg": float(rot.mean()) if len(rot) else nan,
        "val_width_error_vox": float(wid.mean()) if len(wid) else nan,
        "val_width_error_mm": float(wid.mean()) * data.workspace.voxel_size * 1e3
        if len(wid) else nan,
    }


def _read_log(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _write_log(path: Path, rows: list[dict[str, Any]]) -> None:
    def write(p: Path) -> None:
        with open(p, "w", newline="") as f:
            w = csv.DictWriter(f, LOG_COLUMNS)
            w.writeheader()
            w.writerows(rows)

    atomic_write(path, write)


def _append_log(path: Path, row: dict[str, Any]) -> None:
    new = not path.is_file()
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, LOG_COLUMNS)
        if new:
            w.writeheader()
        w.writerow({k: row.get(k, "") for k in LOG_COLUMNS})


def plot_log(log_path: Path, png_path: Path) -> None:
    """Loss curves and validation metrics of ``log.csv`` as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _read_log(log_path)
    if not rows:
        return

    def series(key):
        pts = [(int(r["step"]), float(r[key])) for r in rows if r.get(key) not in ("", None)]
        return zip(*pts, strict=True) if pts else ((), ())

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4))
    for key in ("loss", "loss_grasp", "loss_quality", "loss_rotation", "loss_width", "loss_contrast",
                "loss_occupancy", "loss_geometric", "val_loss"):
        s, v = series(key)
        if s:
            ax0.plot(s, v, label=key, marker="o" if key == "val_loss" else None)
    ax0.set_xlabel("step")
    ax0.set_ylabel("loss")
    if ax0.lines:
        ax0.legend(fontsize=7)
    for key in ("val_accuracy", "val_precision", "val_recall"):
        s, v = series(key)
        if s:
            ax1.plot(s, v, marker="o", label=key)
    ax1.set_xlabel("step")
    ax1.set_ylim(0, 1.02)
    if ax1.lines:
        ax1.legend(fontsize=7, loc="lower left")
    ax2 = ax1.twinx()
    s, v = series("val_rotation_error_deg")
    if s:
        ax2.plot(s, v, "k--", marker="x", label="rotation error (deg)")
        ax2.set_ylabel("rotation error (deg)")
    fig.tight_layout()
    atomic_write(png_path, lambda p: fig.savefig(p, format="png", dpi=100))
    plt.close(fig)


def _warn_once(warned: set[str], key: str, message: str, *args: Any) -> None:
    """``log.warning(message, *args)`` the first time ``key`` comes; ``warned`` keeps the
    keys already warned about."""
    if key not in warned:
        warned.add(key)
        log.warning(message, *args)


def _gather_positives(z: torch.Tensor | None, dim: int, max_rows: int,
                      device: torch.device) -> torch.Tensor:
    """All ranks' positive embeddings (fixed-size all_gather with a count)."""
    z = torch.zeros(0, dim, device=device) if z is None else z.float()
    if not (dist.is_available() and dist.is_initialized()):
        return z
    buf = torch.zeros(max_rows, dim, device=device)
    buf[: len(z)] = z
    count = torch.tensor([len(z)], device=device)
    bufs = [torch.zeros_like(buf) for _ in range(dist.get_world_size())]
    counts = [torch.zeros_like(count) for _ in range(dist.get_world_size())]
    dist.all_gather(bufs, buf)
    dist.all_gather(counts, count)
    return torch.cat([b[: int(c)] for b, c in zip(bufs, counts, strict=True)])


def train(cfg: TrainConfig, *, fuse: FuseFn | None = None,
          step_callback: Callable[[int, dict[str, float]], None] | None = None) -> TrainResult:
    """Train (or resume) ``cfg.model`` on ``cfg.data`` into ``cfg.out``.

    Args:
        cfg: the training configuration.
        fuse: TSDF fusion for VGN-layout data (see ``dataset.FuseFn``).
        step_callback: called after each step with ``(step, losses)``; may raise to stop.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = _device(cfg.device, local_rank)
    if cfg.cpu_bf16 and device.type == "cpu" and not cpu_has_native_bf16():
        raise UserError("cpu_bf16: this CPU has no native bfloat16 (AVX512_BF16 or AMX); "
                        "emulated, a step would be slower than in float32")
    distributed = world > 1
    if distributed and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    is_main = rank == 0
    run_dir = Path(cfg.out)

    split_seed = cfg.seed if cfg.split_seed is None else cfg.split_seed
    train_data = GraspDataset(cfg.data, split="train", val_fraction=cfg.val_fraction,
                              seed=split_seed, resolution=cfg.net.get("resolution"), fuse=fuse)
    val_data = GraspDataset(cfg.data, split="val", val_fraction=cfg.val_fraction,
                            seed=split_seed, resolution=cfg.net.get("resolution"), fuse=fuse)
    config = _resolve_net_config(cfg, train_data)
    steps = cfg.steps
    if steps is None:
        if cfg.epochs is None:
            raise ValueError("TrainConfig needs steps or epochs")
        per_epoch = math.ceil(len(train_data) / (cfg.scenes_per_batch * world))
        steps = max(1, int(round(cfg.epochs * per_epoch)))
    if cfg.crop_size and (cfg.crop_size % config.top_stride or cfg.crop_size < 0):
        raise ValueError(f"crop_size {cfg.crop_size} is not a positive multiple of the "
                         f"network's top stride {config.top_stride}")
    if cfg.crop_size and cfg.crop_size > config.resolution:
        raise ValueError(f"crop_size {cfg.crop_size} is larger than the volume "
                         f"({config.resolution})")
    if cfg.stop_at is not None and cfg.stop_at > steps:
        raise ValueError(f"stop_at {cfg.stop_at} is past the schedule's {steps} steps")
    end = steps if cfg.stop_at is None else cfg.stop_at

    torch.manual_seed(cfg.seed)
    net = build_network(config).to(device)
    contrast = (ContrastiveModule(config, net.feature_channels, cfg.seed,
                                  other_scenes_only=cfg.contrast_other_scenes).to(device)
                if config.contrast != "none" else None)
    module = TrainModule(net, contrast, cfg.contrast_weight, cfg.geometric_weight,
                         cfg.geometric_hardest_per_scene, cfg.channels_last,
                         LossWeights(rotation=cfg.rotation_weight)).to(device)
    if cfg.channels_last:
        module = module.to(memory_format=torch.channels_last_3d)
    optimizer = torch.optim.Adam(module.parameters(), lr=cfg.lr_initial)
    scheduler = torch.optim.lr_scheduler.OneCycleLR(
        optimizer, max_lr=cfg.lr_max, total_steps=steps, pct_start=cfg.pct_start,
        div_factor=cfg.lr_max / cfg.lr_initial)
    use_amp = cfg.amp and device.type == "cuda"
    amp_dtype = (torch.bfloat16 if use_amp and torch.cuda.is_bf16_supported() else torch.float16)
    if cfg.cpu_bf16 and device.type == "cpu":
        use_amp, amp_dtype = True, torch.bfloat16
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp and amp_dtype == torch.float16)

    start_step = 0
    latest = latest_checkpoint(run_dir) if cfg.resume else None
    if latest is None and cfg.init_weights:
        init_config, _, init_step, tensors = read_checkpoint(cfg.init_weights)
        if init_config != config:
            raise CheckpointError(
                f"init_weights {cfg.init_weights} is a different network ({init_config.name}, "
                f"resolution {init_config.resolution}) from the one configured ({config.name})")
        load_state_checked(net, {k: v.float() for k, v in tensors.items()}, cfg.init_weights)
        log.info("initialised %s from %s (its step %d)", config.name, cfg.init_weights,
                 init_step)
    if latest is not None:
        saved_config, _, saved_step, tensors = read_checkpoint(latest["weights"])
        if saved_config != config:
            raise CheckpointError(
                f"{run_dir} holds a checkpoint of a different network ({saved_config.name}, "
                f"resolution {saved_config.resolution}); use another --out or resume=False")
        load_state_checked(net, tensors, str(latest["weights"]))
        if latest["state"] is None:
            raise CheckpointError(f"{latest['weights']} has no training state to resume from")
        state = load_training_state(latest["state"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        scaler.load_state_dict(state["scaler"])
        if contrast is not None:
            contrast.load_state_dict(state["contrast"])
        torch.set_rng_state(state["torch_rng"])
        if device.type == "cuda" and "cuda_rng" in state:
            torch.cuda.set_rng_state(state["cuda_rng"], device)
        start_step = saved_step
        log.info("resumed %s from step %d", run_dir, start_step)
    if is_main:
        run_dir.mkdir(parents=True, exist_ok=True)
        # The split's sizes: a run names its data by folder, and folders grow.
        cfg_text = yaml.safe_dump({"train_config": cfg.to_dict(), "net_config": config.to_dict(),
                                   "steps": steps, "train_scenes": len(train_data),
                                   "val_scenes": len(val_data)}, sort_keys=False)
        atomic_write(run_dir / "config.yaml", lambda p: p.write_text(cfg_text))
        # Rows logged after the checkpoint we resumed from are re-run: drop them.
        log_path = run_dir / "log.csv"
        rows = [r for r in _read_log(log_path) if int(r["step"]) <= start_step]
        _write_log(log_path, rows)

    ddp = (nn.parallel.DistributedDataParallel(
        module, device_ids=[device.index] if device.type == "cuda" else None,
        # GIGA's occupancy decoder idles on batches without occupancy targets.
        find_unused_parameters=config.architecture == "giga") if distributed else module)

    def training_state(step: int) -> dict[str, Any]:
        state = {"step": step, "optimizer": optimizer.state_dict(),
                 "scheduler": scheduler.state_dict(), "scaler": scaler.state_dict(),
                 "torch_rng": torch.get_rng_state()}
        if contrast is not None:
            state["contrast"] = contrast.state_dict()
        if device.type == "cuda":
            state["cuda_rng"] = torch.cuda.get_rng_state(device)
        return state

    t0 = time.time()
    acc: dict[str, list[float]] = {}
    warned: set[str] = set()
    metrics: dict[str, float] = {}
    last: dict[str, float] = {}
    ckpt_path: Path | None = latest["weights"] if latest else None
    occ_points = cfg.occupancy_points if config.architecture == "giga" else 0
    max_rows = cfg.scenes_per_batch * (cfg.labels_per_scene if cfg.labels_per_scene > 0 else
                                       cfg.positives_per_scene + cfg.negatives_per_scene)
    bar = tqdm(total=end, initial=start_step, disable=not (cfg.progress and is_main),
               desc=config.name, dynamic_ncols=True)
    module.train()
    step = start_step
    try:
        while step < end:
            rng = np.random.default_rng([cfg.seed, step, rank])
            scenes = rng.integers(len(train_data), size=cfg.scenes_per_batch)
            batch = collate([train_data.sample(
                int(i), rng, positives=cfg.positives_per_scene,
                negatives=cfg.negatives_per_scene, augment=cfg.augment,
                occupancy_points=occ_points, band_queries=cfg.geometric_queries_per_scene,
                labels=cfg.labels_per_scene, rotate=cfg.augment_rotation,
                crop=cfg.crop_size)
                for i in scenes])
            batch["scene"] = torch.from_numpy(scenes.astype(np.int64))
            batch = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
            with torch.autocast(device.type, dtype=amp_dtype, enabled=use_amp):
                losses, z_pos = ddp(batch)
            if not torch.isfinite(losses["loss"]):
                bad = ", ".join(f"{k} {float(v.detach()):.4g}" for k, v in losses.items()
                                if not torch.isfinite(v))
                raise TrainingDivergedError(
                    f"step {step + 1}: the loss is not finite ({bad}); nothing of this step "
                    f"was written (last checkpoint: {ckpt_path or 'none'}). Lower lr_max or "
                    f"check the data")
            optimizer.zero_grad(set_to_none=True)
            scaler.scale(losses["loss"]).backward()
            if cfg.grad_clip:
                scaler.unscale_(optimizer)
                nn.utils.clip_grad_norm_(module.parameters(), cfg.grad_clip)
            scaler.step(optimizer)
            scaler.update()
            lr = scheduler.get_last_lr()[0]
            scheduler.step()
            if contrast is not None:
                # The scene id rides along as one more column through the all-gather.
                z_ids = None if z_pos is None else torch.cat(
                    [z_pos.float(), contrast.last_scene.float()[:, None]], dim=1)
                gathered = _gather_positives(z_ids, config.embed_dim + 1, max_rows, device)
                contrast.update(gathered[:, :-1], gathered[:, -1].long())
            step += 1

            last = {k: float(v.detach()) for k, v in losses.items()}
            for k, v in last.items():
                acc.setdefault(k, []).append(v)
            bar.update(1)
            bar.set_postfix(loss=f"{last['loss']:.3f}", refresh=False)
            if is_main and (step % cfg.log_every == 0 or step == end):
                row = {k: f"{np.mean(v):.6g}" for k, v in acc.items()}
                _append_log(run_dir / "log.csv", {**row, "step": step, "lr": f"{lr:.6g}",
                                                  "elapsed_s": f"{time.time() - t0:.1f}"})
                active = float(row.get("quality_head_active", "nan"))
                if active < DEAD_HEAD_FRACTION and step >= 100:
                    _warn_once(warned, "dead quality head",
                               "step %d: the quality head's hidden layer is nearly dead "
                               "(%.4f of its units active on labelled voxels): the quality "
                               "output is a constant and will not recover; lower lr_max",
                               step, active)
                spread = float(row.get("contrast_spread", "nan"))
                if spread < COLLAPSED_SPREAD and step >= 100:
                    _warn_once(warned, "collapsed contrast",
                               "step %d: the contrastive embeddings have collapsed (spread "
                               "%.5f < %.3f: every positive maps to nearly one direction); "
                               "the contrast term teaches nothing — use contrast 'nnclr'",
                               step, spread, COLLAPSED_SPREAD)
                acc = {}
            if step % cfg.val_every == 0 or step == end:
                if is_main and len(val_data):
                    metrics = validate(net, val_data, device, cfg.val_max_scenes)
                    _append_log(run_dir / "log.csv",
                                {**{k: f"{v:.6g}" for k, v in metrics.items()}, "step": step,
                                 "elapsed_s": f"{time.time() - t0:.1f}"})
                    log.info("step %d: %s", step, metrics)
                if is_main:
                    plot_log(run_dir / "log.csv", run_dir / "training.png")
            if step % cfg.checkpoint_every == 0 or step == end:
                if is_main:
                    ckpt_path = save_checkpoint(run_dir, net, step=step,
                                                train_config=cfg.to_dict(),
                                                training_state=training_state(step),
                                                keep_last=cfg.keep_checkpoints,
                                                keep_every=cfg.keep_weights_every)
                if distributed:
                    dist.barrier()
            if step_callback is not None:
                step_callback(step, last)
    finally:
        bar.close()
    return TrainResult(run_dir, step, start_step, ckpt_path, last, metrics, net)
