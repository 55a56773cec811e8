"""The live view's obstacles and deferred parts, and the needs-operator dialog."""

from __future__ import annotations

import numpy as np
from PySide6.QtGui import QImage, QPainter

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.grasp_room import LeftReason, RoomSettings
from sorter_gui.cell.job_looks import Looker, left_parts
from sorter_gui.domain.arm import ArmLimits
from sorter_gui.hardware.camera import Frame
from sorter_gui.planning.grasp_clearance import JawGeometry
from sorter_gui.vision.detection import Detection
from sorter_gui.widgets.needs_operator import NeedsOperatorDialog, left_line
from sorter_gui.widgets.room_overlay import OBSTACLE, RoomLayer, marks_of

# 10 px per mm, the image's origin at table (200, -30) mm
MAPPING = PlanarMapping(np.array([[0.1, 0.0, 200.0], [0.0, 0.1, -30.0], [0.0, 0.0, 1.0]]))
ROOM = RoomSettings(JawGeometry(), ArmLimits(), operating_score=0.5, foreground=False)
BINS = {"stabilivolt": (150.0, 160.0, -20.0)}


def looked():
    pair = [  # two parts 2.5 mm wide side by side, 0.5 mm apart (axes 3 mm apart)
        Detection((100, 290, 220, 315), 0, 0, 0.9, 0.0),
        Detection((100, 320, 220, 345), 0, 0, 0.9, 0.0),
    ]
    stranger = Detection((400, 300, 460, 360), 0, 0, 0.3, 0.0)  # below the operating score
    looker = Looker(MAPPING, BINS, -50.0, ("stabilivolt",), ROOM)
    return looker.look([*pair, stranger], np.zeros((600, 800, 3), np.uint8), "r0p")


def test_the_layer_marks_obstacles_and_deferred_parts_in_their_own_style(qtbot) -> None:
    look = looked()
    assert [p.reason for p in look.parts] == [LeftReason.BLOCKED, LeftReason.BLOCKED]
    assert len(look.strangers) == 1 and "operating score" in look.strangers[0].why
    marks = marks_of(look)
    assert [m.obstacle for m in marks] == [True, False, False]
    assert marks[0].label == OBSTACLE and marks[1].label == "r0p1: blocked"
    layer = RoomLayer()
    layer.set_frame_size(800, 600)
    layer.on_job_looked(0, None, look)
    image = QImage(800, 600, QImage.Format.Format_RGB32)
    image.fill(0)
    painter = QPainter(image)
    layer.paint(painter, None)  # type: ignore[arg-type]
    painter.end()
    grey = image.pixelColor(400, 330)  # the stranger's outline, left edge
    assert grey.red() == grey.green() == grey.blue() and grey.red() > 100


def test_the_needs_operator_dialog_shows_each_part_left_and_why(qtbot) -> None:
    look = looked()
    left = left_parts(look)
    frame = Frame(np.zeros((600, 800, 3), np.uint8), 7, 0.0)
    dialog = NeedsOperatorDialog(frame, left)
    qtbot.addWidget(dialog)
    assert dialog.list.count() == 2
    assert dialog.list.item(0).text() == left_line(left[0])
    assert "blocked" in dialog.list.item(0).text() and "r0p2" in dialog.list.item(0).text()
    assert not dialog.image_label.pixmap().isNull()
