"""What a job left for a person: the frame with each part left marked, and the list of them
with why (covered, blocked, stranger in the way, out of reach, unseen, missed). Non-modal."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from PySide6.QtCore import QRectF, Qt
from PySide6.QtGui import QColor, QImage, QPainter, QPen, QPixmap
from PySide6.QtWidgets import QDialog, QLabel, QListWidget, QVBoxLayout, QWidget

from sorter_gui.hardware.camera import Frame

MARK = QColor(255, 160, 60)


def marked_frame(frame: Frame, left: Sequence[dict[str, Any]]) -> QImage:
    """The frame (BGR) with a box and the reason at each part left."""
    img = frame.image
    h, w = img.shape[:2]
    image = QImage(img.data, w, h, img.strides[0], QImage.Format.Format_BGR888).copy()
    painter = QPainter(image)
    scale = max(1.0, w / 640)
    pen = QPen(MARK, 2 * scale)
    painter.setPen(pen)
    font = painter.font()
    font.setPixelSize(int(12 * scale))
    painter.setFont(font)
    for entry in left:
        x0, y0, x1, y1 = entry["box"]
        painter.drawRect(QRectF(x0, y0, x1 - x0, y1 - y0))
        painter.drawText(int(x0), int(y0 - 3 * scale), f"{entry['id']}: {entry['reason']}")
    painter.end()
    return image


def left_line(entry: dict[str, Any]) -> str:
    by = f" (by {entry['by']})" if entry.get("by") else ""
    return (
        f"{entry['id']} {entry['part']} at ({entry['x_mm']:.1f}, {entry['y_mm']:.1f}) mm: "
        f"{entry['reason']}{by}"
    )


class NeedsOperatorDialog(QDialog):
    def __init__(
        self, frame: Frame, left: Sequence[dict[str, Any]], parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("Job needs an operator")
        self.setModal(False)
        layout = QVBoxLayout(self)
        layout.addWidget(QLabel(f"{len(left)} part(s) left on the table, each with why:"))
        self.image_label = QLabel()
        pixmap = QPixmap.fromImage(marked_frame(frame, left))
        self.image_label.setPixmap(
            pixmap.scaledToWidth(
                min(960, pixmap.width()), Qt.TransformationMode.SmoothTransformation
            )
        )
        layout.addWidget(self.image_label)
        self.list = QListWidget()
        self.list.addItems([left_line(e) for e in left])
        layout.addWidget(self.list)
