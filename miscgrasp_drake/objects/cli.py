"""``miscgrasp objects import | list``: thin wrappers over :mod:`.registry`."""

from __future__ import annotations

import argparse
import csv
import logging
import sys
import time
from pathlib import Path

from miscgrasp_drake.errors import int_at_least

from .procedural import SHAPES
from .registry import ENV_ROOT, PROCEDURAL, list_object_sets, load_object_set

log = logging.getLogger(__name__)


def register_cli(subparsers) -> None:
    """Add ``objects import`` and ``objects list`` to an argparse subparsers object."""
    p = subparsers.add_parser("objects", help="import and list object sets")
    sub = p.add_subparsers(dest="objects_command", required=True, metavar="{import,list}",
                           help="import: import (and cache) a set; list: the known sets")

    imp = sub.add_parser("import", help="import (and cache) an object set or folder")
    imp.add_argument("target", metavar="PATH|SET", help="set name or folder")
    imp.add_argument("--root", type=Path, default=None, help=f"data root (default ${ENV_ROOT})")
    imp.add_argument("--cache-dir", type=Path, default=None, help="import cache directory")
    imp.add_argument("--report", type=Path, default=None, help="write a CSV report here")
    imp.add_argument("--units", choices=("auto", "m", "mm"), default=None,
                     help="units of a folder's meshes (default auto: metres up to 5 units, "
                          "millimetres up to 1000, larger refused)")
    imp.add_argument("--accept-repairs", action="store_true", dest="accept_repairs",
                     help="drop vertices with NaN/inf coordinates (and their faces) instead "
                          "of refusing the mesh; the report names what was dropped")
    imp.add_argument("--max-vertices", type=int_at_least(1), dest="max_vertices", default=None,
                     help="refuse meshes of more vertices, before parsing them (default: "
                          "$MISCGRASP_MAX_VERTICES or 200000)")
    imp.add_argument("--no-progress", action="store_false", dest="progress",
                     help="no progress bar")
    imp.set_defaults(func=_cmd_import)

    ls = sub.add_parser("list", help="list the known object sets")
    ls.add_argument("--root", type=Path, default=None, help=f"data root (default ${ENV_ROOT})")
    ls.set_defaults(func=_cmd_list)


def _cmd_import(args: argparse.Namespace) -> int:
    objects = load_object_set(args.target, root=args.root, cache_dir=args.cache_dir,
                              units=args.units)
    t = time.perf_counter()
    assets, rejected = objects.import_all(progress=args.progress, accept_repairs=args.accept_repairs,
                                          max_vertices=args.max_vertices)
    dt = time.perf_counter() - t
    sys.stdout.write(
        f"{objects.name}: {len(assets)} imported, {len(rejected)} rejected in {dt:.1f} s\n"
    )
    for path, reason in rejected:
        sys.stdout.write(f"  rejected {path}: {reason}\n")
    for a in assets:
        for repair in a.repairs:
            sys.stdout.write(f"  repaired {a.source_path}: {repair}\n")
    if args.report:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        with args.report.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["name", "status", "mass_kg", "pieces", "mass_source", "file_or_reason"])
            for a in assets:
                w.writerow(
                    [a.name, "repaired" if a.repairs else "ok", f"{a.mass:.4g}",
                     len(a.collision_pieces), a.mass_source,
                     f"{a.source_path}: {'; '.join(a.repairs)}" if a.repairs else a.source_path]
                )  # fmt: skip
            for path, reason in rejected:
                w.writerow([Path(path).stem, "rejected", "", "", "", f"{path}: {reason}"])
    return 0 if not rejected else 1


def _cmd_list(args: argparse.Namespace) -> int:
    for name in list_object_sets():
        if name == PROCEDURAL:  # counting must not generate the set into the cache
            sys.stdout.write(f"{name:22s} {len(SHAPES)}\n")
            continue
        try:
            n = str(len(load_object_set(name, root=args.root)))
        except Exception as e:  # report, don't fail, when the data root is missing
            n = f"unavailable ({e})"
        sys.stdout.write(f"{name:22s} {n}\n")
    return 0
