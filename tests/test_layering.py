"""The one import direction of shared/design.md: the import contracts in pyproject.toml
(import-linter: the layers, no Qt below cell, the sim only through the registry, widgets never
at a driver, no torch at the window's start), and what they cannot say (cell's Qt is QtCore)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "sorter_gui"


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def sources(subpackage: str) -> list[Path]:
    return sorted((PACKAGE / subpackage).rglob("*.py"))


def test_cell_uses_qtcore_only() -> None:
    for path in sources("cell"):
        for module in imported_modules(path):
            if module.startswith("PySide6"):
                assert module == "PySide6" or module.startswith("PySide6.QtCore"), (
                    f"{path.relative_to(PACKAGE)} imports {module}"
                )
            assert not module.startswith(("sorter_gui.widgets", "pyqtgraph")), (
                f"{path.relative_to(PACKAGE)} imports {module}"
            )


def test_the_import_contracts_hold() -> None:
    # in a process of its own: import-linter's logging setup (dictConfig) would disable every
    # logger already made in this one, the cell's included
    lint = Path(sys.executable).with_name("lint-imports")
    done = subprocess.run(
        [str(lint), "--no-cache"], cwd=PACKAGE.parent, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stdout + done.stderr
