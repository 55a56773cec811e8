"""The cell's Qt services on the real simulated cell: threads, signals, latest-frame-only,
the e-stop lane and cooperative cancellation."""

from __future__ import annotations

import os

os.environ.setdefault("PYLON_CAMEMU", "1")  # pypylon's emulated camera, before pylon starts

import threading
import time

import numpy as np
import pytest

from sorter_gui.cell.arm_service import ArmService
from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.camera_service import CameraService
from sorter_gui.cell.detector_service import DetectorService
from sorter_gui.cell.planner_service import PlannerService
from sorter_gui.config import PlannerConfig
from sorter_gui.domain.arm import ArmError, ArmStopped, GripperState, PickParams, Pose
from sorter_gui.planning import PlanItem, PlanProblem
from sorter_gui.sim.cell_config import pick_seconds, sim_config
from sorter_gui.vision.detection import Detector


@pytest.fixture
def camera(parts):
    service = CameraService(parts.camera, preview_width=640)
    yield service
    service.stop()


def test_camera_service_delivers_previews_at_the_camera_rate(qtbot, camera, config):
    previews = []
    camera.preview_ready.connect(previews.append)
    camera.start()
    frame_s = 1.0 / config.camera.fps
    qtbot.waitUntil(lambda: len(previews) >= 10, timeout=int(1000 * (20 * frame_s + 5)))
    p = previews[-1]
    assert p.image.shape[1] == 640 and p.scale == pytest.approx(640 / p.frame_width)
    assert [q.frame_id for q in previews] == sorted({q.frame_id for q in previews})
    later = camera.capture_after(time.monotonic(), timeout_s=5)
    assert later.frame_id > p.frame_id and later.width == p.frame_width
    camera.stop()
    assert not camera.running
    with pytest.raises(RuntimeError, match="not running"):
        camera.capture_after(0.0)


class SlowDetector(Detector):
    """The real classical detector, slowed down so frames pile up behind it."""

    def __init__(self, inner: Detector, delay_s: float) -> None:
        self.inner, self.delay_s = inner, delay_s
        self.calls = 0
        self.took_s: list[float] = []  # how long each detect() call ran, measured inside it

    def detect(self, image):
        self.calls += 1
        started = time.monotonic()
        time.sleep(self.delay_s)  # stands in for a slow model, in the detector's own thread
        found = self.inner.detect(image)
        self.took_s.append(time.monotonic() - started)
        return found


def test_detector_runs_on_the_latest_frame_only(qtbot, parts, camera, config):
    slow = SlowDetector(parts.detector, delay_s=0.3)
    detector = DetectorService(slow)
    results = []
    detector.result_ready.connect(results.append)
    camera.add_frame_listener(detector.submit)
    detector.start()
    camera.start()
    try:
        qtbot.waitUntil(lambda: len(results) >= 3, timeout=15_000)
        camera.stop()
        assert detector._worker.skipped > 0  # frames came faster than detections: dropped
        assert len(results[-1].detections) >= config.sim.parts  # a part may be seen twice
        # each result's latency covers the whole detect() call it came from
        assert all(r.latency_s >= took for r, took in zip(results, slow.took_s, strict=False))
        ids = [r.frame_id for r in results]
        assert ids == sorted(ids)
    finally:
        detector.stop()


class GatedDetector(Detector):
    """The real classical detector that waits at the gate before each frame, recording what it
    was given."""

    def __init__(self, inner: Detector) -> None:
        self.inner = inner
        self.seen: list[np.ndarray] = []
        self.started = threading.Semaphore(0)
        self.gate = threading.Semaphore(0)

    def detect(self, image):
        self.seen.append(image)
        self.started.release()
        assert self.gate.acquire(timeout=30), "the test never opened the gate"
        return self.inner.detect(image)


def test_a_busy_detector_takes_the_newest_frame_and_queues_none(qtbot, parts):
    parts.camera.open()
    try:
        frames = [parts.camera.grab() for _ in range(6)]
    finally:
        parts.camera.close()
    gated = GatedDetector(parts.detector)
    detector = DetectorService(gated)
    results = []
    detector.result_ready.connect(results.append)
    detector.start()
    try:
        detector.submit(frames[0])
        assert gated.started.acquire(timeout=10)  # busy on frame 0 from here on
        for f in frames[1:]:
            detector.submit(f)  # the camera goes on while the detector works
        gated.gate.release()
        assert gated.started.acquire(timeout=10)  # the next frame it takes is the newest
        gated.gate.release()
        qtbot.waitUntil(lambda: len(results) == 2, timeout=10_000)
        assert [r.frame_id for r in results] == [frames[0].frame_id, frames[-1].frame_id]
        assert gated.seen[1] is frames[-1].image
        assert detector._worker.skipped == len(frames) - 2
        qtbot.wait(200)  # nothing else was queued behind them
        assert len(gated.seen) == 2 and len(results) == 2
    finally:
        gated.gate.release(10)
        detector.stop()


def test_live_detection_follows_a_camera_faster_than_the_old_cap(qtbot, tmp_path):
    """A detector quicker than the camera detects every frame (the service once capped it at
    4 per second); every frame is detected once or dropped, in order."""
    config = sim_config(tmp_path / "jobs.sqlite", fps=20.0, width=320, height=256)
    cell = build_cell(config)
    camera = CameraService(cell.camera, preview_width=320)
    detector = DetectorService(cell.detector)
    results, delivered = [], []
    detector.result_ready.connect(results.append)
    camera.add_frame_listener(lambda frame: delivered.append(frame.frame_id))
    camera.add_frame_listener(detector.submit)
    detector.start()
    camera.start()
    try:
        qtbot.waitUntil(lambda: len(results) >= 2, timeout=15_000)
        first = results[-1]
        qtbot.wait(2000)
        last = results[-1]
        rate = (len(results) - results.index(first) - 1) / (last.timestamp_s - first.timestamp_s)
        assert rate > 4.0, f"{rate:.1f} detections per second"
        ids = [r.frame_id for r in results]
        assert ids == sorted(set(ids))
        worker = detector._worker
        camera.stop()
        # each delivered frame was detected once or replaced by a newer one: no backlog
        qtbot.waitUntil(lambda: worker.detected + worker.skipped == len(delivered), timeout=10_000)
        qtbot.waitUntil(lambda: len(results) == worker.detected, timeout=10_000)
        assert [r.frame_id for r in results] == sorted({r.frame_id for r in results})
    finally:
        camera.stop()
        detector.stop()


@pytest.fixture
def arm(parts):
    service = ArmService(parts.arm, poll_interval_s=0.05)
    yield service
    service.stop()


def test_operator_commands_need_control_and_poses_stream(qtbot, arm, parts):
    with qtbot.waitSignal(arm.connected_changed, timeout=5000):
        arm.start()
    qtbot.waitUntil(lambda: arm.last_pose is not None, timeout=5000)
    refused = arm.home()
    with pytest.raises(ArmError, match="not enabled"):
        refused.result(1)
    arm.set_control_enabled(True)
    start = parts.arm.pose()
    arm.jog(0.0, 10.0, 0.0, 0.0).result(10)
    assert parts.arm.pose().y == pytest.approx(start.y + 10.0)
    arm.set_gripper(GripperState.OPEN).result(5)
    qtbot.waitUntil(
        lambda: arm.last_pose is not None and arm.last_pose.y == pytest.approx(start.y + 10.0),
        timeout=5000,
    )


def test_estop_overtakes_queued_commands(qtbot, arm, parts, config):
    with qtbot.waitSignal(arm.connected_changed, timeout=5000):
        arm.start()
    lane = arm.lane()
    task = parts.world.parts[0]
    bin_xyz = parts.world.bins[task.category_name]
    pick = Pose(*task.center, config.arm.table_z_mm, 0.0)
    drop = Pose(*bin_xyz, 0.0)
    params = PickParams(config.arm.table_z_mm, config.arm.approach_z_mm, bin_xyz[2], 0.3)
    errors: list[BaseException] = []

    def job() -> None:
        for _ in range(3):
            try:
                lane.pick_and_place(pick, drop, params)
            except BaseException as exc:  # collected for the asserts
                errors.append(exc)

    queued = [arm.call(lambda a: a.pose(), "queued read", operator=False) for _ in range(3)]
    runner = threading.Thread(target=job)
    runner.start()
    qtbot.waitUntil(lambda: parts.arm.moves > 0, timeout=5000)
    arm.emergency_stop()
    runner.join(3 * pick_seconds(parts.arm, config) + 10)  # a hang guard only
    assert not runner.is_alive()
    # the pick under way was stopped, not finished: all three picks raised ArmStopped
    assert len(errors) == 3 and all(isinstance(e, ArmStopped) for e in errors)
    assert all(q.done() for q in queued)
    assert arm.estopped
    with pytest.raises(ArmStopped, match="emergency stop is active"):
        arm.call(lambda a: a.pose(), "after", operator=False).result(1)
    arm.reset_estop()
    assert arm.call(lambda a: a.pose(), "after reset", operator=False).result(5) is not None


def _problem(n: int = 25) -> PlanProblem:
    import numpy as np

    rng = np.random.default_rng(1)
    items = tuple(
        PlanItem(f"p{i}", tuple(rng.uniform(150, 300, 2)), (200.0, 150.0 if i % 2 else -150.0))
        for i in range(n)
    )
    return PlanProblem(start=(200.0, -150.0), items=items)


def test_planner_service_streams_both_methods_and_cancels(qtbot):
    planner = PlannerService(PlannerConfig(generations=40, patience=40))
    planner.start()
    try:
        gens: dict[str, int] = {}
        finished = {}
        planner.generation.connect(
            lambda run, m, s: gens.__setitem__((run, m), gens.get((run, m), 0) + 1)
        )
        planner.finished.connect(lambda run, m, r: finished.__setitem__((run, m), r))
        with qtbot.waitSignal(planner.all_done, timeout=30_000) as done:
            first = planner.run(_problem(), ("ga", "ga-nn"))
        assert done.args == [first] and not planner.busy
        assert set(finished) == {(first, "ga"), (first, "ga-nn")}
        assert gens[first, "ga"] == len(finished[first, "ga"].history)
        assert gens[first, "ga-nn"] > 0
        planner.config = PlannerConfig(generations=100_000, patience=100_000)
        finished.clear()
        with qtbot.waitSignal(planner.all_done, timeout=30_000):
            second = planner.run(_problem(), ("ga",))
            assert planner.busy
            qtbot.waitUntil(lambda: gens.get((second, "ga"), 0) > 60, timeout=10_000)
            planner.cancel()
        assert finished[second, "ga"].cancelled
        # a new run cancels the one still going: its signals carry its own id
        with qtbot.waitSignal(planner.all_done, timeout=30_000, check_params_cb=lambda r: r == 4):
            third = planner.run(_problem(), ("ga",))
            qtbot.waitUntil(lambda: gens.get((third, "ga"), 0) > 10, timeout=10_000)
            planner.config = PlannerConfig(generations=40, patience=40)
            fourth = planner.run(_problem(), ("ga-nn",))
        assert (third, fourth) == (3, 4)
        assert finished[third, "ga"].cancelled and not finished[fourth, "ga-nn"].cancelled
        assert gens[fourth, "ga-nn"] == len(finished[fourth, "ga-nn"].history)
        assert not planner.busy
    finally:
        planner.stop()


def test_camera_errors_are_reported_and_stop_still_works(qtbot, tmp_path):
    from sorter_gui.hardware.folder_camera import FolderCamera

    service = CameraService(FolderCamera(tmp_path))  # an empty folder: the real backend refuses
    errors = []
    service.error.connect(errors.append)
    service.start()
    try:
        qtbot.waitUntil(lambda: len(errors) >= 2, timeout=10_000)  # retried, with back-off
        assert "no images" in errors[0]
    finally:
        service.stop()
    assert not service.running


def test_camera_service_with_the_basler_backend_on_pylon_emulation(qtbot):
    from sorter_gui.config import CameraConfig
    from sorter_gui.hardware.camera_factory import make_camera

    camera = make_camera(CameraConfig(backend="basler", fps=17.0))
    service = CameraService(camera, preview_width=512)
    previews = []
    service.preview_ready.connect(previews.append)
    service.start()  # the InstantCamera is opened in the grab thread
    try:
        qtbot.waitUntil(lambda: len(previews) >= 5, timeout=int(1000 * (30 / 17.0 + 10)))
        assert previews[-1].frame_width >= 512 and previews[-1].image.shape[2] == 3
    finally:
        service.stop()  # stop grabbing, join, close: no abort at exit
    assert not service.running and not camera.is_open


def test_an_unplugged_basler_camera_is_reported_once_and_its_own_reconnect_resumes_frames(
    qtbot,
):
    from sorter_gui.config import CameraConfig
    from sorter_gui.hardware.camera_factory import make_camera

    camera = make_camera(CameraConfig(backend="basler", fps=17.0))
    service = CameraService(camera, preview_width=256)
    previews, errors = [], []
    service.preview_ready.connect(previews.append)
    service.error.connect(errors.append)
    service.start()
    try:
        qtbot.waitUntil(lambda: len(previews) >= 3, timeout=15_000)
        camera.instant_camera.FirePnPCallback.Execute()  # pylon's device-removal event
        qtbot.waitUntil(lambda: len(errors) >= 1, timeout=10_000)
        seen = len(previews)
        qtbot.waitUntil(lambda: len(previews) >= seen + 3, timeout=15_000)
        assert "lost" in errors[0] and len(errors) == 1
        # the backend's reconnect by serial did it, not a close and reopen by the service
        assert camera.stats.removals == 1 and camera.stats.reconnects == 1
    finally:
        service.stop()
    assert not camera.is_open


def test_arm_service_drives_the_dobot_client_on_its_pty_emulator(qtbot):
    from sorter_gui.hardware.dobot import DobotEmulator, DobotMagician

    # the arm's clock at half real time: the 120 mm move below takes ~0.4 s, long enough for the
    # e-stop to land in it on a busy machine
    with DobotEmulator(time_scale=0.5) as emu:
        dobot = DobotMagician(emu.port, time_scale=0.5, request_timeout_s=0.2)
        service = ArmService(dobot, poll_interval_s=0.05)
        try:
            with qtbot.waitSignal(service.connected_changed, timeout=10_000) as connected:
                service.start()
            assert connected.args == [True]
            qtbot.waitUntil(lambda: service.last_pose is not None, timeout=5000)
            service.set_control_enabled(True)
            start = dobot.pose()
            service.jog(0.0, 0.0, 10.0, 0.0).result(10)
            assert dobot.pose().z == pytest.approx(start.z + 10.0, abs=0.5)
            far = Pose(start.x, start.y + 120.0, start.z, start.r)
            moving = service.call(lambda a: a.move_to(far), "long move")
            queued = service.call(lambda a: a.move_to(start), "queued move")
            qtbot.waitUntil(lambda: moving.running(), timeout=5000)
            service.emergency_stop()
            with pytest.raises(ArmError):
                moving.result(10)
            with pytest.raises(ArmStopped, match="dropped by emergency stop"):
                queued.result(10)
            assert dobot.pose().y < far.y - 1.0  # it did not get there
        finally:
            service.stop()
