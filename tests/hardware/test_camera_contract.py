"""The Camera contract, checked on every backend: Basler (pylon emulator), folder, simulated."""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from camera_fixtures import GrabInThread, write_scenes
from support import running_in, wait_until

from sorter_gui.hardware.basler import BaslerCamera, BaslerSettings
from sorter_gui.hardware.camera import Camera, CameraError
from sorter_gui.hardware.folder_camera import FolderCamera
from sorter_gui.sim import SimCamera, SimWorld, make_scene

# See test_camera_basler.py: pylon's timed waits need SIGALRM left to pylon.
pytestmark = pytest.mark.timeout(120, method="thread")

MakeCamera = Callable[[float], Camera]


def _basler(scenes: Path) -> MakeCamera:
    return lambda fps: BaslerCamera(
        BaslerSettings(fps=fps, emulation_images=scenes), serial="0815-0000"
    )


def _folder(scenes: Path) -> MakeCamera:
    return lambda fps: FolderCamera(scenes, fps=fps)


def _sim(scenes: Path) -> MakeCamera:
    return lambda fps: SimCamera(SimWorld(make_scene(0, 4)), width=320, height=256, fps=fps)


BACKENDS = {"basler": _basler, "folder": _folder, "sim": _sim}


@pytest.fixture(params=sorted(BACKENDS))
def make(request: pytest.FixtureRequest, tmp_path: Path):
    scenes = tmp_path / "scenes"
    write_scenes(scenes, 3)
    opened: list[Camera] = []

    def factory(fps: float) -> Camera:
        camera = BACKENDS[request.param](scenes)(fps)
        opened.append(camera)
        return camera

    yield factory
    for camera in opened:
        camera.close()


def test_lifecycle(make: MakeCamera) -> None:
    camera = make(20.0)
    assert not camera.is_open
    with pytest.raises(CameraError):
        camera.grab(timeout_s=0.5)
    with camera:
        assert camera.is_open
        assert camera.grab(timeout_s=2.0).image.size
        assert isinstance(camera.info(), dict) and camera.info()["name"]
    assert not camera.is_open
    camera.close()  # idempotent
    camera.open()  # and it opens again
    assert camera.grab(timeout_s=2.0).image.size
    camera.close()


def test_frames_are_fresh_bgr_arrays_with_rising_ids(make: MakeCamera) -> None:
    before = time.monotonic()
    with make(40.0) as camera:
        frames = [camera.grab(timeout_s=2.0) for _ in range(6)]
    after = time.monotonic()
    for frame in frames:
        image = frame.image
        assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
        assert image.flags["C_CONTIGUOUS"]
        assert (frame.width, frame.height) == (image.shape[1], image.shape[0])
        assert frame.skipped >= 0
    for a, b in itertools.pairwise(frames):
        assert not np.shares_memory(a.image, b.image)
        assert b.frame_id - a.frame_id == 1 + b.skipped
        assert b.timestamp_s >= a.timestamp_s
    # stamped on the monotonic clock, while the camera was open and grabbed from
    assert before <= frames[0].timestamp_s and frames[-1].timestamp_s <= after


def test_a_slow_consumer_gets_the_newest_frame_and_a_skipped_count(make: MakeCamera) -> None:
    fps = 40.0
    with make(fps) as camera:
        first = camera.grab(timeout_s=2.0)
        time.sleep(12 / fps)  # the consumer is busy for 12 of the camera's frame periods
        newest = camera.grab(timeout_s=2.0)
    assert newest.skipped >= 6
    assert newest.frame_id == first.frame_id + 1 + newest.skipped


def test_timeout_when_no_frame_is_due(make: MakeCamera) -> None:
    with make(0.5) as camera:
        camera.grab(timeout_s=10.0)  # the next frame is two seconds away
        # the timeout is kept: a grab that waited for the frame would have returned it
        with pytest.raises(TimeoutError):
            camera.grab(timeout_s=0.2)


def _waiting_in_grab(camera: Camera, thread: threading.Thread) -> bool:
    """``thread`` is in the camera's grab, blocked waiting for a frame (in pylon's
    RetrieveResult for a Basler camera, on an event for the others)."""
    wait = BaslerCamera._retrieve if isinstance(camera, BaslerCamera) else threading.Event.wait
    return running_in(thread, type(camera).grab) and running_in(thread, wait)


def test_close_from_another_thread_wakes_a_blocked_grab(make: MakeCamera) -> None:
    camera = make(0.5)
    camera.open()
    camera.grab(timeout_s=10.0)  # the next frame is two seconds away
    grabber = GrabInThread(camera, timeout_s=10.0).start()
    wait_until(lambda: _waiting_in_grab(camera, grabber.thread), 10.0, "the grab to block")
    closer = threading.Thread(target=camera.close)
    closer.start()
    # hang guards only: a grab the close did not wake would return the next frame instead
    wait_until(lambda: not grabber.thread.is_alive(), timeout_s=15.0, what="the grab to return")
    closer.join(timeout=15.0)
    assert not closer.is_alive()
    assert grabber.result is None and isinstance(grabber.error, CameraError)
    assert not camera.is_open
