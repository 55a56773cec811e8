"""Teach > Catalogue: add, rename, remove parts; each part's colour and bin.

A bin is typed into the table, or clicked in the live view (through the cell's calibration),
or taken from the arm's pose after jogging it there (the jog pad on this page).
"""

from __future__ import annotations

import logging

from PySide6.QtCore import Qt, Slot
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QColorDialog,
    QDoubleSpinBox,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMessageBox,
    QPushButton,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.services import CellServices
from sorter_gui.domain.arm import ArmLimits, Pose
from sorter_gui.domain.catalogue import rgb_to_hex
from sorter_gui.teach.catalogue import TeachCatalogue
from sorter_gui.widgets.modeless import show_modeless
from sorter_gui.widgets.teach.catalogue_model import CatalogueModel
from sorter_gui.widgets.teach.picker_view import PickerView

log = logging.getLogger(__name__)
COLUMNS = ("Part", "Colour", "Bin x (mm)", "Bin y (mm)", "Bin z (mm)")
DEFAULT_BIN_Z = -20.0


class CataloguePage(QWidget):
    def __init__(self, services: CellServices, model: CatalogueModel) -> None:
        super().__init__()
        self.services = services
        self.model = model
        self.limits = ArmLimits()
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.new_name = QLineEdit(placeholderText="new part name")
        self.add_button = QPushButton("Add part")
        self.remove_button = QPushButton("Remove part")
        self.colour_button = QPushButton("Colour…")
        self.click_bin_button = QPushButton("Bin: click it in the view")
        self.pose_bin_button = QPushButton("Bin: take the arm's pose")
        self.status = QLabel()
        self.status.setWordWrap(True)
        self.hint = QLabel()
        self.view = PickerView(services.camera)
        self.confirm_box: QMessageBox | None = None

        edit_row = QHBoxLayout()
        for w in (self.new_name, self.add_button, self.remove_button, self.colour_button):
            edit_row.addWidget(w)
        bin_row = QHBoxLayout()
        bin_row.addWidget(self.click_bin_button)
        bin_row.addWidget(self.pose_bin_button)
        left = QWidget()
        lay = QVBoxLayout(left)
        lay.addLayout(edit_row)
        lay.addWidget(self.table, 1)
        lay.addLayout(bin_row)
        lay.addWidget(self._jog_pad())
        lay.addWidget(self.hint)
        lay.addWidget(self.status)
        split = QSplitter()
        split.addWidget(left)
        split.addWidget(self.view)
        split.setSizes([500, 700])
        outer = QVBoxLayout(self)
        outer.addWidget(split)

        self.add_button.clicked.connect(self._add)
        self.new_name.returnPressed.connect(self._add)
        self.remove_button.clicked.connect(self.remove_selected)
        self.colour_button.clicked.connect(self._pick_colour)
        self.click_bin_button.clicked.connect(self._arm_click)
        self.pose_bin_button.clicked.connect(self.bin_from_pose)
        self.view.picked.connect(self.bin_from_pixel)
        self.table.itemChanged.connect(self._cell_edited)
        model.changed.connect(self.refresh)
        model.refused.connect(self.say)
        self.refresh(model.catalogue)
        if model.load_error:
            self.say(model.load_error)

    def _jog_pad(self) -> QGroupBox:
        box = QGroupBox("Jog the arm to a bin")
        grid = QGridLayout(box)
        self.jog_enable = QPushButton("Enable arm control")
        self.jog_enable.setCheckable(True)
        self.jog_enable.toggled.connect(self.services.arm.set_control_enabled)
        self.services.arm.control_changed.connect(self.jog_enable.setChecked)
        grid.addWidget(self.jog_enable, 0, 0, 1, 3)
        self.jog_step = QDoubleSpinBox(minimum=0.5, maximum=50.0, value=10.0, suffix=" mm")
        self.jog_buttons: dict[str, QPushButton] = {}
        for col, axis in enumerate("xyz"):
            for row, sign in enumerate((1, -1)):
                name = f"{axis}{'+' if sign > 0 else '-'}"
                button = QPushButton(name.upper())
                button.clicked.connect(lambda _=False, a=axis, s=sign: self._jog(a, s))
                self.jog_buttons[name] = button
                grid.addWidget(button, 1 + row, col)
        grid.addWidget(QLabel("step"), 3, 0)
        grid.addWidget(self.jog_step, 3, 1, 1, 2)
        return box

    def _jog(self, axis: str, sign: int) -> None:
        d = sign * self.jog_step.value()
        self.services.arm.jog(*{"x": (d, 0, 0, 0), "y": (0, d, 0, 0), "z": (0, 0, d, 0)}[axis])

    # --- the table ------------------------------------------------------------------------
    @Slot(object)
    def refresh(self, catalogue: TeachCatalogue) -> None:
        self.table.blockSignals(True)
        current = self.selected_part()
        self.table.setRowCount(len(catalogue))
        for row, part in enumerate(catalogue):
            name = QTableWidgetItem(part.name)
            name.setData(Qt.ItemDataRole.UserRole, part.name)
            self.table.setItem(row, 0, name)
            swatch = QTableWidgetItem(rgb_to_hex(part.rgb))
            swatch.setBackground(QColor(*part.rgb))
            swatch.setFlags(swatch.flags() & ~Qt.ItemFlag.ItemIsEditable)
            self.table.setItem(row, 1, swatch)
            for col in range(3):
                value = "" if part.bin_mm is None else f"{part.bin_mm[col]:.1f}"
                self.table.setItem(row, 2 + col, QTableWidgetItem(value))
            if part.name == current:
                self.table.selectRow(row)
        self.table.blockSignals(False)
        missing = catalogue.without_bin()
        self.hint.setText(
            f"no bin yet for {', '.join(missing)}" if missing else "every part has a bin"
        )

    def selected_part(self) -> str | None:
        row = self.table.currentRow()
        item = self.table.item(row, 0) if row >= 0 else None
        return None if item is None else item.data(Qt.ItemDataRole.UserRole)

    def select_part(self, name: str) -> None:
        for row in range(self.table.rowCount()):
            if self.table.item(row, 0).data(Qt.ItemDataRole.UserRole) == name:
                self.table.setCurrentCell(row, 0)

    def say(self, text: str) -> None:
        self.status.setText(text)

    @Slot(object)
    def _cell_edited(self, item: QTableWidgetItem) -> None:
        row, col = item.row(), item.column()
        name = self.table.item(row, 0).data(Qt.ItemDataRole.UserRole)
        if col == 0:
            self.model.rename(name, item.text().strip())
            return
        texts = [self.table.item(row, c).text().strip() for c in (2, 3, 4)]
        if not any(texts):
            self.model.set_bin(name, None)
            return
        if not (texts[0] and texts[1]):
            return  # typing one coordinate after the other: wait for both
        try:
            x, y = float(texts[0]), float(texts[1])
            z = float(texts[2]) if texts[2] else DEFAULT_BIN_Z
        except ValueError:
            self.say(f"bin of {name}: expected numbers in millimetres for x and y (z optional)")
            self.refresh(self.model.catalogue)
            return
        self.set_bin(name, (x, y, z))

    def set_bin(self, name: str, bin_mm: tuple[float, float, float]) -> bool:
        why = self.limits.violation(Pose(*bin_mm))
        if why:
            self.say(f"bin of {name} refused: out of the arm's reach ({why})")
            self.refresh(self.model.catalogue)
            return False
        ok = self.model.set_bin(name, bin_mm)
        if ok:
            self.say(f"bin of {name}: x {bin_mm[0]:.1f}, y {bin_mm[1]:.1f}, z {bin_mm[2]:.1f} mm")
        return ok

    # --- editing ----------------------------------------------------------------------------
    @Slot()
    def _add(self) -> None:
        name = self.new_name.text().strip()
        if self.model.add(name):
            self.new_name.clear()
            self.select_part(name)
            self.say(f"added {name}: give it a bin")

    @Slot()
    def remove_selected(self) -> None:
        name = self.selected_part()
        if name is None:
            self.say("select a part to remove")
            return
        used = self.model.labels_using(name)
        if not used:
            self.model.remove(name)
            return
        box = QMessageBox(
            QMessageBox.Icon.Question,
            "Remove part",
            f"{used} label(s) are {name}. Remove the part and its labels?",
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
            self,
        )
        box.finished.connect(lambda r: self._confirmed_remove(name, r, box))
        self.confirm_box = box
        show_modeless(box)

    def _confirmed_remove(self, name: str, result: int, box: QMessageBox) -> None:
        if result == QMessageBox.StandardButton.Yes:
            self.model.remove(name)
        self.confirm_box = None
        box.deleteLater()

    @Slot()
    def _pick_colour(self) -> None:
        name = self.selected_part()
        if name is None:
            self.say("select a part first")
            return
        dialog = QColorDialog(QColor(*self.model.catalogue.part(name).rgb), self)
        dialog.colorSelected.connect(
            lambda c: self.model.set_colour(name, (c.red(), c.green(), c.blue()))
        )
        dialog.finished.connect(dialog.deleteLater)
        show_modeless(dialog)

    # --- bins from the cell ---------------------------------------------------------------------
    def _arm_click(self) -> None:
        if self.selected_part() is None:
            self.say("select a part first, then click its bin in the view")
            return
        self.view.arm(True)
        self.say("click the bin in the live view")

    @Slot(float, float)
    def bin_from_pixel(self, u: float, v: float) -> None:
        name = self.selected_part()
        if name is None:
            return
        x, y = (float(c) for c in self.services.parts.mapping.pixel_to_table([[u, v]])[0])
        old = self.model.catalogue.part(name).bin_mm
        self.set_bin(name, (x, y, old[2] if old else DEFAULT_BIN_Z))

    @Slot()
    def bin_from_pose(self) -> None:
        name = self.selected_part()
        pose = self.services.arm.last_pose
        if name is None or pose is None:
            self.say("select a part, and connect the arm" if pose is None else "select a part")
            return
        self.set_bin(name, (pose.x, pose.y, pose.z))

    def stop(self) -> None:
        self.view.stop()
