"""``miscgrasp train``: the command-line front of ``learning.train`` (wired in by ``cli.py``).

Example::

    miscgrasp train --model miscgrasp --data data/pile,data/packed --out runs/misc \\
        --config configs/train.yaml --steps 265000

Settings come from ``TrainConfig`` defaults, then the ``--config`` YAML, then the flags.
"""

from __future__ import annotations

import argparse
import logging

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
    p.add_argument("--steps", type=int, help="optimisation steps (overrides --epochs)")
    p.add_argument("--epochs", type=float, help="passes over the training scenes")
    p.add_argument("--resolution", type=int, help="grid resolution (needed for VGN raw data)")
    p.add_argument("--fuse", choices=["torch", "open3d"],
                   help="TSDF backend that fuses VGN raw data (depth images, no grid)")
    p.add_argument("--seed", type=int)
    p.add_argument("--device", help="auto, cpu, cuda, cuda:1 ...")
    p.add_argument("--val-every", type=int, dest="val_every")
    p.add_argument("--checkpoint-every", type=int, dest="checkpoint_every")
    p.add_argument("--num-threads", type=int, dest="num_threads")
    p.add_argument("--init-weights", dest="init_weights",
                   help="start a fresh run from this checkpoint's weights (fine-tuning)")
    p.add_argument("--no-resume", action="store_false", dest="resume", default=None,
                   help="start afresh even if --out holds a checkpoint")
    p.add_argument("--no-amp", action="store_false", dest="amp", default=None)
    p.add_argument("--no-progress", action="store_false", dest="progress", default=None)
    p.set_defaults(func=run_train)
    return p


def config_from_args(args: argparse.Namespace):
    """The ``TrainConfig`` described by parsed arguments (YAML first, then flags)."""
    from miscgrasp_drake.learning.train import TrainConfig

    base = TrainConfig.from_yaml(args.config).to_dict() if args.config else TrainConfig().to_dict()
    for key in ("model", "out", "steps", "epochs", "seed", "device", "val_every",
                "checkpoint_every", "num_threads", "init_weights", "resume", "amp", "progress"):
        value = getattr(args, key, None)
        if value is not None:
            base[key] = value
    if args.steps is not None:
        base["epochs"] = None
    if args.data:
        base["data"] = [d for d in args.data.split(",") if d]
    if args.resolution is not None:
        base["net"] = {**base.get("net", {}), "resolution": args.resolution}
    if not base["data"]:
        raise SystemExit("miscgrasp train: --data (or data: in --config) is required")
    return TrainConfig.from_dict(base)


def run_train(args: argparse.Namespace) -> int:
    from miscgrasp_drake.learning.train import train

    cfg = config_from_args(args)
    fuse = None
    if getattr(args, "fuse", None):
        from miscgrasp_drake.learning.dataset import perception_fuse

        fuse = perception_fuse(args.fuse)
    result = train(cfg, fuse=fuse)
    log.info("finished at step %d; checkpoint %s", result.step, result.checkpoint)
    return 0
