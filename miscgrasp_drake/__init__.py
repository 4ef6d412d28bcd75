"""miscgrasp_drake: MISCGrasp multi-scale volumetric grasping in Drake."""

from importlib.resources import files
from pathlib import Path

__version__ = "0.1.0"

#: The package's folder (site-packages/miscgrasp_drake installed, the checkout's otherwise).
PACKAGE_DIR = Path(__file__).resolve().parent


def _data_dir(name: str, marker: str) -> Path:
    """A data folder the wheel ships inside the package (``pyproject.toml``'s package-dir
    mappings: ``models/`` → ``miscgrasp_drake/models``), else the repository's own."""
    installed = Path(str(files(__name__) / name))
    if (installed / marker).is_file():
        return installed
    return PACKAGE_DIR.parent / name


#: Robot and scene models (with the ``package.xml`` of ``package://miscgrasp_models``), the
#: released checkpoints and data generation's configs: ``models/`` of the repository.
MODELS_DIR = _data_dir("models", "package.xml")
#: The scenarios (``diagrams/*.yaml``).
DIAGRAMS_DIR = _data_dir("diagrams", "sim_ur5_robotiq.yaml")


def shipped_scenario(path: str | Path) -> Path | None:
    """The shipped scenario a missing relative ``path`` names, or None: ``NAME``,
    ``NAME.yaml`` or ``diagrams/NAME.yaml`` (the checkout's spelling, from anywhere)."""
    path = Path(path)
    if path.is_absolute() or len(path.parts) > 2 or (len(path.parts) == 2 and
                                                      path.parts[0] != "diagrams"):
        return None
    for candidate in (DIAGRAMS_DIR / path.name, DIAGRAMS_DIR / f"{path.name}.yaml"):
        if candidate.suffix == ".yaml" and candidate.is_file():
            return candidate
    return None
