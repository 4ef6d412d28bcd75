"""``miscgrasp train``: the command-line front of ``learning.train`` (wired in by ``cli.py``).

Example::

    miscgrasp train --model miscgrasp --data data/pile,data/packed --out runs/misc \\
        --config configs/train.yaml --steps 265000

Settings come from ``TrainConfig`` defaults, then the ``--config`` YAML, then the flags.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os

from miscgrasp_drake.errors import (
    InputValueError,
    RunLock,
    UserError,
    check_device,
    check_input_dir,
    check_input_file,
    check_output_dir,
    check_range,
    check_types,
    float_between,
    grid_resolution,
    int_at_least,
    load_config_mapping,
)
from miscgrasp_drake.learning.networks import available_networks

log = logging.getLogger(__name__)


def register_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``train`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser("train", help="train a grasp network (MISCGrasp, VGN, GIGA)",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", choices=available_networks(), help="network / ablation name")
    p.add_argument("--data", help="dataset directories, comma-separated")
    p.add_argument("--out", help="run directory (resumes when it holds a checkpoint)")
    p.add_argument("--config", help="TrainConfig YAML file")
    p.add_argument("--steps", type=int_at_least(1), help="optimisation steps (overrides --epochs)")
    p.add_argument("--stop-at", type=int_at_least(1), dest="stop_at",
                   help="end at this step of the --steps schedule (resume later to go on)")
    p.add_argument("--epochs", type=float_between(0, lo_open=True),
                   help="passes over the training scenes")
    p.add_argument("--resolution", type=grid_resolution(multiple_of=8),
                   help="grid resolution (needed for VGN raw data)")
    p.add_argument("--fuse", choices=["torch", "open3d"],
                   help="TSDF backend that fuses VGN raw data (depth images, no grid)")
    p.add_argument("--seed", type=int_at_least(0))
    p.add_argument("--split-seed", type=int_at_least(0), dest="split_seed",
                   help="seeds the train/val split alone (default: --seed)")
    p.add_argument("--device", help="auto, cpu, cuda, cuda:1 ...")
    p.add_argument("--val-every", type=int_at_least(1), dest="val_every")
    p.add_argument("--checkpoint-every", type=int_at_least(1), dest="checkpoint_every")
    p.add_argument("--num-threads", type=int_at_least(1), dest="num_threads")
    p.add_argument("--init-weights", dest="init_weights",
                   help="start a fresh run from this checkpoint's weights (fine-tuning)")
    p.add_argument("--no-resume", action="store_false", dest="resume", default=None,
                   help="start afresh even if --out holds a checkpoint")
    p.add_argument("--no-amp", action="store_false", dest="amp", default=None)
    p.add_argument("--cpu-bf16", action="store_true", dest="cpu_bf16", default=None,
                   help="bfloat16 autocast of the steps on a CPU that has it natively "
                        "(AVX512_BF16 or AMX): about 0.6 of a float32 step's time for MISCGrasp")
    p.add_argument("--channels-last", action="store_true", dest="channels_last", default=None,
                   help="channels_last_3d memory format (faster for VGN on CPU)")
    p.add_argument("--no-progress", action="store_false", dest="progress", default=None)
    p.set_defaults(func=run_train)
    return p


#: TrainConfig field → its flag (for messages)
_FLAG_OF = {"model": "--model", "out": "--out", "steps": "--steps", "epochs": "--epochs",
            "seed": "--seed", "device": "--device", "val_every": "--val-every",
            "checkpoint_every": "--checkpoint-every", "num_threads": "--num-threads",
            "init_weights": "--init-weights", "data": "--data", "stop_at": "--stop-at",
            "split_seed": "--split-seed"}


def config_from_args(args: argparse.Namespace):
    """The ``TrainConfig`` described by parsed arguments (YAML first, then flags).

    Raises:
        UserError: a value is refused; the message names its flag or ``--config`` field.
    """

    from miscgrasp_drake.learning.train import TrainConfig

    base = TrainConfig().to_dict()
    if args.config:
        loaded = load_config_mapping("--config", args.config, "TrainConfig")
        try:
            base = TrainConfig.from_dict(loaded).to_dict()
        except (TypeError, ValueError) as e:
            raise UserError(f"--config {args.config}: {e}") from e
    given = set()
    for key in ("model", "out", "steps", "stop_at", "epochs", "seed", "split_seed", "device",
                "val_every", "checkpoint_every", "num_threads", "init_weights", "resume", "amp",
                "progress", "channels_last", "cpu_bf16"):
        value = getattr(args, key, None)
        if value is not None:
            base[key] = value
            given.add(key)
    if args.steps is not None:
        base["epochs"] = None
    if args.data:
        base["data"] = [d for d in args.data.split(",") if d]
        given.add("data")
    if args.resolution is not None:
        base["net"] = {**base.get("net", {}), "resolution": args.resolution}
    if not base["data"]:
        raise UserError("--data (or data: in --config) is required")
    cfg = TrainConfig.from_dict(base)
    try:
        validate_train_config(cfg)
    except InputValueError as e:
        where = (_FLAG_OF[e.field] if e.field in given
                 else f"--config {args.config}:" if args.config else "train:")
        raise e.named(where) from e
    return cfg


def validate_train_config(cfg) -> None:
    """Refuses a ``TrainConfig`` that training could not use, before any work; messages
    name the field (``InputValueError.field``)."""
    check_types(cfg)
    if cfg.model not in available_networks():
        raise InputValueError(f"model must be one of {', '.join(available_networks())}, got "
                              f"{cfg.model!r}", field="model")
    if cfg.steps is None and cfg.epochs is None:
        raise InputValueError("give steps or epochs", field="steps")

    def rng(name, **kw):
        value = getattr(cfg, name)
        if value is not None:
            check_range(name, value, field=name, **kw)

    rng("steps", lo=1, integer=True)
    rng("stop_at", lo=1, integer=True)
    if cfg.stop_at is not None and cfg.steps is not None and cfg.stop_at > cfg.steps:
        raise InputValueError(f"stop_at ({cfg.stop_at}) is past the schedule's {cfg.steps} "
                              "steps", field="stop_at")
    rng("epochs", lo=0, lo_open=True)
    for name in ("scenes_per_batch", "val_every", "checkpoint_every", "keep_checkpoints",
                 "log_every", "num_threads"):
        rng(name, lo=1, integer=True)
    for name in ("positives_per_scene", "negatives_per_scene", "occupancy_points",
                 "geometric_queries_per_scene", "geometric_hardest_per_scene",
                 "val_max_scenes", "seed", "split_seed"):
        rng(name, lo=0, integer=True)
    for name in ("lr_initial", "lr_max", "grad_clip"):
        rng(name, lo=0, lo_open=True)
    for name in ("contrast_weight", "geometric_weight"):
        rng(name, lo=0)
    rng("pct_start", lo=0, hi=1, lo_open=True, hi_open=True)
    rng("val_fraction", lo=0, hi=1, hi_open=True)
    check_device("device", cfg.device)
    for d in cfg.data:
        try:
            check_input_dir("data", d)
        except UserError as e:
            raise InputValueError(str(e), field="data") from e
    try:
        check_output_dir("out", cfg.out)
        if cfg.init_weights:
            check_input_file("init_weights", cfg.init_weights)
    except UserError as e:
        raise InputValueError(str(e), field="init_weights" if "init_weights" in str(e)
                              else "out") from e
    if "resolution" in cfg.net:
        from miscgrasp_drake.errors import check_grid

        check_grid("net.resolution", cfg.net["resolution"], multiple_of=8, field="net")


def run_train(args: argparse.Namespace) -> int:
    from miscgrasp_drake.learning.train import train

    cfg = config_from_args(args)
    fuse = None
    if getattr(args, "fuse", None):
        from miscgrasp_drake.learning.dataset import perception_fuse

        fuse = perception_fuse(args.fuse)
    # One live run per folder (two would interleave their logs and checkpoints); under
    # torchrun only rank 0 writes, so only it holds the lock.
    main_rank = int(os.environ.get("RANK", "0")) == 0
    with RunLock(cfg.out, "--out") if main_rank else contextlib.nullcontext():
        result = train(cfg, fuse=fuse)
    log.info("finished at step %d; checkpoint %s", result.step, result.checkpoint)
    return 0
