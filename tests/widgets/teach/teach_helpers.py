"""Driving the Teach workspace as an engineer would: mouse and keys on the real widgets."""

from __future__ import annotations

import time

from PySide6.QtCore import QPointF, Qt

from sorter_gui.teach.labels import LabelBox


def ms(seconds: float) -> int:
    return int(seconds * 1000)


def frame_timeout(config) -> int:
    return ms(30 / config.camera.fps + 10)


def open_teach(qtbot, window, config):
    workspace = window.modes.widget("Teach")
    window.modes.set_mode("Teach")
    qtbot.waitUntil(
        lambda: window.services.camera.latest.latest() is not None, timeout=frame_timeout(config)
    )
    return workspace


def capture(qtbot, workspace, config) -> None:
    """Click Capture once a frame newer than now has come, and wait until it is written."""
    camera = workspace.services.camera
    after = time.monotonic()
    qtbot.waitUntil(
        lambda: camera.latest.latest().timestamp_s > after, timeout=frame_timeout(config)
    )
    with qtbot.waitSignal(workspace.capture.saved, timeout=30_000):
        qtbot.mouseClick(workspace.capture_page.capture_button, Qt.MouseButton.LeftButton)


def capture_tables(qtbot, workspace, config, count: int) -> None:
    """Capture ``count`` frames from the Capture page, the table shuffled between them."""
    workspace.page("Capture")
    for i in range(count):
        if i:
            qtbot.mouseClick(workspace.capture_page.shuffle_button, Qt.MouseButton.LeftButton)
        capture(qtbot, workspace, config)


def drag(qtbot, view, a, b, steps: int = 4) -> None:
    """A left-button drag from scene point a to b on the label view."""
    vp = view.viewport()

    def at(x: float, y: float):
        return view.mapFromScene(QPointF(x, y))

    qtbot.mousePress(vp, Qt.MouseButton.LeftButton, pos=at(*a))
    for i in range(1, steps + 1):
        qtbot.mouseMove(vp, at(a[0] + (b[0] - a[0]) * i / steps, a[1] + (b[1] - a[1]) * i / steps))
    qtbot.mouseRelease(vp, Qt.MouseButton.LeftButton, pos=at(*b))


def redraw_by_hand(qtbot, view, box: LabelBox, parts: list[str]) -> None:
    """Delete a box with the keyboard and draw it again, zoomed in on it (a part may be a few
    pixels wide): a drag for its size, a number key for its part, the rotate keys for its
    angle; then back to the whole image."""
    view.select(box.id)
    qtbot.keyClick(view, Qt.Key.Key_Delete)
    r = box.rbox
    for _ in range(6):
        qtbot.keyClick(view, Qt.Key.Key_Plus)
    view.centerOn(r.cx, r.cy)
    drag(qtbot, view, (r.cx - r.w / 2, r.cy - r.h / 2), (r.cx + r.w / 2, r.cy + r.h / 2))
    qtbot.keyClick(view, getattr(Qt.Key, f"Key_{parts.index(box.part) + 1}"))
    coarse, fine = divmod(round(r.angle), 5)
    for _ in range(coarse):
        qtbot.keyClick(view, Qt.Key.Key_BracketLeft)
    for _ in range(fine):
        qtbot.keyClick(view, Qt.Key.Key_BraceLeft)
    qtbot.keyClick(view, Qt.Key.Key_F)


def labelled_project(root, n: int = 3):
    """A teach project of ``n`` 320x240 frames, each with two complete labels."""
    import numpy as np

    from sorter_gui.teach.captures import CaptureFolder
    from sorter_gui.teach.labels import ImageLabels, LabelStore
    from sorter_gui.teach.project import TeachProject
    from sorter_gui.vision.formats.rbox import RBox

    project = TeachProject(root)
    folder, store = CaptureFolder(project), LabelStore(project.captures)
    rng = np.random.default_rng(1)
    for i in range(n):
        frame = folder.save(rng.integers(0, 255, (240, 320, 3), dtype=np.uint8), {})
        boxes = (
            LabelBox(1, "stabilivolt", RBox.make(80, 60 + 10 * i, 60, 16, 30.0)),
            LabelBox(2, "drcode", RBox.make(220, 150, 30, 20, 100.0)),
        )
        store.save(ImageLabels(frame.image, 320, 240, boxes, complete=True))
    return project, folder, store
