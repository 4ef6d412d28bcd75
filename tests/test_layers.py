"""Dependency rules of ARCHITECTURE.md that a reading of the imports can check."""

import ast
from pathlib import Path

import pytest

import miscgrasp_drake

PACKAGE = Path(miscgrasp_drake.__file__).parent

#: The package's units (a top-level module or a subpackage) from the bottom up: a unit
#: imports only units of lower layers (and itself), so no import climbs. Units in one layer
#: do not import each other. ARCHITECTURE.md's module table and dependency rules are this.
LAYERS = (
    # stdlib-level: they import nothing of the package, and any layer may use them
    {"atomic", "errors", "seeds", "machine", "grasp_protocol", "worker_pool", "station_ports"},
    # shared types, formats and configs
    {"geometry", "realtime"},
    {"driver_configs", "objects", "dataset_format"},
    {"perception"},
    {"learning"},
    # the scenario (it holds detection's options) and the planner contract
    {"scenario", "planning"},
    {"robot_plant"},
    # the free-hand simulation; the hardware drivers (nothing of the simulation)
    {"sim", "hardware"},
    {"datagen", "systems"},
    {"evaluation", "station", "viz"},
    {"closed_loop", "station_demo", "diagram_render"},
    # applications: nothing of the package imports them (but an application above them:
    # the real cell's round is the HIL dry run's)
    {"hil_dry_run"},
    {"real_cell", "cli"},
)
APPLICATIONS = ("hil_dry_run", "real_cell", "cli")
RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}


def _imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports (at any depth: lazy imports inside functions too);
    relative imports by their absolute names."""
    package = ("miscgrasp_drake",) + path.relative_to(PACKAGE).parts[:-1]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else ()
            module = ".".join(base + ((node.module,) if node.module else ()))
            names.add(module)
            names |= {f"{module}.{alias.name}" for alias in node.names}
    return names


def _unit(path: Path) -> str:
    """The unit a package file belongs to: its subpackage, or its module's name."""
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else path.stem


def _imported_units(path: Path) -> set[str]:
    """The package units ``path`` imports, other than its own."""
    units = {name.split(".")[1] for name in _imported_modules(path)
             if name.startswith("miscgrasp_drake.")}
    return units - {_unit(path)}


def _package_files():
    """The package's modules (not data folders an installed wheel may hold, e.g. ``models``:
    a subpackage has an ``__init__.py``), less the package's own ``__init__``."""
    return sorted(p for p in PACKAGE.rglob("*.py")
                  if p.parent == PACKAGE and p.name != "__init__.py"
                  or p.parent != PACKAGE and (PACKAGE / p.relative_to(PACKAGE).parts[0]
                                              / "__init__.py").is_file())


def _in(prefixes: tuple[str, ...], name: str) -> bool:
    """``name`` is one of the modules ``prefixes`` or inside one of them."""
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_every_unit_has_a_layer():
    units = {_unit(p) for p in _package_files()}
    assert units - set(RANK) == set(), "add new units to LAYERS (and ARCHITECTURE.md)"


def test_no_import_climbs():
    """Zero upward (or sideways) imports between the layers of ``LAYERS``."""
    found = sorted(f"{path.relative_to(PACKAGE)}: {unit}"
                   for path in _package_files() if _unit(path) in RANK
                   for unit in _imported_units(path)
                   if unit in RANK and RANK[unit] >= RANK[_unit(path)])
    assert not found, found


def test_sim_imports_neither_systems_nor_hardware():
    forbidden = ("miscgrasp_drake.systems", "miscgrasp_drake.hardware")
    found = {f"{path.name}: {name}"
             for path in sorted((PACKAGE / "sim").glob("*.py"))
             for name in _imported_modules(path)
             if _in(forbidden, name)}
    assert not found, sorted(found)


def test_hardware_imports_nothing_of_the_simulation():
    """The drivers read their configs from ``driver_configs`` (beside the scenario) and the
    port names from ``station_ports``; the stations, the closed loop and the HIL dry run
    (an application above them) build on the drivers, never the other way round."""
    forbidden = tuple(f"miscgrasp_drake.{m}" for m in (
        "sim", "systems", "station", "closed_loop", "hil_dry_run", "station_demo",
        "evaluation", "datagen", "planning", "learning", "cli"))
    found = {f"{path.name}: {name}"
             for path in sorted((PACKAGE / "hardware").glob("*.py"))
             for name in _imported_modules(path)
             if _in(forbidden, name)}
    assert not found, sorted(found)


@pytest.mark.parametrize("module", ["scenario.py", "driver_configs.py", "closed_loop.py"])
def test_scenario_and_closed_loop_import_no_hardware(module):
    """The drivers' configs are beside the scenario; the closed loop reaches the hardware
    only through ``station.make_station``."""
    found = {name for name in _imported_modules(PACKAGE / module)
             if _in(("miscgrasp_drake.hardware",), name)}
    assert not found, sorted(found)


def test_applications_are_imported_by_nothing():
    found = {f"{path.relative_to(PACKAGE)}: {name}"
             for path in _package_files() if _unit(path) not in APPLICATIONS
             for name in _imported_modules(path)
             if _in(tuple(f"miscgrasp_drake.{a}" for a in APPLICATIONS), name)}
    assert not found, sorted(found)


@pytest.mark.parametrize("unit", ["learning", "planning", "perception", "geometry",
                                  "dataset_format", "atomic", "seeds", "grasp_protocol"])
def test_no_drake_below_the_scenario(unit):
    """Training and the planners run without Drake: nothing they import imports it."""
    paths = sorted((PACKAGE / unit).rglob("*.py")) if (PACKAGE / unit).is_dir() else [
        PACKAGE / f"{unit}.py"]
    found = {f"{path.relative_to(PACKAGE)}: {name}" for path in paths
             for name in _imported_modules(path) if _in(("pydrake",), name)}
    assert not found, sorted(found)


def test_architecture_md_shows_these_layers():
    """ARCHITECTURE.md's layer table (Dependency rules) is ``LAYERS``, top layer first."""
    import re

    text = (PACKAGE.parent / "ARCHITECTURE.md").read_text()
    section = text.split("## Dependency rules", 1)[1].split("\n- ", 1)[0]
    rows = [line.split("|")[2] for line in section.splitlines()
            if line.startswith("|") and "`" in line]
    shown = [{name.removesuffix(".py").removesuffix("/")
              for name in re.findall(r"`([^`]+)`", row)} for row in rows]
    assert shown == list(reversed(LAYERS))
