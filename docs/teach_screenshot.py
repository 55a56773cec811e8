"""Render docs/teach.png: the Teach workspace's Label page on the simulated cell (offscreen).

    python docs/teach_screenshot.py [--out docs/teach.png]

Three frames captured from the live camera and pre-labelled by the cell's detector; the first
partly checked, one box selected (its corner and rotation handles showing).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
TMP = Path(tempfile.mkdtemp(prefix="teach-shot-"))
HOMES = (("XDG_DATA_HOME", "data"), ("XDG_CONFIG_HOME", "config"), ("XDG_STATE_HOME", "state"))
for var, sub in HOMES:
    os.environ[var] = str(TMP / sub)  # a home of its own: nothing of the user's is touched

from PySide6.QtCore import QEventLoop, Qt, QTimer  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from sorter_gui.cell.backends import build_cell  # noqa: E402
from sorter_gui.cell.services import make_services  # noqa: E402
from sorter_gui.roles import EngineerSecret, Role  # noqa: E402
from sorter_gui.sim.cell_config import sim_config  # noqa: E402
from sorter_gui.widgets.main_window import MainWindow  # noqa: E402
from sorter_gui.widgets.roles import install_roles  # noqa: E402


def spin(seconds: float, until=None) -> None:
    loop = QEventLoop()
    check = QTimer()
    check.timeout.connect(lambda: (until is not None and until()) and loop.quit())
    check.start(20)
    QTimer.singleShot(int(seconds * 1000), loop.quit)
    loop.exec()
    check.stop()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path(__file__).with_name("teach.png"))
    args = p.parse_args()
    app = QApplication.instance() or QApplication(sys.argv[:1])  # noqa: F841 (kept alive)
    config = sim_config(TMP / "jobs.sqlite", parts=10, fps=10.0, time_scale=0.1)
    services = make_services(build_cell(config), TMP / "cell.toml", preview_width=1280)
    window = MainWindow(services)
    window.resize(1500, 950)
    window.show()
    services.start()
    EngineerSecret().set("2468", "2468")
    install_roles(window, ask=False).set_role(Role.ENGINEER)
    spin(20, lambda: window.view.frames_shown > 3)
    ws = window.modes.widget("Teach")
    window.modes.set_mode("Teach")
    ws.page("Capture")
    for i in range(3):
        if i:
            ws.capture_page.reshuffle()
            after = time.monotonic()
            spin(5, lambda a=after: services.camera.latest.latest().timestamp_s > a)
        done = []
        ws.capture.saved.connect(done.append)
        ws.capture_page.capture_now()
        spin(30, lambda d=done: bool(d))
    page = ws.page("Label")
    page.list.setCurrentRow(0)
    view = page.editor.view
    view.setFocus()
    for _ in range(4):  # check the first four pre-labels: select, accept, on to the next
        QTest.keyClick(view, Qt.Key.Key_Tab)
        QTest.keyClick(view, Qt.Key.Key_Return)
    spin(0.5)
    view.fit()
    view.zoom(1.6)
    box = view.selected_box()
    if box is not None:
        view.centerOn(box.rbox.cx + 150, box.rbox.cy + 150)
    spin(1.0)
    ok = window.grab().save(str(args.out))
    window.close()
    services.shutdown()
    print(f"{'saved' if ok else 'could not save'} {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
