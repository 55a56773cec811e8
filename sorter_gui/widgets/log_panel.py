"""The log panel: the application's log records, newest at the bottom, warnings coloured."""

from __future__ import annotations

import html
import logging

from PySide6.QtCore import Slot
from PySide6.QtWidgets import QPlainTextEdit, QWidget


class LogPanel(QPlainTextEdit):
    def __init__(self, parent: QWidget | None = None, max_lines: int = 2000) -> None:
        super().__init__(parent)
        self.setReadOnly(True)
        self.setMaximumBlockCount(max_lines)
        self.lines = 0

    @Slot(int, str)
    def append_record(self, level: int, text: str) -> None:
        color = (
            "#c00000" if level >= logging.ERROR else "#b06000" if level >= logging.WARNING else None
        )
        escaped = html.escape(text)
        self.appendHtml(f'<span style="color:{color}">{escaped}</span>' if color else escaped)
        self.lines += 1
