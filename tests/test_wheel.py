"""The wheel works installed: built from the checkout, installed with ``pip --target`` into a
folder, and run from a working directory outside the checkout with that folder first on
``PYTHONPATH`` (the installed copy shadows the editable one), it finds its models, scenarios
and checkpoints (``package://miscgrasp_models`` included)."""

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: The most the wheel may weigh (bytes): the released checkpoints are most of it (two 16 MB
#: MISCGrasp files, the skip and VGN ones; 47 MB in all), well below PyPI's 100 MB.
MAX_WHEEL_BYTES = 60_000_000


def test_the_listed_packages_are_the_package_folders():
    """``pyproject.toml`` lists the packages (the data folders mapped into the package need
    it): a new subpackage missing there would be missing from the wheel."""
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    folders = {"miscgrasp_drake"} | {
        f"miscgrasp_drake.{'.'.join(p.parent.relative_to(REPO / 'miscgrasp_drake').parts)}"
        for p in (REPO / "miscgrasp_drake").rglob("__init__.py")
        if p.parent != REPO / "miscgrasp_drake"}
    mapped = set(config["package-dir"])
    assert listed - mapped == folders
    assert {config["package-dir"][m] for m in mapped} == {"models", "diagrams"}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(site folder, wheel path, environment that puts the site folder first, a folder
    outside the checkout to run in)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # built from a copy: the build writes build/ and egg-info next to it
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(REPO / name, src / name)
    for name in ("miscgrasp_drake", "models", "diagrams"):
        shutil.copytree(REPO / name, src / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "-w", str(tmp / "dist"), str(src)], check=True, cwd=tmp)
    (wheel,) = (tmp / "dist").glob("miscgrasp_drake-*.whl")
    site = tmp / "site"
    subprocess.run([*pip, "install", "--no-deps", "--no-index", "--target", str(site),
                    str(wheel)], check=True, cwd=tmp)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MISCGRASP_")}
    env["PYTHONPATH"] = str(site)
    work = tmp / "elsewhere"
    work.mkdir()
    return site, wheel, env, work


def _run(installed, *args, code=None):
    site, _, env, work = installed
    cmd = [sys.executable, "-c", code] if code else [sys.executable, "-m",
                                                      "miscgrasp_drake.cli", *args]
    return subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)


def test_the_wheel_ships_models_diagrams_and_checkpoints(installed):
    _, wheel, _, _ = installed
    assert wheel.stat().st_size < MAX_WHEEL_BYTES
    names = set(zipfile.ZipFile(wheel).namelist())
    data = {n for n in names if not n.endswith(".py") and ".dist-info/" not in n}
    for path in (REPO / "models").rglob("*"):
        rel = path.relative_to(REPO / "models")
        # Not run-time files: release tools, the seed study's extra checkpoints and the
        # resume points of unfinished training runs (models/training/).
        wanted = path.is_file() and rel.parts[0] not in ("tools", "training") \
            and "seeds" not in rel.parts \
            and path.suffix in (".sdf", ".xml", ".safetensors", ".yaml")
        if wanted:
            assert f"miscgrasp_drake/models/{rel.as_posix()}" in data, rel
    for path in (REPO / "diagrams").glob("*.yaml"):
        assert f"miscgrasp_drake/diagrams/{path.name}" in data
    assert not [n for n in names if "/tools/" in n or "__pycache__" in n or "/seeds/" in n
                or "/models/training/" in n
                or n.endswith((".pyc", ".svg", ".sh"))]
    code = {n for n in names if n.endswith(".py")}
    assert code == {f"miscgrasp_drake/{p.relative_to(REPO / 'miscgrasp_drake').as_posix()}"
                    for p in (REPO / "miscgrasp_drake").rglob("*.py")}


def test_the_installed_copy_finds_its_files(installed):
    site = installed[0]
    p = _run(installed, code=(
        "import miscgrasp_drake as m\n"
        "from miscgrasp_drake.closed_loop import resolve_checkpoint\n"
        "from miscgrasp_drake.learning.checkpoint import load_network\n"
        "from miscgrasp_drake.scenario import load_scenario\n"
        "from miscgrasp_drake.cli import DEFAULT_SCENARIO\n"
        "print(m.__file__, m.MODELS_DIR, m.DIAGRAMS_DIR, DEFAULT_SCENARIO, sep='\\n')\n"
        "s = load_scenario(DEFAULT_SCENARIO)\n"
        "load_scenario('diagrams/hardware_ur5_robotiq.yaml')  # the checkout's spelling\n"
        "path = resolve_checkpoint(s.grasping.checkpoint)\n"
        "print(path)\n"
        "net = load_network(path)\n"
        "print(type(net).__name__, net.config.resolution)\n"))
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert all(Path(x).resolve().is_relative_to(site.resolve()) for x in lines[:5]), lines
    assert lines[4].endswith(".safetensors") and lines[5].endswith(" 40")


def test_station_demo_runs_installed(installed):
    out = installed[3] / "station"
    p = _run(installed, "station-demo", "--out", str(out))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "Traceback" not in p.stderr
    assert (out / "station_demo.html").is_file()


def test_demo_refuses_a_missing_checkpoint_in_one_line(installed):
    """A copy of the scenario elsewhere with a checkpoint that does not exist: one line."""
    site, _, _, work = installed
    copy = work / "mine.yaml"
    shutil.copy2(site / "miscgrasp_drake" / "diagrams" / "sim_ur5_robotiq.yaml", copy)
    p = _run(installed, "demo", "--scenario", str(copy), "--out", str(work / "demo"),
             "--scenario-text", "grasping: {checkpoint: package://miscgrasp_models/nope}")
    assert p.returncode == 2, p.stdout + p.stderr
    assert "Traceback" not in p.stderr and "checkpoint file not found" in p.stderr


@pytest.mark.slow
def test_demo_runs_installed_from_a_copy_of_the_scenario(installed):
    """``miscgrasp demo --scenario <copy>`` from outside the checkout (≈ 30 s: a round of
    one object, one attempt at most)."""
    site, _, _, work = installed
    copy = work / "my_scenario.yaml"
    shutil.copy2(site / "miscgrasp_drake" / "diagrams" / "sim_ur5_robotiq.yaml", copy)
    p = _run(installed, "demo", "--scenario", str(copy), "--objects", "1",
             "--scenario-text", "grasping: {max_attempts: 1}", "--out", str(work / "demo"))
    assert "Traceback" not in p.stderr, p.stderr
    assert p.returncode in (0, 1), p.stdout + p.stderr
    assert "stopped:" in p.stdout and (work / "demo" / "demo.html").is_file()
