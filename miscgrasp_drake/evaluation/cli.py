"""``miscgrasp evaluate | egad-classes | benchmark-tables | threshold-sweep``: the
clutter-removal benchmark, its EGAD classes, tables and detection thresholds.

Examples::

    miscgrasp evaluate --experiment pile-pile --checkpoint runs/misc --name miscgrasp
    miscgrasp evaluate --experiment pile-pile --protocol giga --checkpoint runs/misc
    miscgrasp evaluate --experiment pile-pile --planner oracle --oracle-trials 100
    miscgrasp evaluate --scene packed --objects vgn-packed-test --count 5 --planner top-down
    miscgrasp egad-classes --points 3 --workers 2        # writes benchmarks/results/egad_classes.*
    miscgrasp benchmark-tables --runs out/benchmark      # Markdown, CSV and PNG tables
    miscgrasp threshold-sweep out/benchmark/pile-pile/misc-low   # SR/DR at every threshold
    miscgrasp threshold-sweep out/tune/*/misc-low --choose --derive-into out/benchmark

Runs go to ``OUT/<experiment>/<name>/`` and resume when that folder holds completed rounds.
Protocols: ``paper`` (10 objects, six noise-free views; the default) and ``giga`` (5 objects,
GIGA's single side view with its dex depth noise; Pile-Pile and Packed-Packed only, run
folders ``pile-pile-giga`` / ``packed-packed-giga``). ``--planner oracle`` is the physics
look-ahead ceiling (``evaluation.oracle``).
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING

from miscgrasp_drake.errors import (
    UserError,
    check_device,
    check_input_dir,
    float_between,
    grid_resolution,
    int_at_least,
)
from miscgrasp_drake.learning.runtimes import RUNTIMES
from miscgrasp_drake.seeds import TEST_SEED, VALIDATION_SEED

if TYPE_CHECKING:
    from miscgrasp_drake.grasp_protocol import GraspProtocol

logger = logging.getLogger(__name__)

#: ``benchmarks/results`` of the current directory (``tables.DEFAULT_OUT``; not imported:
#: it pulls in Drake), not of the package, which installed lives in site-packages.
DEFAULT_OUT = Path("benchmarks") / "results"
_EXPERIMENTS = ("egad-single", "pile-pile", "packed-packed", "egad-adv-pile")
#: The validation experiments of the seed discipline: the paper's multi-object experiments on
#: the training objects (``experiments.validation_experiment``), where every choice is made.
_VALIDATION_EXPERIMENTS = ("pile-pile-val", "packed-packed-val")
#: ``experiments.EVALUATION_PROTOCOLS`` (not imported: it pulls in Drake).
_EVALUATION_PROTOCOLS = ("paper", "giga")


def _planner(args, trial: GraspProtocol):
    """The run's planner; a network's detection checks from the pre-grasp of ``trial``, the
    grasp protocol of the experiment being run (``ExperimentConfig.trial``), as the arm's
    checks do from the scenario's."""
    from miscgrasp_drake.planning import TopDownPlanner, network_planner

    if args.checkpoint and args.planner:
        raise UserError("give --checkpoint PATH or --planner, not both")
    if args.planner == "oracle":
        from miscgrasp_drake.evaluation.oracle import OracleConfig, OraclePlanner

        if args.oracle_trials < 1:
            raise UserError(f"--oracle-trials must be ≥ 1, got {args.oracle_trials}")
        config = OracleConfig(max_trials=args.oracle_trials, select=args.oracle_select,
                              views=args.oracle_views)
        return OraclePlanner(config, name=args.name or "oracle")
    if args.checkpoint:
        check_device("--device", args.device)
        return network_planner(args.checkpoint, args.device, name=args.name,
                               truncation_voxels=args.truncation_voxels,
                               threshold=args.threshold, detection=detection_options(args),
                               protocol=trial, runtime=args.runtime)
    if args.planner == "top-down":
        return TopDownPlanner(resolution=args.resolution)
    raise UserError("give --checkpoint PATH or --planner top-down|oracle")


def detection_preset(args) -> str:
    """``--detection``, or the preset the checkpoint was released for: ``checked`` when its
    header holds a checked-detection threshold (chosen on validation rounds), else ``paper``."""
    if args.detection is not None:
        return args.detection
    if getattr(args, "checkpoint", None):
        from miscgrasp_drake.learning.checkpoint import detection_calibration

        if detection_calibration(args.checkpoint, checks=True) is not None:
            return "checked"
    return "paper"


def detection_options(args):
    """``DetectionOptions`` of the ``--detection`` preset with the flags switched on."""
    from miscgrasp_drake.learning.detection import DetectionOptions

    base = (DetectionOptions.checked() if detection_preset(args) == "checked"
            else DetectionOptions())
    changes = {name: True for name in ("geometric_check", "refine_yaw", "deepen", "table_lift",
                                       "body_check") if getattr(args, name)}
    if args.yaw_select != "nearest":
        changes.update(refine_yaw=True, yaw_select=args.yaw_select)
    for name in ("table_clearance", "turns", "band_dilation", "max_grasps"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    try:
        return base.replace(**changes)
    except ValueError as e:
        raise UserError(f"--{str(e).split()[0].removeprefix('detection.').replace('_', '-')}: "
                        f"{e}") from None


def _experiment(args):
    from miscgrasp_drake.evaluation.experiments import (
        EVALUATION_PROTOCOLS,
        custom_experiment,
        protocol_experiment,
        validation_experiment,
    )

    if args.scene:
        if not args.objects:
            raise UserError("--scene needs --objects SET|PATH")
        exp = custom_experiment(args.scene, args.objects, count=args.count, scale=args.scale,
                                rounds=args.rounds or 100,
                                max_consecutive_failures=args.max_failures)
        if args.protocol != "paper":  # the protocol's cameras and noise, the custom scenes
            p = EVALUATION_PROTOCOLS[args.protocol]
            exp = exp.replace(name=exp.name + p.suffix, rig=p.rig, intrinsics=p.intrinsics,
                              depth_noise=p.depth_noise, protocol=p.name)
    elif (args.experiment or "").endswith("-val"):
        exp = validation_experiment(args.experiment.removesuffix("-val"), args.protocol)
        if args.max_failures:
            exp = exp.replace(max_consecutive_failures=args.max_failures)
    else:
        try:
            exp = protocol_experiment(args.experiment or "pile-pile", args.protocol)
        except KeyError as e:
            raise UserError(f"{e.args[0]}") from None
        if args.max_failures:
            exp = exp.replace(max_consecutive_failures=args.max_failures)
    if args.approach_contact == "fail":
        exp = exp.replace(trial=dc.replace(exp.trial, allow_approach_contact=False))
    if args.rescan:
        exp = exp.replace(rescan=True)
    return exp


def _evaluate(args) -> int:
    from miscgrasp_drake.evaluation.clutter_removal import run_experiment
    from miscgrasp_drake.evaluation.metrics import summarize
    from miscgrasp_drake.planning import planner_name

    args.seed = run_seed(args)
    exp = _experiment(args)
    planner = _planner(args, exp.trial)
    out = Path(args.out) / exp.name / (args.name or planner_name(planner))
    print(run_description(args, planner, exp, out), flush=True)
    from miscgrasp_drake.errors import RunLock

    with RunLock(out, "--out"):  # one writer per run folder
        logs = run_experiment(planner, exp, out, seed=args.seed, rounds=args.rounds,
                              workers=args.workers, backend=args.backend,
                              objects_root=args.objects_root, tsdf_backend=args.tsdf_backend,
                              progress=args.progress)
    m = summarize(logs)
    print(f"{exp.name} / {planner_name(planner)}: {m.rounds} rounds, {m.grasps} grasps, "
          f"SR {m.sr_interval.format()} %, DR {m.dr_interval.format()} % (95 % bootstrap "
          f"over rounds), first-grasp SR {m.first_grasp_sr:.1f} %, planning "
          f"{1000 * m.planning_time_mean:.0f} ms/grasp, {m.round_time_mean:.1f} s/round, "
          f"ended with no grasp {m.no_grasp_share:.0f} % → {out}")
    return 0


def run_seed(args) -> int:
    """``--seed``, else the seed discipline's: the validation seed for the ``-val``
    experiments, the test seed for everything else."""
    if args.seed is not None:
        return args.seed
    return VALIDATION_SEED if (args.experiment or "").endswith("-val") else TEST_SEED


def run_description(args, planner, exp, out) -> str:
    """The run's configuration in one line (its first output)."""
    from miscgrasp_drake.planning import planner_name

    parts = [f"{exp.name}: {planner_name(planner)}"]
    config = getattr(planner, "config", None)
    if args.checkpoint and config is not None:
        parts.append(f"detection {detection_preset(args)} at threshold {config.threshold:g}")
        if config.runtime != "torch":
            parts.append(f"runtime {config.runtime}")
    rounds = exp.rounds if args.rounds is None else args.rounds
    contact = "closes" if exp.trial.allow_approach_contact else "fails"
    parts += [f"protocol {exp.protocol} (a touched approach {contact}"
              + (", a rescan before a round ends with no grasp)" if exp.rescan else ")"),
              f"seed {args.seed}" + (" (test)" if args.seed == TEST_SEED else
                                     " (validation)" if args.seed == VALIDATION_SEED else ""),
              f"{rounds} rounds",
              f"{args.workers} worker" + ("s" if args.workers != 1 else ""), f"→ {out}"]
    return "evaluate " + ", ".join(parts)


def _egad_classes(args) -> int:
    from miscgrasp_drake.evaluation.egad_classes import EgadClassConfig, run_egad_classes

    config = EgadClassConfig(points_per_object=args.points, resolution=args.resolution,
                             seed=args.seed, workers=args.workers)
    rows = run_egad_classes(config, args.out, work_dir=args.work_dir,
                            objects_root=args.objects_root, limit=args.limit,
                            progress=args.progress)
    print(f"wrote {Path(args.out) / 'egad_classes.md'} ({len(rows)} objects)")
    return 0


def _tables(args) -> int:
    from miscgrasp_drake.evaluation.tables import write_tables

    check_input_dir("--runs", args.runs)
    if not any(Path(args.runs).glob("*/*/run.json")) and \
            not any(Path(args.runs).glob("*/*/totals.json")):
        raise UserError(f"--runs {args.runs}: no `evaluate` runs in it (EXPERIMENT/NAME/run.json, "
                        f"or a run's totals.json)")
    pairs = [tuple(x.split(":", 1)) for x in args.pairs.split(",") if ":" in x]
    for p in write_tables(args.runs, args.out, classes_csv=args.classes, pairs=pairs):
        print(f"wrote {p}")
    return 0


def _threshold_sweep(args) -> int:
    from miscgrasp_drake.evaluation.threshold_sweep import (
        SWEEP_GRID,
        choose_from_runs,
        derive_run,
        run_threshold,
        sweep_rows,
    )

    for d in args.runs:
        check_input_dir("RUN", d)
    grid = SWEEP_GRID
    if args.thresholds:
        try:
            grid = tuple(float(t) for t in args.thresholds.split(","))
        except ValueError:
            raise UserError(f"--thresholds: a comma-separated list of numbers, got "
                            f"{args.thresholds!r}") from None
    for d in args.runs:
        print(f"\n{d} (ran at threshold {run_threshold(d):g})\n")
        print("| threshold | rounds | grasps | SR | DR | no-grasp ends % |")
        print("|---|---|---|---|---|---|")
        for r in sweep_rows(d, grid):
            print(f"| {r['threshold']:.2f} | {r['rounds']} | {r['grasps']} | {r['SR']:.1f} "
                  f"[{r['SR low']:.1f}, {r['SR high']:.1f}] | {r['DR']:.1f} "
                  f"[{r['DR low']:.1f}, {r['DR high']:.1f}] | {r['no-grasp ends %']:.1f} |")
    threshold = args.derive
    if args.choose:
        choice = choose_from_runs(args.runs)
        print(f"\nchosen threshold {choice['threshold']:.2f} ({choice['rule']}):")
        for b in choice["bins"]:
            print(f"  [{b['from']:.2f}, {b['to']:.2f}): {b['grasps']} grasps, "
                  f"{b['success %']:.0f} % succeeded")
        threshold = choice["threshold"] if threshold is None else threshold
    if args.derive_into:
        if threshold is None:
            raise UserError("--derive-into needs --derive T or --choose")
        for d in args.runs:
            src = Path(d)
            name = args.name or f"{src.name.removesuffix('-low')}@{threshold:.2f}"
            out = derive_run(src, threshold, Path(args.derive_into) / src.parent.name / name,
                             name=name)
            print(f"wrote {out}")
    return 0


def register_cli(subparsers: argparse._SubParsersAction) -> None:
    """Add ``evaluate``, ``egad-classes`` and ``benchmark-tables`` to ``subparsers``."""
    p = subparsers.add_parser("evaluate", help="clutter-removal benchmark of a planner",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--experiment", choices=_EXPERIMENTS + _VALIDATION_EXPERIMENTS,
                   help="a paper experiment, or its validation twin on the training objects "
                        "(pile-pile-val, packed-packed-val: where choices are made)")
    p.add_argument("--scene", choices=("single", "pile", "packed"), help="custom experiment")
    p.add_argument("--objects", help="custom: object set name or folder")
    p.add_argument("--count", type=int_at_least(1), default=5, help="custom: objects per scene")
    p.add_argument("--scale", default="fixed",
                   choices=("fixed", "paper", "vgn-pile", "vgn-packed"), help="custom: scaling")
    p.add_argument("--max-failures", type=int_at_least(1), dest="max_failures",
                   help="consecutive failures that end a round (default 1 single, 2 else)")
    p.add_argument("--checkpoint", help="checkpoint file or training run folder")
    p.add_argument("--protocol", choices=_EVALUATION_PROTOCOLS, default="paper",
                   help="evaluation protocol: paper (10 objects, six views, no noise) or giga "
                        "(5 objects, one side view, dex noise; pile-pile and packed-packed)")
    p.add_argument("--approach-contact", choices=("allow", "fail"), default="allow",
                   dest="approach_contact",
                   help="an approach stopped by contact: close there and judge the lift (VGN's "
                        "clutter-removal benchmark, as the paper ran it), or fail the grasp "
                        "(the stricter rule of data generation) (default: %(default)s)")
    p.add_argument("--rescan", action="store_true",
                   help="when detection finds nothing, observe again from the rig turned by "
                        "half its camera spacing (both rigs' views fused) and detect once more "
                        "before the round ends (not the paper's protocol; such a run cannot "
                        "be read at other thresholds) (default: off)")
    p.add_argument("--planner", choices=("top-down", "oracle"),
                   help="instead of a checkpoint: the top-down heuristic, or the oracle "
                        "(data generation's candidates tried with physics look-ahead)")
    p.add_argument("--oracle-trials", type=int_at_least(1), default=100, dest="oracle_trials",
                   help="oracle: look-ahead trials per grasp (K)")
    p.add_argument("--oracle-select", choices=("first", "least-disturbance"),
                   default="first", dest="oracle_select",
                   help="oracle: first success, or the success of K that moves the others "
                        "least")
    p.add_argument("--oracle-views", choices=("clean", "protocol"), default="clean",
                   dest="oracle_views",
                   help="oracle: sample from six noise-free views (the scenes' ceiling) or "
                        "from the protocol's own cameras and noise")
    p.add_argument("--resolution", type=grid_resolution(multiple_of=8), default=40,
                   help="TSDF resolution (heuristic), a multiple of 8 as for train")
    p.add_argument("--truncation-voxels", type=float_between(0, lo_open=True),
                   dest="truncation_voxels",
                   help="TSDF truncation (default: the checkpoint's, else 4)")
    p.add_argument("--threshold", type=float_between(0, 1), default=None,
                   help="detection quality threshold (default: the one the checkpoint was "
                        "calibrated at for this detection, the checked one with checks, else "
                        "the paper's 0.9)")
    p.add_argument("--band-dilation", type=int_at_least(0), dest="band_dilation",
                   help="valid-band dilation in voxels (default: up to one finger depth from "
                        "the surface; VGN's rule at 40³ is 2)")
    p.add_argument("--detection", choices=("paper", "checked"), default=None,
                   help="detection preset: the paper's VGN detection, or the project's checks "
                        "(--refine-yaw --body-check --table-clearance 0.005 --table-lift "
                        "--turns 4; learning.detection.DetectionOptions.checked); the flags "
                        "below add to it (default: checked when the checkpoint carries a "
                        "checked-detection threshold, as the released ones do, else paper)")
    p.add_argument("--geometric-check", action="store_true", dest="geometric_check",
                   help="drop grasps that close on nothing or collide (not in the paper)")
    p.add_argument("--refine-yaw", action="store_true", dest="refine_yaw",
                   help="turn each grasp about its approach to the nearest closing yaw that "
                        "passes those checks (not in the paper)")
    p.add_argument("--yaw-select", choices=("nearest", "narrowest"), default="nearest",
                   dest="yaw_select",
                   help="with --refine-yaw: the passing yaw nearest the network's, or the one "
                        "across the object's narrowest extent (narrowest implies --refine-yaw)")
    p.add_argument("--table-clearance", type=float_between(0, 0.05), dest="table_clearance",
                   help="drop grasps whose fingers would pass lower than this above the table "
                        "top (m), e.g. 0.005 (default: keep them, as the paper)")
    p.add_argument("--table-lift", action="store_true", dest="table_lift",
                   help="with --table-clearance: move such grasps back along their approach "
                        "until they clear it (at most 2 cm) instead of dropping them")
    p.add_argument("--turns", type=int, choices=(1, 2, 4), default=None,
                   help="test-time augmentation: average the quality over the grid turned by "
                        "k·360/TURNS degrees about z (default 1: off, as the paper)")
    p.add_argument("--body-check", action="store_true", dest="body_check",
                   help="collision checks sweep the gripper's whole body from the pre-grasp to "
                        "the grasp, not five keypoints at two poses; implies --geometric-check "
                        "(not in the paper)")
    p.add_argument("--deepen", action="store_true",
                   help="after the checks, move each grasp that passes them up to 2 cm in along "
                        "its approach, the deepest 5 mm step that still passes them and clears "
                        "the table (not in the paper)")
    p.add_argument("--max-grasps", type=int_at_least(1), dest="max_grasps",
                   help="return only the best N grasps that pass the checks, checked best "
                        "first (the benchmark executes the best one, so 1 gives the same "
                        "rounds as all at a fraction of the checks' time at low thresholds)")
    p.add_argument("--name", help="method label in outputs (default: network name)")
    p.add_argument("--device", default="cpu",
                   help="where the network runs: cpu, cuda, cuda:1, ...")
    p.add_argument("--runtime", choices=RUNTIMES, default="torch",
                   help="what runs the network on the CPU: torch, or openvino (compiled at "
                        "first use; the same grasps up to float32 rounding, faster; needs "
                        "miscgrasp_drake[openvino]), or openvino-bf16 (bfloat16 where the "
                        "CPU has it: faster again, qualities within about 0.02) "
                        "(default: %(default)s)")
    p.add_argument("--rounds", type=int_at_least(1),
                   help="default: the experiment's (147 or 100)")
    p.add_argument("--seed", type=int_at_least(0), default=None,
                   help=f"run seed: the same scenes for every model (default: {TEST_SEED}, the "
                        f"test seed of the published tables; {VALIDATION_SEED}, the validation "
                        f"seed, for the -val experiments, where choices are made)")
    p.add_argument("--workers", type=int_at_least(1), default=os.cpu_count() or 1,
                   help="parallel rounds (default: the cores here, %(default)s)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="worker processes here, or a Ray cluster (default: %(default)s)")
    p.add_argument("--tsdf-backend", choices=("open3d", "torch"), default="open3d",
                   dest="tsdf_backend", help="TSDF fusion of the rounds' depth images")
    p.add_argument("--objects-root", dest="objects_root",
                   help="root of the object sets (default: $MISCGRASP_OBJECTS_ROOT)")
    p.add_argument("--out", default="out/benchmark", help="run root")
    p.add_argument("--no-progress", action="store_false", dest="progress",
                   help="no progress bar")
    p.set_defaults(func=_evaluate)

    p = subparsers.add_parser("egad-classes", help="compute the EGAD-Single class table")
    p.add_argument("--points", type=int_at_least(1), default=8, help="surface points per object")
    p.add_argument("--resolution", type=grid_resolution(), default=80,
                   help="sampling TSDF resolution")
    p.add_argument("--seed", type=int_at_least(0), default=0,
                   help="seed of the surface points and the trials")
    p.add_argument("--workers", type=int_at_least(1), default=1,
                   help="parallel worker processes")
    p.add_argument("--limit", type=int_at_least(1), help="first N objects only (a quick check)")
    p.add_argument("--objects-root", dest="objects_root",
                   help="root of the object sets (default: $MISCGRASP_OBJECTS_ROOT)")
    p.add_argument("--work-dir", dest="work_dir", default="out/egad_trials",
                   help="per-object results (resume)")
    p.add_argument("--out", default=str(DEFAULT_OUT),
                   help="folder of egad_classes.md and egad_classes.csv, relative to "
                        "the current directory")
    p.add_argument("--no-progress", action="store_false", dest="progress",
                   help="no progress bar")
    p.set_defaults(func=_egad_classes)

    p = subparsers.add_parser("benchmark-tables", help="result tables from benchmark runs")
    p.add_argument("--runs", default="out/benchmark", help="run root of `evaluate`")
    p.add_argument("--pairs", default="miscgrasp:vgn",
                   help="paired comparisons A:B[,C:D] (method names of the run folders)")
    p.add_argument("--classes", help="egad_classes.csv (default: in --out)")
    p.add_argument("--out", default=str(DEFAULT_OUT),
                   help="folder of the tables (Markdown, CSV) and the plot, relative "
                        "to the current directory")
    p.set_defaults(func=_tables)

    p = subparsers.add_parser(
        "threshold-sweep", help="SR/DR at every detection threshold from one low-threshold run",
        description="A round at threshold T is the first part of the same round at any lower "
                    "threshold (evaluation.threshold_sweep): one run at a low threshold gives "
                    "every threshold above it.")
    p.add_argument("runs", nargs="+", metavar="RUN", help="`evaluate` run folders")
    p.add_argument("--thresholds", help="comma-separated (default 0.05, 0.10, …, 0.95)")
    p.add_argument("--choose", action="store_true",
                   help="choose a threshold from the runs' grasps (tuning runs: never the "
                        "benchmark you will report)")
    p.add_argument("--derive", type=float_between(0, 1),
                   help="the threshold to write runs at (default with --choose: the chosen)")
    p.add_argument("--derive-into", dest="derive_into",
                   help="write each run at that threshold as RUN_ROOT/EXPERIMENT/NAME")
    p.add_argument("--name", help="method name of the derived runs (default RUN@T)")
    p.set_defaults(func=_threshold_sweep)
