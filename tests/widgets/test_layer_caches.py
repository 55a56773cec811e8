"""The live view's overlay layers are painted once into their caches, not with every frame."""

from __future__ import annotations

from collections import Counter

import numpy as np
from PySide6.QtGui import QPixmapCache

from sorter_gui.cell.frames import Preview
from sorter_gui.vision.detection import Detection
from sorter_gui.widgets.live_view import LiveView
from sorter_gui.widgets.overlays import DetectionLayer, PlanLayer, PlannedPick
from sorter_gui.widgets.room_overlay import Marked, RoomLayer


def test_new_frames_under_the_layers_do_not_paint_them_again(qtbot, qapp, monkeypatch) -> None:
    """At a window's size (1000x800) the three layers' device caches outgrow Qt's default
    10 MB pixmap cache; unless the view makes room, every frame paints all three again."""
    QPixmapCache.setCacheLimit(10240)  # Qt's default, whatever an earlier test left
    painted: Counter[str] = Counter()
    for layer in (DetectionLayer, PlanLayer, RoomLayer):

        def counted(self, *args, _paint=layer.paint, _name=layer.__name__):  # type: ignore[no-untyped-def]
            painted[_name] += 1
            return _paint(self, *args)

        monkeypatch.setattr(layer, "paint", counted)
    view = LiveView()
    qtbot.addWidget(view)
    view.resize(1000, 800)
    view.show()
    view.detection_layer.set_detections(
        [
            Detection((300.0 + 150 * i, 400.0, 380.0 + 150 * i, 430.0), i % 3, 0, 0.9)
            for i in range(8)
        ]
    )
    view.plan_layer.set_bins({"stabilivolt": (-300.0, 500.0), "drcode": (1200.0, 1800.0)}, 40.0)
    view.plan_layer.set_plan(
        (100.0, 100.0), [PlannedPick(1, "r0p1", "drcode", (340.0, 415.0), (1200.0, 1800.0))]
    )
    view.room_layer.marks = [
        Marked(((900.0, 900.0), (960.0, 900.0), (960.0, 960.0)), "obstacle", True)
    ]
    image = np.zeros((820, 979, 3), np.uint8)

    def show(frame_id: int) -> None:
        view.set_preview(Preview(image, 0.4, frame_id, 0.0, 2448, 2050))
        view._show_pending()
        qapp.processEvents()

    for i in range(3):  # the first paints fill the caches
        show(i)
    assert set(painted) == {"DetectionLayer", "PlanLayer", "RoomLayer"}
    painted.clear()
    for i in range(3, 13):
        show(i)
    assert view.frames_shown == 13
    assert not painted, painted
