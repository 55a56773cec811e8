"""Window tests on a fresh simulated cell per test (offscreen Qt from tests/conftest.py).
Teardown fails a test that leaves a thread, an active timer or a top-level widget behind."""

from __future__ import annotations

import gc
import threading
import time

import pytest
from PySide6.QtCore import QCoreApplication, QEvent

from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.services import make_services
from sorter_gui.cell.threads import leaked_qt_objects
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.widgets.main_window import MainWindow


def _running(thread: threading.Thread) -> bool:
    # a _DummyThread is Python's stand-in for a thread it did not start (a QThread that
    # logged something) and never ends; QThreads are checked by the cell's thread registry
    return thread.is_alive() and not isinstance(thread, threading._DummyThread)


@pytest.fixture(autouse=True)
def no_leaks(qapp):
    before_threads = set(threading.enumerate())
    before_widgets = {id(w) for w in qapp.topLevelWidgets()}
    yield
    deadline = time.monotonic() + 3.0
    while True:
        QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
        qapp.processEvents()
        gc.collect()  # pyqtgraph's parentless menus go with their Python owners
        threads = [t for t in threading.enumerate() if t not in before_threads and _running(t)]
        widgets = [w for w in qapp.topLevelWidgets() if id(w) not in before_widgets]
        problems = (
            leaked_qt_objects()
            + [f"python thread {t.name} still running" for t in threads]
            + [f"top-level widget {type(w).__name__} still exists" for w in widgets]
        )
        if not problems or time.monotonic() > deadline:
            break
        time.sleep(0.02)  # only while stopped threads wind down
    assert not problems, "test left behind: " + "; ".join(problems)


@pytest.fixture
def cell_config(tmp_path, table):
    return sim_config(tmp_path / "jobs.sqlite", parts=4, time_scale=0.1, table=table)


@pytest.fixture
def services(cell_config, tmp_path):
    s = make_services(build_cell(cell_config), tmp_path / "cell.toml", preview_width=640)
    yield s
    s.shutdown()


@pytest.fixture
def window(services):
    w = MainWindow(services)
    w.resize(1200, 800)
    w.show()
    services.start()
    yield w
    w.close()
    w.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    # pytest holds this fixture value until teardown ends: drop what the Python wrapper refers
    # to, so pyqtgraph's Python-owned (parentless) menus go now rather than at the next test
    vars(w).clear()
