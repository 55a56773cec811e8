"""Log records from any thread → a Qt signal (for the GUI's log panel)."""

from __future__ import annotations

import contextlib
import logging

from PySide6.QtCore import QObject, Signal


class LogBridge(QObject):
    record = Signal(int, str)  # level, formatted message

    def __init__(self, level: int = logging.INFO, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.handler = _Handler(self)
        self.handler.setLevel(level)
        self.handler.setFormatter(
            logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s", "%H:%M:%S")
        )

    def install(self, logger: logging.Logger | None = None) -> None:
        (logger or logging.getLogger()).addHandler(self.handler)

    def uninstall(self, logger: logging.Logger | None = None) -> None:
        (logger or logging.getLogger()).removeHandler(self.handler)


class _Handler(logging.Handler):
    def __init__(self, bridge: LogBridge) -> None:
        super().__init__()
        self._bridge = bridge

    def emit(self, record: logging.LogRecord) -> None:
        with contextlib.suppress(RuntimeError):  # the bridge is gone (shutdown)
            self._bridge.record.emit(record.levelno, self.format(record))
