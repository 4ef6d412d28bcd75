"""Dependency rules of ARCHITECTURE.md that a reading of the imports can check."""

import ast
from pathlib import Path

import miscgrasp_drake

PACKAGE = Path(miscgrasp_drake.__file__).parent


def _imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports (at any depth: lazy imports inside functions too)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{path}: relative import"
            names.add(node.module)
            names |= {f"{node.module}.{alias.name}" for alias in node.names}
    return names


def test_sim_imports_neither_systems_nor_hardware():
    forbidden = ("miscgrasp_drake.systems", "miscgrasp_drake.hardware")
    found = {f"{path.name}: {name}"
             for path in sorted((PACKAGE / "sim").glob("*.py"))
             for name in _imported_modules(path)
             if name.startswith(forbidden)}
    assert not found, sorted(found)
