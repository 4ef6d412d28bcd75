"""``miscgrasp dataset``: the compact form of generated datasets (``datagen.compact``).

    miscgrasp dataset export data/ap_pile datasets/ap_pile      # scenes + labels, ~5 KB/scene
    miscgrasp dataset rebuild datasets/ap_pile data/ap_pile_rebuilt   # volumes for training
    miscgrasp dataset merge datasets/ap_pile shard_a shard_b    # shards of one config
    miscgrasp dataset head data/ap_pile data/ap_pile_150 --scenes 150   # a nested subset
    miscgrasp dataset drop data/ap_pile data/ap_pile_touch --outcome collision_approach
                                            # without the negatives of one trial outcome
    miscgrasp dataset relabel data/ap_pile data/benchmark_rule/ap_pile --workers 2
                                            # those negatives replayed under the benchmark's rule
"""

from __future__ import annotations

import argparse
import logging

from miscgrasp_drake.datagen.observation import OBSERVATIONS
from miscgrasp_drake.dataset_format import OUTCOME_CODES
from miscgrasp_drake.errors import grid_resolution, int_at_least

log = logging.getLogger(__name__)


def _export(args) -> int:
    from miscgrasp_drake.datagen.compact import export_compact

    counts = export_compact(args.dataset, args.out)
    print(f"wrote {args.out}: {counts}")
    return 0


def _rebuild(args) -> int:
    from miscgrasp_drake.datagen.compact import rebuild

    result = rebuild(args.compact, args.out, objects_root=args.objects_root,
                     progress=not args.no_progress, workers=args.workers,
                     worker_scenes=args.worker_scenes, resolution=args.resolution,
                     scenes=args.scenes, observation=args.observation)
    print(f"rebuilt {args.out}: {result}")
    return 0


def _merge(args) -> int:
    from miscgrasp_drake.datagen.compact import merge

    counts = merge(args.shards, args.out)
    print(f"merged {len(args.shards)} shards into {args.out}: {counts}")
    return 0


def _head(args) -> int:
    from miscgrasp_drake.dataset_format import write_head_view

    n = write_head_view(args.dataset, args.out, args.scenes, exact=args.exact)
    print(f"wrote {args.out}: the first {n} scenes of {args.dataset} (linked, not copied)")
    return 0


def _drop(args) -> int:
    from miscgrasp_drake.dataset_format import write_outcome_view

    kept, dropped = write_outcome_view(args.dataset, args.out, args.outcome)
    print(f"wrote {args.out}: {args.dataset} without its {dropped} negatives "
          f"({', '.join(args.outcome)}), {kept} labels kept (linked, not copied)")
    return 0


def _relabel(args) -> int:
    from miscgrasp_drake.datagen.relabel import relabel

    r = relabel(args.dataset, args.out, outcomes=args.outcome or ["collision_approach"],
                objects_root=args.objects_root, workers=args.workers,
                worker_scenes=args.worker_scenes, scenes=args.scenes,
                progress=not args.no_progress)
    done = f"{r['replayed_scenes']} scenes replayed, {r['skipped_existing']} done before"
    if r["view"]:
        print(f"wrote {args.out}: {args.dataset} with {r['rows']} negatives of "
              f"{r['scenes']} scenes replayed under the benchmark's rule, {r['now_positive']} "
              f"now positives, {r['diverged']} kept as the replay diverged ({done})")
    else:
        print(f"{args.out}: {done}, {r['remaining']} of {r['scenes']} scenes to go (rerun to "
              f"continue; the view is written when all are done)")
    return 0


def _view_parser(sub, name: str, help_text: str) -> argparse.ArgumentParser:
    """A subcommand that writes a linked view of a generated dataset into a folder."""
    p = sub.add_parser(name, help=help_text)
    p.add_argument("dataset", help="a generated dataset (grasps.csv, scenes/)")
    p.add_argument("out", help="folder of the view (links into the dataset)")
    return p


def register_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("dataset", help="compact datasets: export, rebuild, merge; views: head, drop, relabel",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="dataset_command", required=True,
                           metavar="{export,rebuild,merge,head,drop,relabel}", help="what to do")
    e = sub.add_parser("export", help="write the compact form of a generated dataset")
    e.add_argument("dataset", help="a generated dataset (grasps.csv + scenes/)")
    e.add_argument("out", help="folder of its compact form")
    e.set_defaults(func=_export)
    r = sub.add_parser("rebuild", help="render and fuse a compact dataset's volumes again")
    r.add_argument("compact", help="a compact dataset (e.g. datasets/ap_pile)")
    r.add_argument("out", help="folder of the rebuilt dataset (grasps.csv + scenes/)")
    r.add_argument("--objects-root", dest="objects_root",
                   help="root of the object sets (default: $MISCGRASP_OBJECTS_ROOT)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--workers", type=int_at_least(1), default=1,
                   help="processes rendering in parallel (one a core)")
    r.add_argument("--worker-scenes", dest="worker_scenes", type=int_at_least(0),
                   help="scenes a worker runs before a fresh process replaces it (0: never; "
                        "default as generate-data's: pydrake keeps each scene's world in "
                        "memory, ≈ 5 MB a scene)")
    r.add_argument("--resolution", type=grid_resolution(multiple_of=8), default=None,
                   help="voxels per side of the rebuilt volumes (default: the generator's; "
                        "80 gives the paper's 5 mm voxels, same truncation in metres)")
    r.add_argument("--scenes", type=int_at_least(1), default=None,
                   help="rebuild only the first N scenes (default: all)")
    r.add_argument("--observation", choices=OBSERVATIONS, default=None,
                   help="views the volumes are fused from (default: the generator's; giga: "
                        "GIGA's one side view with dex depth noise, the labels unchanged)")
    r.set_defaults(func=_rebuild)
    m = sub.add_parser("merge", help="join compact shards of one config")
    m.add_argument("out", help="folder of the merged compact dataset")
    m.add_argument("shards", nargs="+", help="compact shards of one data-generation config")
    m.set_defaults(func=_merge)
    h = _view_parser(sub, "head", "a view of a generated dataset's first N scenes")
    h.add_argument("--scenes", type=int_at_least(1), required=True,
                   help="scenes in the view, the first N")
    h.add_argument("--exact", action="store_true",
                   help="fail if the dataset has fewer scenes than --scenes")
    h.set_defaults(func=_head)
    d = _view_parser(sub, "drop", "a view of a generated dataset without the negatives of "
                                  "given trial outcomes")
    d.add_argument("--outcome", action="append", required=True, choices=sorted(OUTCOME_CODES),
                   help="a trial outcome whose negatives the view leaves out (repeatable)")
    d.set_defaults(func=_drop)
    rl = _view_parser(sub, "relabel", "a view of a generated dataset whose trialled negatives "
                                      "of given outcomes are replayed under the benchmark's rule")
    rl.add_argument("--outcome", action="append", default=None,
                   choices=sorted(set(OUTCOME_CODES) - {"pruned", "success"}),
                   help="a trial outcome whose negatives are replayed (repeatable; default "
                        "collision_approach)")
    rl.add_argument("--objects-root", dest="objects_root",
                   help="root of the object sets (default: $MISCGRASP_OBJECTS_ROOT)")
    rl.add_argument("--workers", type=int_at_least(1), default=1,
                   help="processes replaying in parallel (one a core)")
    rl.add_argument("--worker-scenes", dest="worker_scenes", type=int_at_least(0),
                   help="scenes a worker replays before a fresh process replaces it (0: never; "
                        "default as generate-data's)")
    rl.add_argument("--scenes", type=int_at_least(1), default=None,
                   help="replay at most N scenes not done yet, then stop (default: all)")
    rl.add_argument("--no-progress", action="store_true", help="no progress bar")
    rl.set_defaults(func=_relabel)
    return p
