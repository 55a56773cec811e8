"""BaslerCamera against pypylon's camera emulation (PYLON_CAMEMU, set by camera_fixtures)."""

from __future__ import annotations

import logging
import re
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from camera_fixtures import (
    PRIMARIES,
    FakeNode,
    FakeNodeMap,
    GrabInThread,
    InstantCameraProxy,
    field_colour,
    pilot_nodemap,
    scene_index,
    write_scenes,
)
from pypylon import genicam
from support import wait_until

from sorter_gui.hardware.basler import (
    BaslerCamera,
    BaslerSettings,
    features,
    list_devices,
    load_settings,
)
from sorter_gui.hardware.basler.devices import create_instant_camera
from sorter_gui.hardware.camera import CameraDisconnected, CameraError

FPS = 50.0  # the emulator follows the frame rate; fast enough for quick tests

# pylon times its waits with SIGALRM timers and its own signal handler; pytest-timeout's
# default "signal" method re-installs a Python SIGALRM handler before every test, so pylon's
# timer signals would land there (a spurious "Timeout") or be lost (a RetrieveResult that
# never returns). The thread method leaves signals alone.
pytestmark = pytest.mark.timeout(120, method="thread")


@pytest.fixture
def scenes(tmp_path: Path) -> Path:
    folder = tmp_path / "scenes"
    write_scenes(folder, 3)
    return folder


def settings_for(scenes: Path, **changes: object) -> BaslerSettings:
    values: dict[str, object] = {"fps": FPS, "emulation_images": scenes, "exposure_us": 2000.0}
    values.update(changes)
    return BaslerSettings.model_validate(values)


@pytest.fixture
def camera(scenes: Path):
    cam = BaslerCamera(settings_for(scenes), serial="0815-0001")
    cam.open()
    yield cam
    cam.close()


def test_lists_emulated_cameras() -> None:
    devices = list_devices()
    assert [d.serial for d in devices] == ["0815-0000", "0815-0001"]
    assert all(d.emulated and d.device_class == "BaslerCamEmu" for d in devices)


def test_selects_by_serial_or_first(scenes: Path) -> None:
    with BaslerCamera(settings_for(scenes), serial="0815-0001") as cam:
        assert cam.info()["serial"] == "0815-0001"
    first = BaslerCamera(settings_for(scenes))
    with first:
        assert first.serial in {"0815-0000", "0815-0001"}


def test_unknown_serial_names_it_and_the_cameras_found() -> None:
    with pytest.raises(CameraError, match=r"'1234'.*0815-0000, 0815-0001"):
        BaslerCamera(serial="1234").open()


def test_settings_are_applied_and_read_back(scenes: Path) -> None:
    wanted = settings_for(scenes, exposure_us=3500.0, gain_db=6.0, fps=25.0, width=640, height=480)
    with BaslerCamera(wanted, serial="0815-0000") as cam:
        info = cam.info()
    applied, current = info["applied"], info["current"]
    assert applied["exposure_us"]["node"] == "ExposureTime"
    assert current["exposure_us"] == pytest.approx(3500.0)
    assert current["gain_db"] == pytest.approx(6.0, abs=0.01)
    assert current["fps"] == pytest.approx(25.0)
    assert (current["width"], current["height"]) == (640, 480)
    # Centred in the emulator's 4096 x 4096 sensor.
    assert (current["offset_x"], current["offset_y"]) == ((4096 - 640) // 2, (4096 - 480) // 2)
    assert current["pixel_format"] in features.BAYER8_FORMATS
    assert applied["heartbeat_ms"]["node"] is None  # the emulator has no heartbeat


def test_old_camera_generation_falls_back_to_old_feature_names() -> None:
    nodemap = pilot_nodemap()
    settings = BaslerSettings(
        exposure_us=8000,
        gain_db=3.0,
        gain_raw=350,
        fps=17,
        width=1280,
        height=1024,
        heartbeat_ms=1500,
    )
    report = features.apply_settings(nodemap, FakeNodeMap({}), settings)
    nodes = nodemap.nodes
    assert report["pixel_format"]["value"] == "BayerBG8"
    assert report["exposure_us"]["node"] == "ExposureTimeAbs"
    assert nodes["ExposureAuto"].value == "Off"
    assert nodes["ExposureTimeAbs"].value == 8000
    assert report["gain_db"]["node"] is None and "gain_raw" in report["gain_db"]["note"]
    assert nodes["GainRaw"].value == 350
    assert nodes["AcquisitionFrameRateEnable"].value is True
    assert report["fps"] == {"requested": 17, "node": "AcquisitionFrameRateAbs", "value": 17}
    assert report["resulting_fps"]["node"] == "ResultingFrameRateAbs"
    assert report["heartbeat_ms"]["node"] == "GevHeartbeatTimeout"
    assert nodes["GevHeartbeatTimeout"].value == 1500
    assert (nodes["OffsetX"].value, nodes["OffsetY"].value) == (584, 512)


def test_values_are_clamped_and_rounded_to_the_increment() -> None:
    nodemap = pilot_nodemap()
    settings = BaslerSettings(fps=60, width=1001, exposure_us=5.0, heartbeat_ms=None)
    report = features.apply_settings(nodemap, None, settings)
    assert report["fps"]["value"] == pytest.approx(17.1)  # the pilot's maximum
    assert report["width"]["value"] == 1000  # increment 2
    assert report["exposure_us"]["value"] == 20.0


def test_explicit_pixel_format_the_camera_lacks_is_a_clear_error(scenes: Path) -> None:
    cam = BaslerCamera(settings_for(scenes, pixel_format="YUV422Packed"), serial="0815-0000")
    with pytest.raises(CameraError, match=r"'YUV422Packed' is not offered.*BayerRG8"):
        cam.open()
    assert not cam.is_open
    with BaslerCamera(settings_for(scenes, pixel_format="BGR8"), serial="0815-0000") as cam:
        assert cam.info()["current"]["pixel_format"] == "BGR8Packed"  # the older spelling


def test_frames_come_from_the_image_folder_in_name_order(camera: BaslerCamera) -> None:
    before = time.monotonic()
    frames = [camera.grab(timeout_s=2.0) for _ in range(7)]
    after = time.monotonic()
    seen = [scene_index(f.image) for f in frames]
    start = seen[0]
    assert seen == [(start + k) % 3 for k in range(7)]
    for frame in frames:
        assert frame.image.shape == (256, 320, 3) and frame.image.dtype == np.uint8
        assert frame.image.flags["C_CONTIGUOUS"] and frame.image.flags["OWNDATA"]
    ids = [f.frame_id for f in frames]
    assert ids == sorted(set(ids))
    assert all(b - a == 1 + f.skipped for a, b, f in zip(ids, ids[1:], frames[1:], strict=False))
    stamps = [f.timestamp_s for f in frames]
    # on the monotonic clock, when they were grabbed
    assert stamps == sorted(stamps) and before <= stamps[0] and stamps[-1] <= after


def test_frames_fed_from_simulator_scenes_come_back_through_bayer(tmp_path: Path) -> None:
    import cv2

    from sorter_gui.sim.synth import synth_sample

    folder = tmp_path / "rendered"
    folder.mkdir()
    scenes = [synth_sample(seed, width=640, height=512)[0] for seed in range(2)]
    for seed, image in enumerate(scenes):
        cv2.imwrite(str(folder / f"scene_{seed}.png"), image)
    with BaslerCamera(settings_for(folder), serial="0815-0000") as cam:
        frames = [cam.grab(timeout_s=2.0) for _ in range(4)]
    matched = []
    for frame in frames:
        errors = [np.abs(frame.image.astype(int) - s.astype(int)).mean() for s in scenes]
        best = int(np.argmin(errors))
        # The Bayer round trip (camera side, then our demosaic) costs a few levels on average.
        assert errors[best] < 6 and errors[1 - best] > 20
        matched.append(best)
    assert matched in ([0, 1, 0, 1], [1, 0, 1, 0])


@pytest.mark.parametrize("pixel_format", features.BAYER8_FORMATS)
def test_bayer_is_demosaiced_with_the_swapped_opencv_pattern(
    camera: BaslerCamera, scenes: Path, pixel_format: str
) -> None:
    camera.apply(settings_for(scenes, pixel_format=pixel_format))
    assert camera.info()["current"]["pixel_format"] == pixel_format
    frame = camera.grab(timeout_s=2.0)
    for k, colour in enumerate(PRIMARIES.values()):
        np.testing.assert_allclose(field_colour(frame.image, k), colour, atol=8)


@pytest.mark.parametrize(
    "pixel_format",
    ["BayerRG12", "BGR8Packed", "RGB8Packed", "BGRA8Packed", "RGB16Packed"],
)
def test_other_colour_formats_arrive_as_the_same_bgr(
    camera: BaslerCamera, scenes: Path, pixel_format: str
) -> None:
    # RGB16Packed has no fast path: it goes through pylon's ImageFormatConverter.
    camera.apply(settings_for(scenes, pixel_format=pixel_format))
    frame = camera.grab(timeout_s=2.0)
    assert frame.image.dtype == np.uint8 and frame.image.shape == (256, 320, 3)
    for k, colour in enumerate(PRIMARIES.values()):
        np.testing.assert_allclose(field_colour(frame.image, k), colour, atol=8)


@pytest.mark.parametrize("pixel_format", ["Mono8", "Mono12"])
def test_mono_formats_arrive_as_grey_bgr(
    camera: BaslerCamera, scenes: Path, pixel_format: str
) -> None:
    camera.apply(settings_for(scenes, pixel_format=pixel_format))
    image = camera.grab(timeout_s=2.0).image
    assert image.shape == (256, 320, 3)
    assert np.array_equal(image[..., 0], image[..., 1])
    assert np.array_equal(image[..., 1], image[..., 2])
    white = field_colour(image, 3)
    assert white[0] > 240


def test_bayer_code_table() -> None:
    import cv2

    from sorter_gui.hardware.basler.pixels import cv2_bayer_code

    assert cv2_bayer_code("BayerRG8") == cv2.COLOR_BayerBG2BGR
    assert cv2_bayer_code("BayerBG12") == cv2.COLOR_BayerRG2BGR
    assert cv2_bayer_code("BayerGR8") == cv2.COLOR_BayerGB2BGR
    assert cv2_bayer_code("BayerGB16") == cv2.COLOR_BayerGR2BGR
    with pytest.raises(ValueError, match="not a Bayer"):
        cv2_bayer_code("Mono8")


def test_slow_consumer_skips_frames_and_they_are_counted(camera: BaslerCamera) -> None:
    camera.grab(timeout_s=2.0)
    time.sleep(12 / FPS)  # the consumer is busy elsewhere for 12 of the camera's frame periods
    frame = camera.grab(timeout_s=2.0)
    assert frame.skipped >= 5
    assert camera.stats.skipped >= frame.skipped


def test_latest_images_strategy_rides_out_a_late_grab(scenes: Path) -> None:
    settings = settings_for(scenes, grab_strategy="latest_images", output_queue_size=3)
    with BaslerCamera(settings, serial="0815-0000") as camera:
        camera.grab(timeout_s=2.0)
        time.sleep(12 / FPS)  # 12 of the camera's frame periods: the queue keeps the newest three
        late = [camera.grab(timeout_s=2.0) for _ in range(3)]
    assert late[0].skipped >= 5
    assert [f.skipped for f in late[1:]] == [0, 0]
    assert [f.frame_id - late[0].frame_id for f in late] == [0, 1, 2]


def test_failed_buffers_are_counted_not_fatal(camera: BaslerCamera) -> None:
    camera.grab(timeout_s=2.0)
    cam = camera.instant_camera
    cam.ForceFailedBufferCount.Value = 3
    cam.ForceFailedBuffer.Execute()
    wait_until(
        lambda: camera.grab(timeout_s=2.0) is not None and camera.stats.failed >= 3,
        timeout_s=5.0,
        what="three failed buffers to be counted",
    )
    assert camera.stats.failed == 3
    assert "incompletely grabbed" in camera.stats.last_failure
    frame = camera.grab(timeout_s=2.0)
    assert frame.meta["failed_total"] == 3


def test_removal_is_detected_and_followed_by_a_reconnect(camera: BaslerCamera) -> None:
    before = camera.grab(timeout_s=2.0)
    first_device = camera.instant_camera
    first_device.FirePnPCallback.Execute()
    # The emulator keeps delivering frames after a removal: the flag must be checked.
    with pytest.raises(CameraDisconnected, match="removed"):
        for _ in range(20):
            camera.grab(timeout_s=2.0)
    assert camera.stats.removals == 1 and not camera.connected
    after = camera.grab(timeout_s=3.0)  # reconnects by serial, settings re-applied
    assert camera.stats.reconnects == 1 and camera.instant_camera is not first_device
    assert after.frame_id > before.frame_id and after.meta["serial"] == "0815-0001"
    current = camera.info()["current"]
    assert current["exposure_us"] == pytest.approx(2000.0) and current["fps"] == pytest.approx(FPS)
    assert scene_index(after.image) in {0, 1, 2}  # still the fed images, not the test pattern


def test_reconnect_backs_off_while_the_camera_stays_away(scenes: Path) -> None:
    attempts: list[tuple[float, float]] = []  # each connect: when, and when it was due
    away = {"now": False}
    opened: list[BaslerCamera] = []

    def factory(serial: str | None):
        attempts.append((time.monotonic(), opened[0]._next_try_at if opened else 0.0))
        if away["now"]:
            raise CameraError(f"no Basler camera with serial number {serial!r}")
        return create_instant_camera(serial)

    settings = settings_for(scenes, reconnect_backoff_s=(0.05, 0.2))
    with BaslerCamera(settings, serial="0815-0000", instant_camera_factory=factory) as cam:
        opened.append(cam)
        cam.grab(timeout_s=2.0)
        away["now"] = True
        cam.instant_camera.FirePnPCallback.Execute()
        errors: list[str] = []
        deadline = time.monotonic() + 30.0  # a hang guard only
        while len(attempts) < 6 and time.monotonic() < deadline:
            try:
                cam.grab(timeout_s=0.5)
            except CameraDisconnected as exc:
                errors.append(str(exc))
        assert len(attempts) >= 6  # the open, the reconnect at once, then the retries
        # the back-off the camera set after each failure: 0.05, 0.1, 0.2, 0.2 s (one decimal)
        backoffs = [re.search(r"reconnect failed .*next try in ([0-9.]+) s", e) for e in errors]
        assert [float(m[1]) for m in backoffs if m][:4] == [0.1, 0.1, 0.2, 0.2]
        # and it kept to it: no retry before the time it had set for it
        assert all(when >= due for when, due in attempts[2:])
        assert any("next try in" in e for e in errors)
        away["now"] = False
        wait_until(lambda: _grabs(cam), timeout_s=3.0, what="the reconnect")
        assert cam.stats.reconnects == 1 and cam.stats.reconnect_failures >= 4


def _grabs(cam: BaslerCamera) -> bool:
    try:
        cam.grab(timeout_s=0.5)
        return True
    except (CameraDisconnected, TimeoutError):  # a reconnect can use up one grab's timeout
        return False


def test_watchdog_catches_a_camera_that_stops_sending(scenes: Path) -> None:
    settings = settings_for(scenes, fps=0.5, watchdog_s=0.3, reconnect=False)
    with BaslerCamera(settings, serial="0815-0000") as cam:
        with pytest.raises(CameraDisconnected, match="watchdog"):
            cam.grab(timeout_s=3.0)
        with pytest.raises(CameraDisconnected, match="reconnect is off"):
            cam.grab(timeout_s=0.1)


def test_close_from_another_thread_wakes_a_blocked_grab(
    scenes: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cam = BaslerCamera(settings_for(scenes, fps=0.5), serial="0815-0000")
    cam.open()
    cam.grab(timeout_s=10.0)  # just after a frame: the next one is two seconds away
    grabber = GrabInThread(cam, timeout_s=10.0).start()
    wait_until(lambda: cam._grab_lock.locked(), timeout_s=10.0, what="the grab to block")
    with caplog.at_level(logging.WARNING, logger="sorter_gui.hardware.basler"):
        closer = threading.Thread(target=cam.close)
        closer.start()
        # hang guards only (StopGrabbing waits out the emulator's frame period)
        grabber.thread.join(timeout=15.0)
        closer.join(timeout=15.0)
    assert not grabber.thread.is_alive() and not closer.is_alive()
    # the grab saw the close and returned by itself: close() never had to stop pylon under it
    assert "grab did not return" not in caplog.text
    assert grabber.result is None
    assert isinstance(grabber.error, CameraError) and "closed" in str(grabber.error)
    assert not cam.is_open
    cam.close()  # idempotent
    with pytest.raises(CameraError, match="not open"):
        cam.grab()


def test_grab_times_out_when_no_frame_comes(scenes: Path) -> None:
    with BaslerCamera(settings_for(scenes, fps=0.5), serial="0815-0000") as cam:
        first = cam.grab(timeout_s=10.0)  # the next frame is two seconds away
        # the timeout is kept: a grab that waited for the frame would have returned it
        with pytest.raises(TimeoutError):
            cam.grab(timeout_s=0.3)
        # and a grab does wait for a frame that comes within its timeout: the very next one
        assert cam.grab(timeout_s=10.0).frame_id == first.frame_id + 1


def test_camera_held_by_another_program_gives_a_clear_message() -> None:
    made: list[InstantCameraProxy] = []
    refusal = genicam.RuntimeException(
        "Failed to open device. The device is controlled by another application."
    )

    def factory(serial: str | None) -> InstantCameraProxy:
        made.append(InstantCameraProxy(create_instant_camera(serial), open_error=refusal))
        return made[-1]

    cam = BaslerCamera(serial="0815-0000", instant_camera_factory=factory)
    with pytest.raises(CameraError, match=r"in use by another program.*close that program"):
        cam.open()
    assert made[0].destroyed and not cam.is_open


def test_gige_heartbeat_is_set_where_the_node_exists(scenes: Path) -> None:
    tl = FakeNodeMap({"HeartbeatTimeout": FakeNode(3000, 500, 600000)})

    def factory(serial: str | None) -> InstantCameraProxy:
        return InstantCameraProxy(create_instant_camera(serial), tl_nodemap=tl)

    settings = settings_for(scenes, heartbeat_ms=1200)
    with BaslerCamera(settings, serial="0815-0000", instant_camera_factory=factory) as cam:
        assert cam.info()["applied"]["heartbeat_ms"] == {
            "requested": 1200,
            "node": "HeartbeatTimeout",
            "value": 1200,
        }
    assert tl.nodes["HeartbeatTimeout"].writes == [1200]


def test_settings_save_load_and_pfs_export(
    camera: BaslerCamera, scenes: Path, tmp_path: Path
) -> None:
    saved = camera.save_settings(tmp_path / "camera.toml")
    assert load_settings(saved) == camera.settings
    pfs = camera.export_pfs(tmp_path / "emulator.pfs")
    lines = pfs.read_text(encoding="utf-8").splitlines()
    assert "ExposureTime\t2000.0" in lines
    assert not list(tmp_path.glob(".*tmp"))  # no scratch file left behind
    # Other app-level settings now, then the .pfs on top: the .pfs wins ...
    camera.apply(settings_for(scenes, exposure_us=5000.0))
    assert camera.info()["current"]["exposure_us"] == pytest.approx(5000.0)
    camera.load_pfs(pfs)
    assert camera.info()["current"]["exposure_us"] == pytest.approx(2000.0)
    assert camera.grab(timeout_s=2.0) is not None
    # ... and is loaded again after a reconnect.
    camera.instant_camera.FirePnPCallback.Execute()
    wait_until(
        lambda: _grabs(camera) and camera.stats.reconnects == 1, timeout_s=5.0, what="the reconnect"
    )
    assert camera.info()["current"]["exposure_us"] == pytest.approx(2000.0)
    bogus = tmp_path / "other-model.pfs"
    bogus.write_text("# not a pfs\nNoSuchFeature\t12\n", encoding="utf-8")
    with pytest.raises(CameraError, match=r"other-model\.pfs: not loadable on camera 0815-0001"):
        camera.load_pfs(bogus)
    assert camera.grab(timeout_s=2.0) is not None  # grabbing resumed after the failed load
    with pytest.raises(CameraError, match=r"missing\.pfs: \.pfs file not found"):
        camera.load_pfs(tmp_path / "missing.pfs")


def test_settings_file_errors_name_the_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "camera.toml"
    bad.write_text("exposure_us = -5\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"camera.toml: key 'exposure_us'"):
        load_settings(bad)


def test_process_exits_cleanly_with_a_grab_thread_still_running(scenes: Path) -> None:
    script = textwrap.dedent(
        f"""
        import os, threading
        os.environ["PYLON_CAMEMU"] = "1"
        from sorter_gui.hardware.basler import BaslerCamera, BaslerSettings
        cam = BaslerCamera(BaslerSettings(fps=50, emulation_images={str(scenes)!r}))
        cam.open()
        got = threading.Event()
        def loop():
            while True:
                try:
                    cam.grab(1.0)
                    got.set()
                except Exception:
                    if not cam.is_open:
                        return
        threading.Thread(target=loop, daemon=True).start()
        assert got.wait(5)
        print("exiting without close()")
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "exiting without close()" in done.stdout
