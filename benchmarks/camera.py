"""Camera benchmark: the pilot's 2448x2050 Bayer8 at 17 fps on the pylon emulator.

A camera thread runs ``BaslerCamera.grab()`` in a loop (as the cell's camera service does) and
hands each frame to the consuming thread, which renders a downscaled preview the way the
live view does (``cv2.resize`` to half with INTER_AREA, then ``QImage(...).copy()`` under
``QT_QPA_PLATFORM=offscreen``). Reported: frames per second delivered, frames skipped by
``LatestImageOnly`` (and failed), CPU milliseconds per frame in the backend's demosaic + copy
(thread CPU time, from each frame's meta), the camera thread's whole CPU time per frame,
and the preview's cost per frame.

    .venv/bin/python benchmarks/camera.py            # 10 s per source, markdown table
    .venv/bin/python benchmarks/camera.py --seconds 30 --source scene
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("PYLON_CAMEMU", "1")
os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import cv2
import numpy as np

from sorter_gui.cell.frames import LatestFrame
from sorter_gui.hardware.basler import BaslerCamera, BaslerSettings
from sorter_gui.hardware.camera import CameraDisconnected, Frame

WIDTH, HEIGHT, FPS = 2448, 2050, 17.0
STRATEGY_NAMES = {"latest": "LatestImageOnly", "latest_images": "LatestImages (queue 2)"}


@dataclass
class Run:
    source: str
    strategy: str
    frames: int = 0
    skipped: int = 0
    failed: int = 0
    seconds: float = 0.0
    convert_cpu_ms: list[float] = field(default_factory=list)
    grab_thread_cpu_s: float = 0.0
    preview_ms: list[float] = field(default_factory=list)
    previews: int = 0
    process_cpu_s: float = 0.0


def scene_image(folder: Path) -> Path:
    """One rendered table scene at the pilot's resolution (the simulator's renderer)."""
    path = folder / "scene_000.png"
    try:
        from sorter_gui.sim.synth import synth_sample

        image, _ = synth_sample(0, width=WIDTH, height=HEIGHT)
    except Exception as exc:  # the benchmark must still run without the sim renderer
        print(f"(sim renderer unavailable: {exc}; drawing a plain scene)", file=sys.stderr)
        image = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
        rng = np.random.default_rng(0)
        for _ in range(12):
            x, y = int(rng.integers(100, WIDTH - 300)), int(rng.integers(100, HEIGHT - 300))
            colour = tuple(int(c) for c in rng.integers(0, 255, 3))
            cv2.rectangle(image, (x, y), (x + 200, y + 90), colour, -1)
    cv2.imwrite(str(path), image)
    return path


def next_frame(latest: LatestFrame, after: Frame | None, timeout_s: float) -> Frame | None:
    """The first frame newer than ``after``, or None when none came in time."""
    try:
        return latest.wait_after(0.0 if after is None else after.timestamp_s + 1e-9, timeout_s)
    except TimeoutError:
        return None


def run(source: str, strategy: str, seconds: float, warmup_s: float, folder: Path) -> Run:
    from PySide6.QtGui import QGuiApplication, QImage

    app = QGuiApplication.instance() or QGuiApplication([])
    assert app is not None
    images = scene_image(folder) if source == "scene" else None
    settings = BaslerSettings(
        pixel_format="BayerRG8",
        width=WIDTH,
        height=HEIGHT,
        fps=FPS,
        exposure_us=10000,
        emulation_images=images,
        grab_strategy=strategy,
        output_queue_size=2,
    )
    result = Run(source, strategy)
    latest = LatestFrame()
    stop = threading.Event()
    measuring = threading.Event()
    camera = BaslerCamera(settings)
    camera.open()

    def camera_thread() -> None:
        cpu_at_start = 0.0
        while not stop.is_set():
            try:
                frame = camera.grab(timeout_s=1.0)
            except (TimeoutError, CameraDisconnected):
                continue
            except Exception:
                if stop.is_set():
                    break
                raise
            if measuring.is_set():
                if result.frames == 0:
                    cpu_at_start = time.thread_time()
                    first_at = frame.timestamp_s
                else:
                    result.skipped += frame.skipped
                    result.convert_cpu_ms.append(frame.meta["convert_cpu_ms"])
                    result.seconds = frame.timestamp_s - first_at
                    result.grab_thread_cpu_s = time.thread_time() - cpu_at_start
                result.frames += 1
            latest.put(frame)

    worker = threading.Thread(target=camera_thread, name="camera")
    worker.start()
    failed_at_start = 0
    try:
        deadline = time.monotonic() + warmup_s
        shown: Frame | None = None
        while time.monotonic() < deadline:
            shown = next_frame(latest, shown, 0.2) or shown
        failed_at_start = camera.stats.failed
        cpu0 = time.process_time()
        measuring.set()
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            frame = next_frame(latest, shown, 0.2)
            if frame is None:
                continue
            shown = frame
            t0 = time.perf_counter()
            small = cv2.resize(frame.image, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
            h, w = small.shape[:2]
            QImage(small.data, w, h, small.strides[0], QImage.Format.Format_BGR888).copy()
            result.preview_ms.append((time.perf_counter() - t0) * 1e3)
            result.previews += 1
        result.process_cpu_s = time.process_time() - cpu0
    finally:
        stop.set()
        camera.close()
        worker.join(timeout=5)
    result.failed = camera.stats.failed - failed_at_start
    return result


def bare_pylon_fps(seconds: float) -> tuple[float, int]:
    """The emulator's own delivery rate: a plain pypylon loop, no conversion, no preview."""
    from pypylon import pylon

    cam = pylon.InstantCamera(pylon.TlFactory.GetInstance().CreateFirstDevice())
    cam.Open()
    try:
        cam.PixelFormat.Value = "BayerRG8"
        cam.Width.Value, cam.Height.Value = WIDTH, HEIGHT
        cam.AcquisitionFrameRateEnable.Value = True
        cam.AcquisitionFrameRate.Value = FPS
        cam.StartGrabbing(pylon.GrabStrategy_LatestImageOnly)
        stamps: list[float] = []
        skipped = 0
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            with cam.RetrieveResult(1000, pylon.TimeoutHandling_Return) as result:
                if result.IsValid() and result.GrabSucceeded():
                    stamps.append(time.monotonic())
                    skipped += int(result.NumberOfSkippedImages) if len(stamps) > 1 else 0
        cam.StopGrabbing()
    finally:
        cam.Close()
    return (len(stamps) - 1) / (stamps[-1] - stamps[0]), skipped


def p95(values: list[float]) -> float:
    return float(np.percentile(values, 95)) if values else float("nan")


def table(runs: list[Run], seconds: float) -> str:
    head = (
        "| emulator source | strategy | set fps | delivered fps | frames | skipped | failed "
        "| demosaic+copy CPU ms/frame (mean / p95) | camera thread CPU ms/frame "
        "| preview ms/frame (mean / p95) | previews | process CPU (% of one core) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    rows = []
    for r in runs:
        intervals = max(1, r.frames - 1)
        fps = intervals / r.seconds if r.seconds else 0.0
        conv = statistics.fmean(r.convert_cpu_ms) if r.convert_cpu_ms else float("nan")
        grab_cpu = r.grab_thread_cpu_s * 1e3 / intervals
        prev = statistics.fmean(r.preview_ms) if r.preview_ms else float("nan")
        cpu_pct = 100 * r.process_cpu_s / seconds
        rows.append(
            f"| {r.source} | {STRATEGY_NAMES[r.strategy]} | {FPS:g} | {fps:.2f} "
            f"| {r.frames} | {r.skipped} | {r.failed} "
            f"| {conv:.2f} / {p95(r.convert_cpu_ms):.2f} | {grab_cpu:.2f} "
            f"| {prev:.2f} / {p95(r.preview_ms):.2f} | {r.previews} | {cpu_pct:.0f} |"
        )
    return "\n".join([head, *rows])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured time per source")
    parser.add_argument("--warmup", type=float, default=1.5, help="seconds before measuring")
    parser.add_argument(
        "--source",
        choices=("pattern", "scene", "both"),
        default="both",
        help="emulator test pattern, a rendered scene fed via ImageFilename, or both",
    )
    parser.add_argument(
        "--with-queue",
        action="store_true",
        help="add a row with grab_strategy latest_images (a queue of two frames)",
    )
    args = parser.parse_args(argv)
    sources = ["pattern", "scene"] if args.source == "both" else [args.source]
    rows = [(source, "latest") for source in sources]
    if args.with_queue:
        rows.append((sources[-1], "latest_images"))
    runs = []
    bare_fps, bare_skipped = bare_pylon_fps(min(args.seconds, 5.0))
    with tempfile.TemporaryDirectory() as tmp:
        for source, strategy in rows:
            runs.append(run(source, strategy, args.seconds, args.warmup, Path(tmp)))
    print(
        f"BaslerCamera on the pylon emulator: {WIDTH}x{HEIGHT} BayerRG8, "
        f"{args.seconds:g} s per row, {os.cpu_count()} CPUs, cv2 threads {cv2.getNumThreads()}\n"
    )
    print(table(runs, args.seconds))
    print(
        f"\nReference, the emulator alone (plain pypylon loop, test pattern, no conversion): "
        f"{bare_fps:.2f} fps, {bare_skipped} skipped. Load average while measuring: "
        f"{os.getloadavg()[0]:.1f}."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
