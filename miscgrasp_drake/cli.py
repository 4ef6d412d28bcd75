"""The ``miscgrasp`` command: thin wrappers over the library (nothing imports this module).

    miscgrasp demo                       the main job (see README)
    miscgrasp station-demo               scripted pick in the simulated station
    miscgrasp diagram SCENARIO --out F   render a scenario's diagram (SVG/PNG/DOT)
    miscgrasp run --scenario S [--dry-run]   the declutter loop on the real cell
    miscgrasp objects | train | ...      registered by the subpackages

Every subcommand takes ``-v``/``-q`` (before or after its name) and shows its options'
defaults in ``--help``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from pathlib import Path

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.errors import check_output_dir, int_at_least

logger = logging.getLogger("miscgrasp")

DEFAULT_SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"

# Modules that add their own subcommands through ``register_cli(subparsers)``.
_SUBCOMMAND_MODULES = (
    "miscgrasp_drake.objects.cli",
    "miscgrasp_drake.learning.cli",
    "miscgrasp_drake.datagen.cli",
    "miscgrasp_drake.datagen.dataset_cli",
    "miscgrasp_drake.evaluation.cli",
    "miscgrasp_drake.real_cell",
)

#: Help of ``train``'s options that ``learning/cli.py`` registers without one (filled only
#: where it has none; the defaults are ``TrainConfig``'s, which tests/test_cli.py checks).
_HELP_FILL = {
    ("train",): {
        "seed": "seeds the initial weights, the batches and dropout, and the train/val split "
                "unless --split-seed is given (default: 0)",
        "val_every": "validation period in optimisation steps (default: 1000)",
        "checkpoint_every": "checkpoint period in optimisation steps (default: 1000)",
        "num_threads": "PyTorch CPU threads (default: PyTorch's own choice)",
        "amp": "full precision on CUDA (default: mixed precision on CUDA, bf16 where "
               "supported; CPU training is full precision either way)",
        "progress": "no progress bar (default: a tqdm bar)",
    },
}
#: Text of subcommand descriptions replaced when shown (notes for developers; an example
#: that named a file the repository does not have).
_DESCRIPTION_FIXES = (
    (" (wired in by ``cli.py``)", ""),
    ("configs/train.yaml", "models/checkpoints/train_cpu_40.yaml"),
)


def _station_demo(args) -> int:
    from miscgrasp_drake.scenario import load_scenario
    from miscgrasp_drake.station_demo import run_station_demo

    scenario = load_scenario(args.scenario, scenario_text=args.scenario_text)
    check_output_dir("--out", args.out)
    result = run_station_demo(scenario, Path(args.out))
    print(f"scripted pick of a 5 cm box: rise {result.box_rise * 100:.1f} cm, slip while "
          f"carried {result.max_slip * 1000:.2f} mm, gripper opening "
          f"{result.final_opening * 1000:.1f} mm")
    print(f"simulated {result.sim_time:.1f} s in {result.wall_time:.1f} s wall "
          f"({result.sim_time / result.wall_time:.1f}x real time)")
    print(f"wrote {Path(args.out) / 'station_demo.html'} (Meshcat recording) and "
          f"{Path(args.out) / 'scene_camera_depth.png'}")
    return 0 if result.box_rise > 0.09 else 1


def _diagram(args) -> int:
    from miscgrasp_drake.diagram_render import render_scenario_diagram

    out = render_scenario_diagram(Path(args.scenario), Path(args.out), depth=args.depth)
    print(f"wrote {out}")
    return 0


def _demo(args) -> int:
    from miscgrasp_drake.closed_loop import run_demo
    from miscgrasp_drake.scenario import load_scenario

    scenario = load_scenario(args.scenario, scenario_text=args.scenario_text)
    check_output_dir("--out", args.out)
    result = run_demo(scenario, Path(args.out), seed=args.seed, objects=args.objects,
                      object_set=args.objects_set)
    return 0 if result.attempts else 1


def build_parser() -> argparse.ArgumentParser:
    from miscgrasp_drake import __version__

    parser = argparse.ArgumentParser(prog="miscgrasp", description=__doc__.split("\n")[0])
    parser.add_argument("--version", action="version", version=f"miscgrasp {__version__}")
    _add_verbosity(parser, default=False)
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error (anywhere on the line; or set "
                             "MISCGRASP_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", required=True,
                                help="what to do (miscgrasp COMMAND --help: its options)")

    for name, fn, help_ in (("demo", _demo, "the main job: a simulated declutter round in the UR5 station"),
                            ("station-demo", _station_demo, "scripted pick of a 5 cm box")):
        p = sub.add_parser(name, help=help_)
        p.add_argument("--scenario", default=str(DEFAULT_SCENARIO),
                       help="scenario file, or a shipped scenario's name "
                            "(sim_ur5_robotiq; default: %(default)s)")
        p.add_argument("--scenario-text", default="", help="YAML applied on top of the file")
        p.add_argument("--out", default="out", help="output folder")
        p.add_argument("--meshcat-host", dest="meshcat_host",
                       help="interface the Meshcat server listens on (default localhost; "
                            "'*' or an address exposes it to the network)")
        if name == "demo":
            p.add_argument("--seed", type=int_at_least(0), default=0, help="scene seed")
            p.add_argument("--objects", type=int_at_least(1), default=5,
                           help="objects in the pile")
            p.add_argument("--objects-set", default="procedural",
                           help="object set name or folder (default: the embedded set)")
        p.set_defaults(func=fn)

    p = sub.add_parser("diagram", help="render a scenario's diagram to SVG, PNG or DOT")
    p.add_argument("scenario", help="scenario file (e.g. diagrams/sim_ur5_robotiq.yaml)")
    p.add_argument("--out", required=True,
                   help="output file; its suffix picks the format (.svg, .png or .dot)")
    p.add_argument("--depth", type=int, default=1, help="subsystem nesting shown")
    p.set_defaults(func=_diagram)

    for module_name in _SUBCOMMAND_MODULES:  # all of them: a missing one is a broken install
        importlib.import_module(module_name).register_cli(sub)
    _finish(parser)
    return parser


def _add_verbosity(parser: argparse.ArgumentParser, *, default) -> None:
    """``-v``/``-q``. On subcommands their default is SUPPRESS, so that a flag given before
    the subcommand's name is not reset by the subcommand's parser."""
    group = parser.add_argument_group("logging")
    group.add_argument("-v", "--verbose", action="store_true", default=default,
                       help="debug logging")
    group.add_argument("-q", "--quiet", action="store_true", default=default,
                       help="warnings and errors only")


class _ShowDefaults:
    """Formatter mixin: an option's help ends with its default unless it already names one
    (flags, options without a default and required ones have none to show)."""

    def _get_help_string(self, action):  # argparse's hook (ArgumentDefaultsHelpFormatter's)
        text = action.help or ""
        return f"{text} (default: %(default)s)" if shows_default(action) else text


def shows_default(action: argparse.Action) -> bool:
    """True when ``--help`` should add the action's default to its help text."""
    if action.default in (None, "", argparse.SUPPRESS) or action.required or action.nargs == 0:
        return False
    if not action.option_strings and action.nargs not in ("?", "*"):
        return False
    return "default" not in (action.help or "").lower()


def subparsers_of(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """``(command path, parser)`` of ``parser`` and of every subcommand under it."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            seen = set()
            for name, sub in action.choices.items():
                if id(sub) not in seen:
                    seen.add(id(sub))
                    yield from subparsers_of(sub, (*path, name))


def _finish(parser: argparse.ArgumentParser) -> None:
    """What every subcommand gets: ``-v``/``-q`` after its name too, its defaults shown."""
    for path, p in subparsers_of(parser):
        if path:
            _add_verbosity(p, default=argparse.SUPPRESS)
        for action in p._actions:
            if not action.help and action.dest in _HELP_FILL.get(path, {}):
                action.help = _HELP_FILL[path][action.dest]
        for old, new in _DESCRIPTION_FIXES:
            if p.description:
                p.description = p.description.replace(old, new)
        base = p.formatter_class
        p.formatter_class = type(f"{base.__name__}WithDefaults", (_ShowDefaults, base), {})


def _meshcat_host(args) -> None:
    if getattr(args, "meshcat_host", None):
        from miscgrasp_drake.viz.meshcat_systems import MESHCAT_HOST_ENV, check_meshcat_host

        check_meshcat_host(args.meshcat_host)  # before any work: a name that never resolves
        os.environ[MESHCAT_HOST_ENV] = args.meshcat_host


def _one_line(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:  # "[Errno 21] Is a directory: 'x'" → "x: Is …"
        names = [str(f) for f in (e.filename, e.filename2) if f is not None]
        return ": ".join([" → ".join(names), e.strerror] if names else [e.strerror])
    if isinstance(e, ModuleNotFoundError):
        return f"this needs the Python package {e.name!r}, which is not installed ({e})"
    return " ".join(str(e).split()) or type(e).__name__


def main(argv: list[str] | None = None) -> int:
    """Runs the command. A user's mistake (``errors.UserError``, a file that cannot be read or
    written, an optional package that is missing) is one line on stderr and exit code 2; the
    traceback only with ``--debug`` (anywhere on the line) or ``MISCGRASP_DEBUG=1``."""
    from miscgrasp_drake.errors import DEBUG_ENV, UserError

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    args = parser.parse_args(argv)
    level = (logging.DEBUG if args.verbose else logging.WARNING if args.quiet
             else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    command = f"miscgrasp {args.command}" if getattr(args, "command", None) else "miscgrasp"
    try:
        _meshcat_host(args)
        return int(args.func(args) or 0)
    except (UserError, OSError, ModuleNotFoundError) as e:
        if debug or (isinstance(e, ModuleNotFoundError) and _ours(e.name)):
            raise
        print(f"{command}: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{command}: interrupted", file=sys.stderr)
        return 130


def _ours(module: str | None) -> bool:
    """A module of this package missing is a broken install (a bug), not a user's choice."""
    return (module or "").split(".")[0] == "miscgrasp_drake"


if __name__ == "__main__":
    sys.exit(main())
