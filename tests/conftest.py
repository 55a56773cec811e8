"""Test configuration shared by the whole suite: offscreen Qt, set here, never by the user, and
an empty home of its own for every test."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("MPLBACKEND", "Agg")

# caches (matplotlib's font list, ...) stay shared: only the user's own files are isolated
_CACHE = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")


@pytest.fixture(autouse=True)
def user_home(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch):
    """An empty home for every test and every process it starts: the user's config, data
    (job records) and log files land there (sorter_gui.paths), never in the real home, the
    package or the working folder."""
    home = tmp_path_factory.mktemp("home")
    monkeypatch.setenv("HOME", str(home))
    for variable, folder in (
        ("XDG_CONFIG_HOME", ".config"),
        ("XDG_DATA_HOME", ".local/share"),
        ("XDG_STATE_HOME", ".local/state"),
    ):
        monkeypatch.setenv(variable, str(home / folder))
    monkeypatch.setenv("XDG_CACHE_HOME", _CACHE)
    return home


@pytest.fixture
def table() -> str | None:
    """``[sim] table`` of the simulated cell the ``config`` (tests/cell) and ``cell_config``
    (tests/widgets) fixtures build: None, the simulated cell's default (the hostile table). A
    test of something else that needs outcomes only the kind table gives overrides this with
    ``"apart"`` and says why."""
    return None
