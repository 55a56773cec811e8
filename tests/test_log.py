from __future__ import annotations

import io
import logging
import sys

import pytest

from sorter_gui.log import CurrentStderrHandler, SorterFileHandler, setup_logging


@pytest.fixture
def clean_root():
    root = logging.getLogger()
    before, level = list(root.handlers), root.level
    yield root
    for handler in root.handlers:
        if handler not in before:
            root.removeHandler(handler)
            handler.close()
    root.setLevel(level)


def test_console_follows_the_current_stderr(clean_root, monkeypatch, tmp_path) -> None:
    first = io.StringIO()
    monkeypatch.setattr(sys, "stderr", first)
    setup_logging(logging.INFO)
    first.close()  # as a test's captured stream is closed after the test
    second = io.StringIO()
    monkeypatch.setattr(sys, "stderr", second)
    logging.getLogger("sorter_gui.test").warning("still heard")
    assert "still heard" in second.getvalue()


def test_setup_is_idempotent(clean_root, tmp_path) -> None:
    for _ in range(3):
        setup_logging(logging.INFO, tmp_path / "a.log")
    kinds = [type(h) for h in clean_root.handlers]
    assert kinds.count(CurrentStderrHandler) == 1 and kinds.count(SorterFileHandler) == 1
