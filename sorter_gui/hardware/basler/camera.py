"""BaslerCamera: the pypylon backend of :class:`~sorter_gui.hardware.camera.Camera`.

Blocking and driven from one thread (the cell's camera thread calls :meth:`grab`); only
:meth:`close` may come from another thread, and it wakes a blocked grab.

Faults are part of the normal flow rather than exceptions that end the session:

* failed buffers are counted and skipped;
* removal is noticed three ways (pylon's removal callback, ``IsCameraDeviceRemoved()`` and a
  watchdog on time spent waiting without any result, since callbacks can be missed); ``grab``
  then raises :class:`CameraDisconnected` and later calls reconnect by serial number with an
  exponential back-off, re-applying the settings, so a caller simply keeps calling ``grab``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NoReturn

from pypylon import genicam, pylon

from sorter_gui.hardware.basler import features
from sorter_gui.hardware.basler.devices import create_instant_camera, open_error
from sorter_gui.hardware.basler.persistence import load_pfs, save_pfs
from sorter_gui.hardware.basler.pixels import ResultConverter
from sorter_gui.hardware.basler.pylon_hooks import RemovalHandler, check_sigalrm, open_cameras
from sorter_gui.hardware.basler.settings import BaslerSettings, save_settings
from sorter_gui.hardware.camera import Camera, CameraDisconnected, CameraError, Frame

log = logging.getLogger(__name__)

#: Longest single wait inside pylon, so that close() and removal flags are seen promptly.
RETRIEVE_SLICE_S = 0.1
#: How long close() waits for a running grab before waking it with StopGrabbing().
CLOSE_WAIT_S = 2.0

InstantCameraFactory = Callable[[str | None], Any]


@dataclass
class CameraStats:
    frames: int = 0
    failed: int = 0
    skipped: int = 0
    removals: int = 0
    reconnects: int = 0
    reconnect_failures: int = 0
    last_failure: str = ""


class BaslerCamera(Camera):
    """A Basler camera selected by serial number (or the first one found).

    Parameters
    ----------
    settings:
        App-level settings applied at open and after every reconnect.
    serial:
        The camera's serial number; None takes the first camera pylon finds and then sticks to
        that camera's serial number for reconnects.
    instant_camera_factory:
        ``factory(serial) -> InstantCamera``; tests pass doubles for faults the pylon emulator
        cannot produce (a camera held by another program, a GigE heartbeat node).
    """

    name = "basler"

    def __init__(
        self,
        settings: BaslerSettings | None = None,
        *,
        serial: str | None = None,
        instant_camera_factory: InstantCameraFactory | None = None,
    ) -> None:
        self._settings = settings or BaslerSettings()
        self._serial = serial
        self._factory = instant_camera_factory or create_instant_camera
        self._cam: Any = None
        self._opened = False
        self._closing = threading.Event()
        self._removed = threading.Event()
        self._grab_lock = threading.Lock()  # one grab (or reconfiguration) at a time
        self._dev_lock = threading.Lock()  # guards the self._cam swap
        self._handler = RemovalHandler(self._removed.set)
        self._converter = ResultConverter()
        self._applied: features.Report = {}
        self._pfs: Path | None = None  # a .pfs loaded by the user, reloaded on reconnect
        self._device: dict[str, Any] = {}
        self.stats = CameraStats()
        self._last_frame_id = -1
        self._starved_s = 0.0
        self._next_try_at = 0.0
        self._failures_in_row = 0
        self._disconnected_at: float | None = None
        self._last_failed_log = 0.0

    # --- lifecycle -------------------------------------------------------------------

    @property
    def settings(self) -> BaslerSettings:
        return self._settings

    @property
    def serial(self) -> str | None:
        return self._serial

    @property
    def is_open(self) -> bool:
        return self._opened

    @property
    def connected(self) -> bool:
        return self._cam is not None

    @property
    def instant_camera(self) -> Any:
        """The live pylon ``InstantCamera`` (None while disconnected), for diagnostics and the
        emulator's fault commands in tests. It is replaced on every reconnect: do not keep it."""
        return self._cam

    def open(self) -> None:
        if self._opened:
            return
        self._closing.clear()
        check_sigalrm()
        self._connect()
        self._opened = True
        open_cameras.add(self)

    def close(self) -> None:
        """Stop grabbing and release the camera; safe from any thread, idempotent."""
        self._closing.set()
        if not self._grab_lock.acquire(timeout=CLOSE_WAIT_S):
            with self._dev_lock:
                cam = self._cam
            if cam is not None:
                log.warning("grab did not return within %.1f s; stopping pylon", CLOSE_WAIT_S)
                self._quietly(cam.StopGrabbing)
            self._grab_lock.acquire()
        try:
            with self._dev_lock:
                cam, self._cam = self._cam, None
            if cam is not None:
                self._teardown(cam)
            if self._opened:
                log.info("Basler camera %s closed (%s)", self._serial, self._stats_text())
            self._opened = False
            open_cameras.discard(self)
        finally:
            self._grab_lock.release()

    def _connect(self) -> None:
        cam = self._factory(self._serial)
        try:
            cam.RegisterConfiguration(
                self._handler, pylon.RegistrationMode_Append, pylon.Cleanup_None
            )
            try:
                cam.Open()
            except genicam.GenericException as exc:
                raise open_error(exc, self._serial) from None
            info = cam.GetDeviceInfo()
            self._serial = str(info.GetSerialNumber()) or self._serial
            self._device = {
                "serial": self._serial,
                "model": str(info.GetModelName()),
                "device_class": str(info.GetDeviceClass()),
                "friendly_name": str(info.GetFriendlyName()),
            }
            self._removed.clear()
            try:
                self._applied = features.apply_settings(
                    cam.GetNodeMap(), cam.GetTLNodeMap(), self._settings
                )
                if self._pfs is not None:
                    load_pfs(cam.GetNodeMap(), self._pfs, self._camera_name())
                self._start_grabbing(cam)
            except genicam.GenericException as exc:
                raise CameraError(f"cannot configure Basler camera {self._serial}: {exc}") from None
        except BaseException:
            self._teardown(cam)
            raise
        self._starved_s = 0.0
        with self._dev_lock:
            self._cam = cam
        log.info(
            "Basler camera %s (%s) grabbing: %s",
            self._serial,
            self._device["model"],
            features.read_back(cam.GetNodeMap()),
        )

    def _start_grabbing(self, cam: Any) -> None:
        strategy = self._settings.grab_strategy
        if strategy == "one_by_one":
            cam.StartGrabbing(pylon.GrabStrategy_OneByOne)
        elif strategy == "latest_images":
            cam.OutputQueueSize.Value = self._settings.output_queue_size
            cam.StartGrabbing(pylon.GrabStrategy_LatestImages)
        else:
            cam.StartGrabbing(pylon.GrabStrategy_LatestImageOnly)

    @staticmethod
    def _quietly(call: Callable[[], Any]) -> None:
        try:
            call()
        except Exception as exc:  # a removed device refuses most calls; that is expected
            log.debug("ignored while releasing the camera: %s", exc)

    def _teardown(self, cam: Any) -> None:
        self._quietly(cam.StopGrabbing)
        self._quietly(cam.Close)
        self._quietly(cam.DestroyDevice)
        # A traceback can keep this InstantCamera alive in a reference cycle; if the garbage
        # collector then freed our handler first, the camera's destructor would call into a
        # dead Python object (a segfault). Deregistered, the camera no longer points at it.
        self._quietly(lambda: cam.DeregisterConfiguration(self._handler))

    # --- grabbing --------------------------------------------------------------------

    def grab(self, timeout_s: float = 1.0) -> Frame:
        if not self._opened:
            raise CameraError("Basler camera is not open")
        deadline = time.monotonic() + timeout_s
        with self._grab_lock:
            while True:
                if self._closing.is_set():
                    raise CameraError("Basler camera closed while grabbing")
                if self._cam is None:
                    self._reconnect_or_raise(deadline)
                    continue
                cam = self._cam
                if self._removed.is_set() or self._device_removed(cam):
                    self._lose_device("pylon reported the device removed")
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(
                        f"no frame from Basler camera {self._serial} in {timeout_s} s"
                    )
                frame = self._retrieve(cam, min(remaining, RETRIEVE_SLICE_S))
                if frame is not None:
                    return frame

    def _device_removed(self, cam: Any) -> bool:
        try:
            return bool(cam.IsCameraDeviceRemoved())
        except Exception:
            return True

    def _retrieve(self, cam: Any, wait_s: float) -> Frame | None:
        started = time.monotonic()
        try:
            result = cam.RetrieveResult(max(1, int(wait_s * 1000)), pylon.TimeoutHandling_Return)
        except genicam.GenericException as exc:
            if self._closing.is_set():
                raise CameraError("Basler camera closed while grabbing") from None
            self._lose_device(f"RetrieveResult failed: {exc}")
        with result:
            if not result.IsValid():
                self._starved_s += time.monotonic() - started
                watchdog = self._settings.effective_watchdog_s()
                if self._starved_s > watchdog:
                    self._lose_device(
                        f"no frame for {self._starved_s:.1f} s (watchdog {watchdog:g} s)"
                    )
                return None
            self._starved_s = 0.0
            if not result.GrabSucceeded():
                self._count_failed(result)
                return None
            cpu0, wall0 = time.thread_time(), time.perf_counter()
            image = self._converter.to_bgr(result)
            cpu_ms = (time.thread_time() - cpu0) * 1e3
            wall_ms = (time.perf_counter() - wall0) * 1e3
            skipped = int(result.NumberOfSkippedImages)
            block_id = int(result.BlockID)
            device_ts = int(result.TimeStamp)
        # Ids run on across reconnects (the camera's own BlockID restarts at 0), with a gap
        # wherever LatestImageOnly dropped frames nobody consumed.
        frame_id = self._last_frame_id + 1 + skipped
        self._last_frame_id = frame_id
        self.stats.frames += 1
        self.stats.skipped += skipped
        return Frame(
            image=image,
            frame_id=frame_id,
            timestamp_s=time.monotonic(),
            skipped=skipped,
            meta={
                "serial": self._serial,
                "block_id": block_id,
                "device_timestamp": device_ts,
                "failed_total": self.stats.failed,
                "reconnects": self.stats.reconnects,
                "convert_cpu_ms": cpu_ms,
                "convert_wall_ms": wall_ms,
            },
        )

    def _count_failed(self, result: Any) -> None:
        self.stats.failed += 1
        self.stats.last_failure = f"{result.ErrorCode:#x}: {result.ErrorDescription}"
        now = time.monotonic()
        if now - self._last_failed_log > 5.0:  # a burst of bad buffers must not flood the log
            self._last_failed_log = now
            log.warning(
                "Basler camera %s: failed frame (%s); %d failed so far",
                self._serial,
                self.stats.last_failure,
                self.stats.failed,
            )

    # --- removal and reconnect -------------------------------------------------------

    def _lose_device(self, reason: str) -> NoReturn:
        """Release the device and raise CameraDisconnected; later grabs reconnect."""
        with self._dev_lock:
            cam, self._cam = self._cam, None
        if cam is not None:
            self._teardown(cam)
        self.stats.removals += 1
        self._disconnected_at = time.monotonic()
        self._next_try_at = self._disconnected_at
        self._failures_in_row = 0
        self._starved_s = 0.0
        log.warning("Basler camera %s lost: %s", self._serial, reason)
        raise CameraDisconnected(f"Basler camera {self._serial} lost: {reason}")

    def _backoff_s(self) -> float:
        first, longest = self._settings.reconnect_backoff_s
        return min(longest, first * 2 ** max(0, self._failures_in_row - 1))

    def _reconnect_or_raise(self, deadline: float) -> None:
        """Try to reconnect when the back-off allows; raise CameraDisconnected otherwise."""
        if not self._settings.reconnect:
            raise CameraDisconnected(f"Basler camera {self._serial} is gone (reconnect is off)")
        wait = self._next_try_at - time.monotonic()
        if wait > 0:
            if self._closing.wait(min(wait, max(0.0, deadline - time.monotonic()))):
                raise CameraError("Basler camera closed while grabbing")
            if time.monotonic() < self._next_try_at:
                raise CameraDisconnected(
                    f"Basler camera {self._serial} is gone; next reconnect try in "
                    f"{self._next_try_at - time.monotonic():.1f} s"
                )
        try:
            self._connect()
        except CameraError as exc:
            self._failures_in_row += 1
            self.stats.reconnect_failures += 1
            self._next_try_at = time.monotonic() + self._backoff_s()
            raise CameraDisconnected(
                f"Basler camera {self._serial} is gone; reconnect failed ({exc}); "
                f"next try in {self._backoff_s():.1f} s"
            ) from None
        self.stats.reconnects += 1
        down = time.monotonic() - (self._disconnected_at or time.monotonic())
        log.info("Basler camera %s reconnected after %.2f s", self._serial, down)

    def reconnect(self) -> None:
        """Drop the device and connect again now (settings re-applied)."""
        with self._grab_lock:
            with self._dev_lock:
                cam, self._cam = self._cam, None
            if cam is not None:
                self._teardown(cam)
            self._connect()
            self.stats.reconnects += 1

    # --- settings --------------------------------------------------------------------

    def apply(self, settings: BaslerSettings) -> features.Report:
        """Switch to new settings while open (grabbing restarts); kept for reconnects."""
        with self._grab_lock:
            self._settings = settings
            cam = self._cam
            if cam is None:
                return {}
            try:
                cam.StopGrabbing()
                self._applied = features.apply_settings(
                    cam.GetNodeMap(), cam.GetTLNodeMap(), settings
                )
                self._start_grabbing(cam)
            except genicam.GenericException as exc:
                raise CameraError(
                    f"cannot apply settings to camera {self._serial}: {exc}"
                ) from None
            return self._applied

    def save_settings(self, path: str | Path) -> Path:
        """Save the app-level settings (TOML, loadable on any camera model)."""
        return save_settings(path, self._settings)

    def export_pfs(self, path: str | Path) -> Path:
        """Write the camera's full feature set as a pylon .pfs file (for this model only)."""
        with self._dev_lock:
            cam = self._cam
        if cam is None:
            raise CameraError("cannot export a .pfs: the Basler camera is not connected")
        return save_pfs(cam.GetNodeMap(), path)

    def load_pfs(self, path: str | Path) -> None:
        """Load a .pfs (validated) into the camera; grabbing is stopped while it loads.

        The file is loaded again after every reconnect, on top of the app-level settings.
        """
        source = Path(path)
        with self._grab_lock:
            cam = self._cam
            if cam is None:
                raise CameraError("cannot load a .pfs: the Basler camera is not connected")
            cam.StopGrabbing()
            try:
                load_pfs(cam.GetNodeMap(), source, self._camera_name())
                self._pfs = source
            finally:
                self._start_grabbing(cam)

    def _camera_name(self) -> str:
        return f"{self._serial} ({self._device.get('model', '?')})"

    # --- reporting -------------------------------------------------------------------

    def _stats_text(self) -> str:
        s = self.stats
        return (
            f"{s.frames} frames, {s.skipped} skipped, {s.failed} failed, "
            f"{s.removals} removals, {s.reconnects} reconnects"
        )

    def info(self) -> dict[str, Any]:
        with self._dev_lock:
            cam = self._cam
        current: dict[str, Any] = {}
        if cam is not None:
            try:
                current = features.read_back(cam.GetNodeMap())
            except Exception as exc:
                current = {"error": str(exc)}
        return {
            "name": self.name,
            **self._device,
            "connected": cam is not None,
            "current": current,
            "applied": self._applied,
            "stats": asdict(self.stats),
            "settings": self._settings.model_dump(mode="json"),
        }

    def __repr__(self) -> str:
        return f"BaslerCamera(serial={self._serial!r}, open={self._opened})"
