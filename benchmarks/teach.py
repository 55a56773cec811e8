"""The Teach workspace under load; prints markdown tables.

    .venv/bin/python benchmarks/teach.py [--boxes 200] [--seconds 20] [--capture-seconds 15]

The real window (offscreen) on the simulated cell, its camera delivering 2448x2050 frames at
17 fps throughout. Measured:

1. Label editor: 200 oriented boxes on a 2448x2050 frame, driven by synthetic mouse and key
   events at a person's pace (drags of boxes, corners and the rotation handle with a mouse
   move every 16 ms, rotate / nudge / part keys, undo and redo, zoom and pan). Every edit is
   written to the label file before the next event, as in use. Event-loop lag: how late a
   zero-timer posted every 2 ms runs (as benchmarks/gui.py measures it); time per event.
2. Capture: frames saved per second when each capture is started as soon as the previous one
   is written (the newest frame each time), PNG and JPEG, with and without pre-labelling by
   the cell's detector, and the camera's own rate meanwhile.

The camera shows the kind table (``[sim] table = "apart"``, not the simulated cell's hostile
default), so the frames (and what they cost to encode and pre-label) compare with earlier rounds'.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np
from PySide6.QtCore import QEventLoop, QPointF, Qt, QTimer
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication

from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.services import make_services
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.teach.labels import ImageLabels, LabelBox
from sorter_gui.vision.formats.rbox import RBox
from sorter_gui.widgets.main_window import MainWindow
from sorter_gui.widgets.teach.workspace import TeachWorkspace

SLOT_S = 0.002
W, H = 2448, 2050


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q / 100 * (len(ordered) - 1)))]


class LagProbe:
    """A zero-timer posted every SLOT_S; its lateness, uniform in time (see benchmarks/gui.py)."""

    def __init__(self) -> None:
        self.lags: list[float] = []
        self.measuring = False
        self._due = time.perf_counter()
        self._timer = QTimer()
        self._timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._timer.setInterval(round(SLOT_S * 1000))
        self._timer.timeout.connect(self._post)
        self._timer.start()

    def _post(self) -> None:
        slot = self._due
        self._due = slot + SLOT_S
        QTimer.singleShot(0, lambda: self._fired(slot))

    def _fired(self, posted: float) -> None:
        now = time.perf_counter()
        if self.measuring:
            slot = posted
            while slot <= now:
                self.lags.append(now - slot)
                slot += SLOT_S
        self._due = max(self._due, now)

    def start(self) -> None:
        self.lags.clear()
        self._due = time.perf_counter()
        self.measuring = True

    def stop(self) -> list[float]:
        self.measuring = False
        return [1000 * x for x in self.lags]

    def close(self) -> None:
        self._timer.stop()


def spin(seconds: float, until=None) -> bool:
    loop = QEventLoop()
    check = QTimer()
    check.timeout.connect(lambda: (until is not None and until()) and loop.quit())
    check.start(20)
    QTimer.singleShot(int(seconds * 1000), loop.quit)
    loop.exec()
    check.stop()
    return bool(until()) if until is not None else True


def boxes(n: int, rng: np.random.Generator) -> tuple[LabelBox, ...]:
    cols = int(np.ceil(np.sqrt(n * W / H)))
    rows = int(np.ceil(n / cols))
    out = []
    for i in range(n):
        cx = (i % cols + 0.5) * W / cols + rng.uniform(-10, 10)
        cy = (i // cols + 0.5) * H / rows + rng.uniform(-10, 10)
        out.append(LabelBox(i + 1, ("stabilivolt", "drcode", "inductance")[i % 3],
                            RBox.make(cx, cy, rng.uniform(60, 120), rng.uniform(18, 40),
                                      rng.uniform(0, 180)), source="model", accepted=i % 2 == 0,
                            score=0.9))  # fmt: skip
    return tuple(out)


class Script:
    """Synthetic engineer: one step per timer tick (16 ms, a mouse move's pace)."""

    def __init__(self, page, rng: np.random.Generator) -> None:
        self.page, self.view, self.rng = page, page.editor.view, rng
        self.vp = self.view.viewport()
        self.steps = self._steps()
        self.event_ms: list[float] = []
        self.edits = 0

    def at(self, x: float, y: float):
        return self.view.mapFromScene(QPointF(x, y))

    def _drag(self, a, b, n: int = 12):
        QTest.mousePress(self.vp, Qt.MouseButton.LeftButton, pos=self.at(*a))
        yield
        for i in range(1, n + 1):
            QTest.mouseMove(
                self.vp, self.at(a[0] + (b[0] - a[0]) * i / n, a[1] + (b[1] - a[1]) * i / n)
            )
            yield
        QTest.mouseRelease(self.vp, Qt.MouseButton.LeftButton, pos=self.at(*b))
        self.edits += 1
        yield

    def _steps(self):
        keys = [Qt.Key.Key_BracketLeft, Qt.Key.Key_BracketRight, Qt.Key.Key_Right,
                Qt.Key.Key_Down, Qt.Key.Key_2, Qt.Key.Key_1, Qt.Key.Key_Return]  # fmt: skip
        while True:
            labels = self.page.editor.labels
            box = labels.boxes[int(self.rng.integers(len(labels.boxes)))]
            r = box.rbox
            self.view.centerOn(r.cx, r.cy)
            yield
            yield from self._drag((r.cx, r.cy), (r.cx + 30, r.cy + 12))  # move it
            item = self.view.active
            c = item.corners()[2]
            yield from self._drag((c.x(), c.y()), (c.x() + 15, c.y() + 10))  # resize
            h = item.rotate_point()
            yield from self._drag((h.x(), h.y()), (r.cx + 20, r.cy - 90))  # rotate
            for key in keys:
                QTest.keyClick(self.view, key)
                self.edits += 1
                yield
            QTest.keyClick(self.view, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
            yield
            redo = Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.ShiftModifier
            QTest.keyClick(self.view, Qt.Key.Key_Z, redo)
            yield
            self.view.zoom(1.25)
            yield
            QTest.mousePress(self.vp, Qt.MouseButton.RightButton, pos=self.vp.rect().center())
            for d in range(1, 6):
                QTest.mouseMove(
                    self.vp, self.vp.rect().center() + type(self.vp.rect().center())(-8 * d, -5 * d)
                )
                yield
            QTest.mouseRelease(self.vp, Qt.MouseButton.RightButton, pos=self.vp.rect().center())
            self.view.zoom(0.8)
            yield

    def tick(self) -> None:
        t = time.perf_counter()
        next(self.steps)
        self.event_ms.append(1000 * (time.perf_counter() - t))


def editor_bench(
    app, ws: TeachWorkspace, n_boxes: int, seconds: float, probe: LagProbe
) -> list[tuple]:
    rng = np.random.default_rng(0)
    frame = ws.folder.save(ws.services.camera.latest.latest().image, {"bench": True})  # 2448x2050
    ws.store.save(ImageLabels(frame.image, frame.width, frame.height, boxes(n_boxes, rng)))
    page = ws.page("Label")
    page.reload()
    page.list.setCurrentRow(page.list.count() - 1)
    t0 = time.perf_counter()
    page.show_image(page.list.count() - 1)
    open_ms = 1000 * (time.perf_counter() - t0)
    assert len(page.editor.labels.boxes) == n_boxes
    page.editor.view.setFocus()
    spin(0.5)
    probe.start()
    idle_s = min(5.0, seconds / 2)
    cpu0 = time.thread_time()
    spin(idle_s)  # the same window with nobody at the editor: the floor
    idle_cpu = (time.thread_time() - cpu0) / idle_s
    idle = probe.stop()
    script = Script(page, rng)
    timer = QTimer()
    timer.setTimerType(Qt.TimerType.PreciseTimer)
    timer.timeout.connect(script.tick)
    probe.start()
    timer.start(16)
    cpu0 = time.thread_time()
    spin(seconds)
    busy_cpu = (time.thread_time() - cpu0) / seconds
    timer.stop()
    lags = probe.stop()
    size = ws.store.path_for(frame.image).stat().st_size
    return [
        ("frame, boxes", f"{frame.width}x{frame.height}, {n_boxes}", ""),
        ("open the image with its boxes (ms)", f"{open_ms:.0f}", ""),
        ("events driven (edits, each written to the label file)",
         f"{len(script.event_ms)} ({script.edits})", ""),
        ("time to handle an event incl. the label file write p50 / p99 (ms)",
         f"{percentile(script.event_ms, 50):.1f} / {percentile(script.event_ms, 99):.1f}", ""),
        (f"event-loop lag p50 / p99 (ms; zero-timer every {1000 * SLOT_S:g} ms)",
         f"{percentile(lags, 50):.1f} / {percentile(lags, 99):.1f}", "p99 <= 50"),
        ("event-loop lag max (ms)", f"{max(lags):.1f}", ""),
        ("the same with nobody editing (camera and window only) p50 / p99 (ms)",
         f"{percentile(idle, 50):.1f} / {percentile(idle, 99):.1f}", ""),
        ("GUI thread's CPU, editing / nobody editing (% of a core)",
         f"{100 * busy_cpu:.0f} / {100 * idle_cpu:.0f}", ""),
        ("label file size (kB)", f"{size / 1000:.1f}", ""),
    ]  # fmt: skip


def capture_bench(ws: TeachWorkspace, fmt: str, prelabel: bool, seconds: float) -> tuple:
    capture = ws.capture
    capture.folder.image_format = fmt
    capture.prelabel = prelabel
    done: list[float] = []
    measuring = [True]

    def take() -> None:
        # a save faster than the camera's frame interval finds no new frame yet: try again soon
        if measuring[0] and not capture.capture_now():
            QTimer.singleShot(2, take)

    def saved(_result) -> None:
        done.append(time.perf_counter())
        QTimer.singleShot(0, take)

    capture.saved.connect(saved)
    camera0 = ws.services.camera.latest.latest().frame_id
    t0 = time.perf_counter()
    take()
    spin(seconds)
    measuring[0] = False
    capture.saved.disconnect(saved)
    spin(5.0, lambda: capture.pending == 0)
    wall = time.perf_counter() - t0
    produced = ws.services.camera.latest.latest().frame_id - camera0
    rate = (len(done) - 1) / (done[-1] - done[0]) if len(done) > 1 else 0.0
    return (fmt.upper(), "yes" if prelabel else "no", f"{rate:.2f}", f"{produced / wall:.1f}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--boxes", type=int, default=200)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--capture-seconds", type=float, default=15.0)
    p.add_argument("--fps", type=float, default=17.0)
    p.add_argument(
        "--switch-interval",
        type=float,
        default=None,
        help="set the interpreter's thread switch interval (s; Python's default 0.005)",
    )
    args = p.parse_args(argv)
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    tmp = Path(tempfile.mkdtemp(prefix="teach-bench-"))
    os.environ["XDG_DATA_HOME"] = str(tmp / "data")  # the teach project goes there
    config = sim_config(
        tmp / "jobs.sqlite", parts=12, fps=args.fps, width=W, height=H, table="apart"
    )
    services = make_services(build_cell(config), None)
    window = MainWindow(services)
    window.resize(1500, 950)
    window.show()
    services.start()
    probe = LagProbe()
    try:
        if not spin(30, lambda: window.view.frames_shown > 5):
            print("the camera delivered no frames", file=sys.stderr)
            return 1
        ws = window.modes.widget("Teach")  # as the Teach button builds it
        window.modes.set_mode("Teach")
        editor_rows = editor_bench(app, ws, args.boxes, args.seconds, probe)
        ws.page("Capture")
        capture_rows = [
            capture_bench(ws, fmt, pre, args.capture_seconds)
            for fmt, pre in (("jpg", False), ("jpg", True), ("png", False))
        ]
        # the same with the camera stopped: the simulated camera draws each 5-Mpixel frame in
        # Python in this process, and its thread competes with the window's for the
        # interpreter lock (a Basler camera's frames arrive from C++)
        services.camera.stop()
        quiet_rows = editor_bench(app, ws, args.boxes, args.seconds, probe)
    finally:
        probe.close()
        window.close()
        services.shutdown()
        window.deleteLater()
        app.processEvents()
    load = os.getloadavg()[0]
    print(f"Teach workspace, camera {W}x{H} at {args.fps:g} fps, {os.cpu_count()} CPUs,"
          f" thread switch interval {sys.getswitchinterval() * 1000:g} ms,"
          f" load average {load:.1f}\n")  # fmt: skip
    print("| label editor | camera running (17 fps) | camera stopped | target |")
    print("|---|---|---|---|")
    for row, quiet in zip(editor_rows, quiet_rows, strict=True):
        print(f"| {row[0]} | {row[1]} | {quiet[1]} | {row[2]} |")
    print("\n| capture format | pre-label (classic detector) | frames saved / s"
          " | camera frames / s meanwhile |")  # fmt: skip
    print("|---|---|---|---|")
    for row in capture_rows:
        print("| " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
