"""``miscgrasp generate-data``: the command-line front of ``datagen.runner.run``.

Example (resumable: rerun the same command after an interruption)::

    miscgrasp generate-data data/train_pile --scene-type pile --scenes 5000 \\
        --object-sets procedural,vgn-pile-train --objects-root /path/to/objects

Settings come from ``DataGenConfig`` defaults, then the ``--config`` YAML, then the flags.
"""

from __future__ import annotations

import argparse
import logging

from miscgrasp_drake.datagen.config import SCALE_MODES, DataGenConfig

log = logging.getLogger(__name__)

# flag → (DataGenConfig field, type, help); the help ends with the field's default.
_FLAGS = {
    "--scene-type": ("scene_type", str, "scenes: pile, packed or single"),
    "--scenes": ("num_scenes", int, "scenes to generate"),
    "--seed": ("seed", int, "generator seed: scene i is seeded by seeds.derive_seed(seed, i)"),
    "--resolution": ("resolution", int, "voxels per side of the stored TSDF"),
    "--highres-resolution": ("highres_resolution", int,
                             "voxels per side of the TSDF that surface points and label "
                             "geometry are taken from (not stored)"),
    "--truncation-voxels": ("truncation_voxels", float,
                            "TSDF truncation, in voxels of the stored grid"),
    "--scale-mode": ("scale_mode", str,
                     "object scaling: " + ", ".join(SCALE_MODES)),
    "--grasp-points": ("grasp_points", int, "surface points sampled per scene (VGN: 120)"),
    "--positives": ("positives", int, "successful grasps kept per scene"),
    "--negatives": ("negatives", int, "failed grasps kept per scene"),
    "--occupancy-points": ("occupancy_points", int,
                           "GIGA occupancy samples per scene, uniform in the workspace"),
    "--workers": ("workers", int, "parallel worker processes"),
    "--worker-scenes": ("worker_scenes", int,
                        "scenes a worker runs before a fresh process replaces it (0: never)"),
    "--ray-address": ("ray_address", str,
                      "run on Ray: 'local' starts one here, else a cluster address"),
    "--objects-root": ("objects_root", str, "root of the object sets"),
    "--tsdf-backend": ("tsdf_backend", str, "TSDF fusion: open3d or torch"),
    "--antipodal-grasps": ("antipodal_grasps", int,
                           "antipodal grasp proposals per scene beside VGN's surface points"),
}
#: What an unset field means, where its default is None.
_NONE_MEANS = {"ray_address": "no Ray, local processes", "objects_root": "$MISCGRASP_OBJECTS_ROOT"}


def register_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``generate-data`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser("generate-data", help="generate grasp training data (resumable)",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    defaults = DataGenConfig()
    p.add_argument("out", help="dataset directory (resumes when it holds this config's data)")
    p.add_argument("--config", help="DataGenConfig YAML file (default: none, the defaults "
                                    "below)")
    p.add_argument("--object-sets", help="comma-separated set names or folders (default: "
                                         f"{','.join(defaults.object_sets)})")
    for flag, (dest, typ, help_) in _FLAGS.items():
        value = getattr(defaults, dest)
        shown = _NONE_MEANS.get(dest, value) if value is None else value
        p.add_argument(flag, dest=dest, type=typ, help=f"{help_} (default: {shown})")
    p.add_argument("--no-prune", dest="prune", action="store_false", default=None,
                   help="run every candidate through physics (no TSDF pre-pruning)")
    p.add_argument("--no-depth", dest="save_depth", action="store_false", default=None,
                   help="do not store the depth images")
    p.add_argument("--keep-all", dest="keep_all", action="store_true", default=None,
                   help="keep every labelled candidate (no quotas, no early stop)")
    p.add_argument("--no-progress", dest="progress", action="store_false", default=None,
                   help="no progress bar")
    p.set_defaults(func=run_generate)
    return p


def config_from_args(args: argparse.Namespace):
    """The ``DataGenConfig`` described by parsed arguments (YAML first, then flags).

    Raises:
        UserError: a value is refused; the message names its flag, or the ``--config`` file
            and its field.
    """
    from miscgrasp_drake.errors import InputValueError, load_config_mapping

    base = DataGenConfig().to_dict()
    from_file: set[str] = set()
    if args.config:
        loaded = load_config_mapping("--config", args.config, "DataGenConfig")
        base.update(loaded)
        from_file = set(loaded)
    given = {}
    for dest in [d for d, _, _ in _FLAGS.values()] + ["prune", "save_depth", "progress",
                                                   "keep_all"]:
        value = getattr(args, dest, None)
        if value is not None:
            base[dest] = value
            given[dest] = _FLAG_OF.get(dest, dest)
    if args.object_sets is not None:
        base["object_sets"] = [s for s in args.object_sets.split(",") if s]
        given["object_sets"] = "--object-sets"
    try:
        return DataGenConfig.from_dict(base)
    except InputValueError as e:
        field = (e.field or "").split(".")[0].split("[")[0]
        if field in given:
            raise e.named(given[field]) from e
        if args.config and (field in from_file or not field):
            raise e.named(f"--config {args.config}:") from e
        raise


#: DataGenConfig field → its flag
_FLAG_OF = {dest: flag for flag, (dest, _, _) in _FLAGS.items()}


def run_generate(args: argparse.Namespace) -> int:
    from miscgrasp_drake.datagen.runner import check_object_sets, run
    from miscgrasp_drake.errors import InputValueError, check_output_dir

    config = config_from_args(args)
    check_output_dir("OUT", args.out)
    try:
        check_object_sets(config)
    except InputValueError as e:
        where = "--object-sets" if args.object_sets is not None else f"--config {args.config}"
        raise InputValueError(f"{where}: {str(e).removeprefix('object_sets: ')}",
                              field=e.field) from e
    from miscgrasp_drake.errors import RunLock

    with RunLock(args.out, "OUT"):  # one generator per folder
        summary = run(config, args.out)
    log.info("done: %s", summary.text())
    return 0
