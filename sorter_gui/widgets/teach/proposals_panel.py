"""Teach > Label: "Propose next photos": the unlabelled captures ranked by how unsure the cell's
current detector is about them (score and reason each), scored off the window's thread; a
double click (or **Open**) opens the photo in the editor."""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal, Slot
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.teach_proposals import ProposalService
from sorter_gui.teach.captures import CaptureFolder
from sorter_gui.teach.labels import LabelStore
from sorter_gui.teach.proposals import Proposal, unlabelled


class ProposalsPanel(QWidget):
    open_image = Signal(str)  # the capture's image name

    def __init__(self, service: ProposalService, folder: CaptureFolder, store: LabelStore) -> None:
        super().__init__()
        self.service, self.folder, self.store = service, folder, store
        self.proposals: list[Proposal] = []
        self.propose_button = QPushButton("Propose next photos")
        self.propose_button.setToolTip(
            "rank the unlabelled captures by how unsure the current model is about them"
        )
        self.open_button = QPushButton("Open")
        self.open_button.setEnabled(False)
        self.list = QListWidget()
        self.status = QLabel("")
        self.status.setWordWrap(True)
        buttons = QHBoxLayout()
        buttons.addWidget(self.propose_button, 1)
        buttons.addWidget(self.open_button)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addLayout(buttons)
        lay.addWidget(self.status)
        lay.addWidget(self.list, 1)

        self.propose_button.clicked.connect(self.propose)
        self.open_button.clicked.connect(self._open_selected)
        self.list.itemDoubleClicked.connect(lambda _item: self._open_selected())
        self.list.currentRowChanged.connect(lambda row: self.open_button.setEnabled(row >= 0))
        service.progress.connect(self._progress)
        service.finished.connect(self._ranked)
        service.error.connect(self._failed)

    @Slot()
    def propose(self) -> bool:
        frames = unlabelled(self.folder, self.store)
        if not frames:
            self.status.setText("every capture is labelled: nothing to propose")
            return False
        if not self.service.start(frames):
            self.status.setText("still ranking the previous request")
            return False
        self.propose_button.setEnabled(False)
        self.status.setText(f"scoring {len(frames)} unlabelled photos…")
        return True

    @Slot(int, int)
    def _progress(self, done: int, total: int) -> None:
        self.status.setText(f"scoring unlabelled photos: {done} of {total}")

    @Slot(object)
    def _ranked(self, ranked: list[Proposal]) -> None:
        self.propose_button.setEnabled(True)
        self.proposals = list(ranked)
        self.list.clear()
        for p in self.proposals:
            u = p.uncertainty
            item = QListWidgetItem(f"{u.score:5.2f}  {p.frame.stem.rsplit('_', 1)[-1]}  {u.reason}")
            item.setToolTip(f"{p.frame.image}: {u.reason}")
            item.setData(Qt.ItemDataRole.UserRole, p.frame.image)
            self.list.addItem(item)
        self.status.setText(
            f"{len(self.proposals)} unlabelled photos, most uncertain first: label the top ones"
        )

    @Slot(str)
    def _failed(self, message: str) -> None:
        self.propose_button.setEnabled(True)
        self.status.setText(message)

    def _open_selected(self) -> None:
        item = self.list.currentItem()
        if item is not None:
            self.open_image.emit(str(item.data(Qt.ItemDataRole.UserRole)))
