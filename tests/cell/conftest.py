"""Cell tests: a fresh simulated cell per test; teardown fails a test that leaves threads or
timers running."""

from __future__ import annotations

import threading
import time

import pytest

from sorter_gui.cell.backends import CellParts, build_cell
from sorter_gui.cell.threads import leaked_qt_objects
from sorter_gui.sim.cell_config import sim_config


def _running(thread: threading.Thread) -> bool:
    # a _DummyThread is Python's stand-in for a thread it did not start (a QThread that
    # logged something) and never ends; QThreads are checked by the cell's thread registry
    return thread.is_alive() and not isinstance(thread, threading._DummyThread)


@pytest.fixture(autouse=True)
def no_leaks(qapp):
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 2.0
    while True:
        qapp.processEvents()
        extra = [t for t in threading.enumerate() if t not in before and _running(t)]
        problems = leaked_qt_objects() + [f"python thread {t.name} still running" for t in extra]
        if not problems or time.monotonic() > deadline:
            break
        time.sleep(0.02)  # only while waiting for stopped threads to wind down
    assert not problems, "test left behind: " + "; ".join(problems)


@pytest.fixture
def config(tmp_path, table):
    return sim_config(tmp_path / "jobs.sqlite", table=table)


@pytest.fixture
def parts(config) -> CellParts:
    return build_cell(config)
