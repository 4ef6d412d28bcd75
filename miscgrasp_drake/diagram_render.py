"""Renders a scenario's station diagram (Graphviz) to SVG, PNG or DOT."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from miscgrasp_drake.atomic import atomic_write_path
from miscgrasp_drake.scenario import load_scenario
from miscgrasp_drake.station import make_station


def render_scenario_diagram(scenario_file: Path, out: Path, *, depth: int = 1) -> Path:
    """Builds the station of ``scenario_file`` and writes its diagram to ``out``.

    The format follows the suffix: ``.dot`` needs nothing; ``.svg`` / ``.png`` need
    Graphviz's ``dot`` (Debian package ``graphviz``, installed by ``make``).
    """
    station = make_station(load_scenario(scenario_file))
    dot = station.GetGraphvizString(max_depth=depth)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fmt = out.suffix.lstrip(".").lower()
    if fmt == "dot":
        out.write_text(dot)
        return out
    exe = shutil.which("dot")
    if exe is None:
        raise RuntimeError("Graphviz 'dot' not found: install the Debian package 'graphviz' "
                           "or write a .dot file")
    atomic_write_path(out, lambda tmp: subprocess.run([exe, f"-T{fmt}", "-o", str(tmp)],
                                                      input=dot.encode(), check=True))
    return out
