"""Teach > Label: the captured frames, one at a time in the oriented-box editor.

Keys besides the editor's own: PgDown / PgUp next and previous image, C marks "every part
labelled" (and accepts the pre-labels), A accepts all pre-labels, Ctrl+Z / Ctrl+Shift+Z undo
and redo. Import and export go through the label formats of ``sorter-dataset``.
"""

from __future__ import annotations

import logging
from pathlib import Path

from PySide6.QtCore import Qt, Signal, Slot
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.teach.build import BuildError, export_project, import_into_project
from sorter_gui.teach.captures import CapturedFrame, CaptureFolder
from sorter_gui.teach.labels import ImageLabels, LabelFileError, LabelStore
from sorter_gui.vision.formats.convert import EXPORT_FORMATS, IMPORT_FORMATS
from sorter_gui.widgets.modeless import show_modeless
from sorter_gui.widgets.teach.catalogue_model import CatalogueModel
from sorter_gui.widgets.teach.label_editor import LabelEditor
from sorter_gui.widgets.teach.label_view import image_pixmap

log = logging.getLogger(__name__)


class LabelPage(QWidget):
    labels_changed = Signal()

    def __init__(self, folder: CaptureFolder, store: LabelStore, model: CatalogueModel) -> None:
        super().__init__()
        self.folder, self.store, self.model = folder, store, model
        self.frames: list[CapturedFrame] = []
        self.index = -1
        self.editor = LabelEditor(store)
        self.list = QListWidget()
        self.part = QComboBox()
        self.keys_hint = QLabel()
        self.complete = QCheckBox("Every part labelled (C)")
        self.accept_button = QPushButton("Accept pre-labels (A)")
        self.prev_button = QPushButton("◀ Previous")
        self.next_button = QPushButton("Next ▶")
        self.import_format = QComboBox()
        self.import_format.addItems(["auto", *IMPORT_FORMATS])
        self.import_button = QPushButton("Import…")
        self.export_format = QComboBox()
        self.export_format.addItems(list(EXPORT_FORMATS))
        self.export_button = QPushButton("Export…")
        self.status = QLabel()
        undo, redo = QPushButton("Undo"), QPushButton("Redo")
        undo.clicked.connect(self.editor.undo_action.trigger)
        redo.clicked.connect(self.editor.redo_action.trigger)

        bar = QHBoxLayout()
        for w in (self.prev_button, self.next_button, QLabel("part"), self.part):
            bar.addWidget(w)
        bar.addWidget(self.keys_hint, 1)
        for w in (self.accept_button, self.complete, undo, redo):
            bar.addWidget(w)
        files = QHBoxLayout()
        for w in (self.import_format, self.import_button, self.export_format, self.export_button):
            files.addWidget(w)
        files.addWidget(self.status, 1)
        centre = QWidget()
        lay = QVBoxLayout(centre)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addLayout(bar)
        lay.addWidget(self.editor, 1)
        lay.addLayout(files)
        self.side = QSplitter(Qt.Orientation.Vertical)
        self.side.addWidget(self.list)
        split = QSplitter()
        split.addWidget(self.side)
        split.addWidget(centre)
        split.setSizes([220, 1000])
        QVBoxLayout(self).addWidget(split)

        self.list.currentRowChanged.connect(self.show_image)
        self.part.currentTextChanged.connect(self._part_picked)
        self.editor.view.part_chosen.connect(self.part.setCurrentText)
        self.editor.changed.connect(self._on_changed)
        self.editor.save_failed.connect(self.status.setText)
        self.editor.view.message.connect(self.status.setText)
        self.complete.clicked.connect(self.editor.set_complete)
        self.accept_button.clicked.connect(self.editor.accept_all)
        self.prev_button.clicked.connect(lambda: self.step(-1))
        self.next_button.clicked.connect(lambda: self.step(1))
        self.import_button.clicked.connect(self._choose_import)
        self.export_button.clicked.connect(self._choose_export)
        self.editor.view.page_key.connect(self.on_key)
        model.changed.connect(lambda _c: self.set_parts())
        self.set_parts()
        self.reload()

    # --- parts ------------------------------------------------------------------------------
    def set_parts(self) -> None:
        names = self.model.names
        self.part.blockSignals(True)
        self.part.clear()
        self.part.addItems(names)
        self.part.blockSignals(False)
        self.editor.view.set_parts(names, self.model.colors())
        if self.editor.view.new_part:
            self.part.setCurrentText(self.editor.view.new_part)
        self.keys_hint.setText("  ".join(f"{i + 1} {n}" for i, n in enumerate(names[:9])))
        if self.editor.labels is not None:  # a rename reached the file: show it
            self._open_current()

    @Slot(str)
    def on_key(self, what: str) -> None:
        if what in ("next", "previous"):
            self.step(1 if what == "next" else -1)
        elif what == "complete":
            self.editor.set_complete(not self.complete.isChecked())
        elif what == "accept all":
            self.editor.accept_all()

    def _part_picked(self, name: str) -> None:
        if name:
            self.editor.view.new_part = name

    # --- images -----------------------------------------------------------------------------
    def reload(self) -> None:
        """Re-read the captures (new frames, an import)."""
        current = self.frames[self.index].image if 0 <= self.index < len(self.frames) else None
        self.frames = self.folder.frames()
        self.list.blockSignals(True)
        self.list.clear()
        for frame in self.frames:
            item = QListWidgetItem()
            self.list.addItem(item)
            self._describe(item, self._labels_of(frame))
        self.list.blockSignals(False)
        names = [f.image for f in self.frames]
        if current in names:
            self.index = names.index(current)
            self.list.setCurrentRow(self.index)
        elif self.frames and self.index < 0:
            self.list.setCurrentRow(0)

    def add_frame(self, frame: CapturedFrame) -> None:
        self.frames.append(frame)
        item = QListWidgetItem()
        self.list.addItem(item)
        self._describe(item, self._labels_of(frame))
        if self.index < 0:
            self.list.setCurrentRow(0)

    def _labels_of(self, frame: CapturedFrame) -> ImageLabels | None:
        try:
            return self.store.load(frame.image, frame.width, frame.height)
        except LabelFileError as exc:
            log.error("%s", exc)
            return None

    def _describe(self, item: QListWidgetItem, labels: ImageLabels | None) -> None:
        row = self.list.row(item)
        stem = self.frames[row].stem if 0 <= row < len(self.frames) else ""
        item.setToolTip(stem)
        short = stem.rsplit("_", 1)[-1]  # the frame's number
        if labels is None:
            item.setText(f"!  {short}  unreadable labels")
            return
        mark = "✓" if labels.complete else "·"
        pending = f", {labels.pending} to check" if labels.pending else ""
        item.setText(f"{mark}  {short}  {len(labels.boxes)} boxes{pending}")

    @Slot(int)
    def show_image(self, row: int) -> None:
        if not 0 <= row < len(self.frames):
            return
        self.index = row
        self._open_current()

    def _open_current(self) -> None:
        frame = self.frames[self.index]
        labels = self._labels_of(frame)
        if labels is None:
            self.status.setText(f"{frame.image}: its label file cannot be read")
            return
        try:
            pixmap = image_pixmap(self.folder.read(frame))
        except ValueError as exc:
            self.status.setText(str(exc))
            return
        self.editor.open(pixmap, labels)
        self._sync(labels)

    def add_side(self, widget: QWidget) -> None:
        """Another tool below the image list (Teach's proposals)."""
        self.side.addWidget(widget)

    @Slot(str)
    def open_image(self, image: str) -> bool:
        """Show the capture ``image`` (its name under the captures folder)."""
        names = [f.image for f in self.frames]
        if image not in names:
            self.reload()
            names = [f.image for f in self.frames]
        if image not in names:
            self.status.setText(f"{image}: no longer among the captures")
            return False
        self.list.setCurrentRow(names.index(image))
        return True

    def step(self, by: int) -> None:
        if self.frames:
            self.list.setCurrentRow(max(0, min(len(self.frames) - 1, self.index + by)))

    @Slot(object)
    def _on_changed(self, labels: ImageLabels) -> None:
        self._sync(labels)
        item = self.list.item(self.index)
        if item is not None:
            self._describe(item, labels)
        self.labels_changed.emit()

    def _sync(self, labels: ImageLabels) -> None:
        self.complete.setChecked(labels.complete)
        self.accept_button.setEnabled(labels.pending > 0)

    # --- other tools' formats ----------------------------------------------------------------
    def _choose_folder(self, caption: str, then) -> None:
        dialog = QFileDialog(self, caption)
        dialog.setFileMode(QFileDialog.FileMode.Directory)
        dialog.setOption(QFileDialog.Option.ShowDirsOnly)
        dialog.fileSelected.connect(lambda path: then(Path(path)))
        dialog.finished.connect(dialog.deleteLater)
        show_modeless(dialog)

    def _choose_import(self) -> None:
        self._choose_folder(
            "Import labels from",
            lambda p: self.import_from(p, self.import_format.currentText()),
        )

    def _choose_export(self) -> None:
        self._choose_folder(
            "Export labels into (an empty folder)",
            lambda p: self.export_to(p, self.export_format.currentText()),
        )

    def import_from(self, source: Path, fmt: str = "auto") -> bool:
        try:
            done = import_into_project(source, fmt, self.folder, self.store)
        except (ValueError, OSError) as exc:  # LabelError, DatasetError: one clear message
            self.status.setText(f"import refused: {str(exc).splitlines()[0]}")
            return False
        for name in done.parts:
            if name not in self.model.catalogue:
                self.model.add(name)
        self.status.setText(f"imported {done.images} images, {done.boxes} boxes from {source}")
        self.reload()
        return True

    def export_to(self, out: Path, fmt: str) -> bool:
        try:
            notes = export_project(self.folder, self.store, self.model.names, fmt, out)
        except (BuildError, ValueError, OSError) as exc:
            self.status.setText(f"export refused: {str(exc).splitlines()[0]}")
            return False
        self.status.setText(f"exported to {out}" + (f" ({'; '.join(notes)})" if notes else ""))
        return True

    def stop(self) -> None:
        self.editor.flush()
