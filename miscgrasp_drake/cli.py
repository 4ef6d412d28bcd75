"""The ``miscgrasp`` command: thin wrappers over the library (nothing imports this module).

    miscgrasp demo                       the main job (see README)
    miscgrasp station-demo               scripted pick in the simulated station
    miscgrasp diagram SCENARIO --out F   render a scenario's diagram (SVG/PNG/DOT)
    miscgrasp objects | train | ...      registered by the subpackages
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from pathlib import Path

from miscgrasp_drake import DIAGRAMS_DIR

logger = logging.getLogger("miscgrasp")

DEFAULT_SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"

# Subpackages that add their own subcommands through ``register_cli(subparsers)``.
_SUBCOMMAND_MODULES = (
    "miscgrasp_drake.objects.cli",
    "miscgrasp_drake.learning.cli",
    "miscgrasp_drake.datagen.cli",
    "miscgrasp_drake.benchmark.cli",
    "miscgrasp_drake.hardware.cli",
)


def _station_demo(args) -> int:
    from miscgrasp_drake.scenario import load_scenario
    from miscgrasp_drake.station_demo import run_station_demo

    scenario = load_scenario(args.scenario, scenario_text=args.scenario_text)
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
    result = run_demo(scenario, Path(args.out), seed=args.seed, objects=args.objects,
                      object_set=args.objects_set)
    return 0 if result.attempts else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="miscgrasp", description=__doc__.split("\n")[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    for name, fn, help_ in (("demo", _demo, "the main job: a simulated declutter round in the UR5 station"),
                            ("station-demo", _station_demo, "scripted pick of a 5 cm box")):
        p = sub.add_parser(name, help=help_)
        p.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
        p.add_argument("--scenario-text", default="", help="YAML applied on top of the file")
        p.add_argument("--out", default="out", help="output folder")
        if name == "demo":
            p.add_argument("--seed", type=int, default=0, help="scene seed")
            p.add_argument("--objects", type=int, default=5, help="objects in the pile")
            p.add_argument("--objects-set", default="procedural",
                           help="object set name or folder (default: the embedded set)")
        p.set_defaults(func=fn)

    p = sub.add_parser("diagram", help="render a scenario's diagram to SVG, PNG or DOT")
    p.add_argument("scenario")
    p.add_argument("--out", required=True)
    p.add_argument("--depth", type=int, default=1, help="subsystem nesting shown")
    p.set_defaults(func=_diagram)

    for module_name in _SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as e:
            if e.name != module_name:
                raise
            continue
        module.register_cli(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    from miscgrasp_drake.scenario import ScenarioError

    try:
        return int(args.func(args) or 0)
    except ScenarioError as e:
        print(f"miscgrasp: scenario error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
