"""Shared pytest fixtures.

The benchmark object sets live outside the package; tests find them through the
``MISCGRASP_OBJECTS_ROOT`` environment variable, defaulting to this repository's sibling
``../shared/objects`` (the layout used by CI). Tests that need them skip when absent.
"""

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def objects_root() -> Path:
    root = Path(os.environ.get("MISCGRASP_OBJECTS_ROOT", REPO_ROOT.parent / "shared" / "objects"))
    if not root.is_dir():
        pytest.skip(f"object sets not found at {root} (set MISCGRASP_OBJECTS_ROOT)")
    return root


@pytest.fixture(scope="session")
def vgn_sample_root() -> Path:
    root = REPO_ROOT.parent / "shared" / "vgn_sample"
    if not root.is_dir():
        pytest.skip(f"VGN sample dataset not found at {root}")
    return root


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "run_last: run after every other selected test (the determinism check "
        "runs the demo round after whatever the rest of the suite left behind)")


def pytest_collection_modifyitems(session, config, items):
    last = [item for item in items if item.get_closest_marker("run_last")]
    if last:
        items[:] = [item for item in items if not item.get_closest_marker("run_last")] + last
