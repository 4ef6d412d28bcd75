"""miscgrasp_drake: MISCGrasp multi-scale volumetric grasping in Drake."""

from pathlib import Path

__version__ = "0.1.0"

#: Root of the repository-level ``models/`` folder (robot and scene descriptions, checkpoints).
PACKAGE_DIR = Path(__file__).resolve().parent
MODELS_DIR = PACKAGE_DIR.parent / "models"
DIAGRAMS_DIR = PACKAGE_DIR.parent / "diagrams"
