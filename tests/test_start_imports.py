"""What the window imports at start: Qt and the cell, never torch (the detector loads it when
it is built, through the registry)."""

from __future__ import annotations

import subprocess
import sys

GUI_START = (
    "sorter_gui.app",
    "sorter_gui.widgets.main_window",
    "sorter_gui.widgets.teach.workspace",
    "sorter_gui.widgets.calibration_dialog",
    "sorter_gui.cell.services",
    "sorter_gui.cell.backends",
)


def test_the_window_and_the_cell_import_without_torch() -> None:
    probe = (
        "import importlib, sys\n"
        f"for name in {GUI_START!r}: importlib.import_module(name)\n"
        "heavy = ('torch', 'torchvision', 'pypylon', 'asyncua')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        timeout=120,
        env={"QT_QPA_PLATFORM": "offscreen", "PATH": "/usr/bin:/bin"},
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]", done.stdout
