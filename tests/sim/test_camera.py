"""SimCamera: resolutions, the exact mapping, the tool marker, the frame clock."""

from __future__ import annotations

import math
import threading

import cv2
import numpy as np
import pytest
from support import VirtualClock, running_in, wait_until

import sorter_gui.sim.camera
from sorter_gui.domain.arm import Pose
from sorter_gui.hardware.camera import CameraError
from sorter_gui.sim import CameraMount, SimCamera, SimWorld, make_scene


@pytest.mark.parametrize(("width", "height"), [(640, 512), (1280, 1024), (2448, 2050)])
def test_frames_and_mapping_at_each_resolution(width: int, height: int) -> None:
    world = SimWorld(make_scene(3, 10))
    cam = SimCamera(world, width, height, fps=None)
    with cam:
        frame = cam.grab()
    assert frame.image.shape == (height, width, 3) and frame.image.dtype == np.uint8
    mapping = cam.mapping()
    labels = cam.annotations()
    for part, lab in zip(world.parts, labels, strict=True):
        x, y, w, h = lab.bbox_xywh
        u, v = x + w / 2 - 0.5, y + h / 2 - 0.5  # COCO box centre → pixel-centre coordinates
        got = mapping.pixel_to_table([[u, v]])[0]
        # drcode's box is not centred on its body at oblique angles: a little slack
        tol = 0.3 if part.category != 1 else 1.0
        assert math.dist(got, part.center) < tol + 2 / cam.geometry.scale_px_per_mm
        table_angle = mapping.table_angle(u, v, lab.angle_deg)
        assert abs((table_angle - part.angle_deg + 90) % 180 - 90) < 0.2


def test_image_angle_follows_the_mounting() -> None:
    """Image +u is table -y, so a part along table x is vertical in the image."""
    world = SimWorld(make_scene(0, 0))
    g = world.mount.geometry()
    a, b = g.table_to_pixel([[220.0, 0.0], [230.0, 0.0]])
    assert abs(b[0] - a[0]) < 0.05 * abs(b[1] - a[1]) and b[1] < a[1]


def _saddle(image: np.ndarray, guess: tuple[float, float]) -> np.ndarray:
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    pts = np.array([[guess]], np.float32)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    return cv2.cornerSubPix(grey, pts, (9, 9), (-1, -1), crit)[0, 0]


@pytest.mark.parametrize("r", [0.0, 33.0, -70.0])
def test_tool_marker_is_centred_on_the_tool_tip(r: float) -> None:
    world = SimWorld()
    cam = SimCamera(world, fps=None, noise_sigma=0)
    tool = Pose(231.7, 12.3, -50.0, r)
    world.set_tool_pose(tool)
    plain = cam.render()
    world.tool_marker_visible = True
    marked = cam.render()
    assert not np.array_equal(plain, marked)
    truth = cam.mapping().table_to_pixel([[tool.x, tool.y]])[0]
    found = _saddle(marked, (truth[0] + 2.5, truth[1] - 2.0))
    assert math.dist(found, truth) < 0.2


def test_tool_is_drawn_only_over_the_table() -> None:
    world = SimWorld()
    cam = SimCamera(world, fps=None, noise_sigma=0)
    world.set_tool_pose(Pose(190.0, -165.0, 0.0, 0.0))  # over the inductance bin
    away = cam.render()
    world.set_tool_pose(Pose(220.0, 0.0, 0.0, 0.0))
    over = cam.render()
    empty = SimCamera(SimWorld(), fps=None, noise_sigma=0)
    empty.world.set_tool_pose(Pose(200.0, -200.0, 0.0, 0.0))
    assert np.array_equal(away, empty.render())
    assert not np.array_equal(over, away)


def test_lens_distortion_moves_points_as_the_mapping_says() -> None:
    world = SimWorld(make_scene(5, 8), mount=CameraMount(k1=-0.12))
    cam = SimCamera(world, fps=None, noise_sigma=0)
    g = cam.geometry
    corner = np.array([[40.0, 30.0]])
    assert math.dist(g.distort(g.undistort(corner))[0], corner[0]) < 1e-6
    world.set_tool_pose(Pose(270.0, 70.0, -50.0, 20.0))
    world.tool_marker_visible = True
    image = cam.render()
    truth = g.table_to_pixel([[270.0, 70.0]])[0]
    ideal = g.table_to_ideal_pixel([[270.0, 70.0]])[0]
    assert math.dist(truth, ideal) > 3.0  # the lens really moves things
    found = _saddle(image, (truth[0] + 2, truth[1] + 2))
    assert math.dist(found, truth) < 0.5
    back = g.pixel_to_table([found])[0]
    assert math.dist(back, (270.0, 70.0)) < 0.1


def test_frame_clock_counts_skipped_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    world = SimWorld(make_scene(1, 4))
    cam = SimCamera(world, 640, 512, fps=64.0)  # a power of two: the clock's sums are exact
    period = 1 / 64
    # the camera's own clock, advanced only by its waits (and the test): its frame clock is
    # checked exactly, however slow the machine
    clock = VirtualClock()
    clock.install(monkeypatch, sorter_gui.sim.camera)
    cam._closed = clock.event()  # type: ignore[assignment]
    cam._closed.set()
    opened = clock.now
    with cam:
        first = cam.grab(timeout_s=1.0)
        frames = [cam.grab(timeout_s=1.0) for _ in range(5)]
        second = frames[-1]
        # never ahead of the camera's clock; a slow reader sees the frames it missed counted
        for frame in (first, *frames):
            assert frame.timestamp_s >= opened + frame.frame_id * period
        prev = first
        for frame in frames:
            assert frame.frame_id == prev.frame_id + frame.skipped + 1
            prev = frame
        clock.advance(period * 5.5)  # frames go by unconsumed (the camera's clock runs on)
        third = cam.grab(timeout_s=1.0)
        assert third.skipped >= 3 and third.frame_id == second.frame_id + third.skipped + 1


def test_timeout_and_close_wake_a_blocked_grab() -> None:
    cam = SimCamera(SimWorld(), 640, 512, fps=0.1)  # after frame 0, the next is 10 s away
    cam.open()
    cam.grab(timeout_s=1.0)  # frame 0 is due at once
    with pytest.raises(TimeoutError):
        cam.grab(timeout_s=0.05)
    errors: list[BaseException] = []

    def grab() -> None:
        try:
            cam.grab(timeout_s=5.0)
        except BaseException as exc:
            errors.append(exc)

    t = threading.Thread(target=grab)
    t.start()
    # blocked in its wait for the next frame (the camera's closed-event)
    wait_until(lambda: running_in(t, threading.Event.wait), 5.0, "the grab to block")
    cam.close()
    t.join(10.0)  # a hang guard only
    assert not t.is_alive()
    # woken by the close: a grab left waiting would have timed out after its 5 s instead
    assert len(errors) == 1 and isinstance(errors[0], CameraError)
    assert "closed while waiting" in str(errors[0])
    with pytest.raises(CameraError, match="not open"):
        cam.grab()


def test_rendering_follows_the_world() -> None:
    world = SimWorld(make_scene(9, 6))
    cam = SimCamera(world, 640, 512, fps=None, noise_sigma=0)
    before = cam.render()
    world.remove_part(world.parts[0].id)
    after = cam.render()
    assert not np.array_equal(before, after)
    assert len(cam.annotations()) == 5


def test_mapping_carries_the_lens_when_distortion_is_on() -> None:
    world = SimWorld(make_scene(5, 8), mount=CameraMount(k1=-0.12))
    cam = SimCamera(world, fps=None, noise_sigma=0)
    mapping = cam.mapping()
    for part, lab in zip(world.parts, cam.annotations(), strict=True):
        truth = cam.geometry.table_to_pixel([part.center])[0]
        assert math.dist(mapping.pixel_to_table([truth])[0], part.center) < 0.01
        assert math.dist(mapping.table_to_pixel([part.center])[0], truth) < 0.01
        x, y, w, h = lab.bbox_xywh
        assert x <= truth[0] + 0.5 <= x + w and y <= truth[1] + 0.5 <= y + h
    plain = SimCamera(SimWorld(), fps=None).mapping()
    assert getattr(plain, "lens", None) is None


def test_a_bin_inside_the_view_is_drawn() -> None:
    bins = {"stabilivolt": (200.0, 40.0, -20.0), "drcode": (225.0, 165.0, -20.0),
            "inductance": (190.0, -165.0, -20.0)}  # fmt: skip
    inside = SimCamera(SimWorld(bins=bins), fps=None, noise_sigma=0).render()
    plain = SimCamera(SimWorld(), fps=None, noise_sigma=0).render()
    u, v = SimWorld().mount.geometry().table_to_pixel([[200.0, 40.0]])[0].astype(int)
    diff = np.abs(inside.astype(int) - plain.astype(int)).max(axis=2)
    assert diff[v, u] > 20 and diff[:, : u - 200].max() == 0
