"""The window's Local / Remote switch for the line's OPC UA commands (shown only while the
server runs). Local, the default at every start: the line can read the cell and Stop or
E-STOP it, never start or move it."""

from __future__ import annotations

from PySide6.QtCore import Signal, Slot
from PySide6.QtWidgets import QPushButton, QWidget

from sorter_gui.cell.remote import CellTracker, ControlMode


class RemoteToggle(QPushButton):
    _mode = Signal(str)  # from any thread, queued to the GUI thread

    def __init__(self, tracker: CellTracker, endpoint: str, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.tracker = tracker
        self.setCheckable(True)
        self.setToolTip(
            f"OPC UA server on {endpoint}. Remote: the line may start, pause and resume jobs; "
            "Local: only Stop and E-STOP from the line."
        )
        self._mode.connect(self._show)
        tracker.feed.mode_changed.connect(self._on_mode)
        self.toggled.connect(self._switch)
        self._show(str(tracker.mode))

    def _on_mode(self, mode: str, _who: str) -> None:
        self._mode.emit(mode)

    @Slot(str)
    def _show(self, mode: str) -> None:
        remote = mode == ControlMode.REMOTE
        self.blockSignals(True)
        self.setChecked(remote)
        self.blockSignals(False)
        self.setText("Remote" if remote else "Local")

    @Slot(bool)
    def _switch(self, remote: bool) -> None:
        self.tracker.set_mode(ControlMode.REMOTE if remote else ControlMode.LOCAL, "the window")
        self._show(str(self.tracker.mode))

    def disconnect_feed(self) -> None:
        self.tracker.feed.mode_changed.disconnect(self._on_mode)
