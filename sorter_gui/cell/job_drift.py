"""The job's guard against a camera that moved since calibration (no Qt).

Every look the job takes before it picks (the first detection, each verification, each
re-look at an uncertain part) is checked against the table's fiducials
(:func:`sorter_gui.calibration.drift.measure_drift`) before anything is detected in it. Beyond
the tolerance, what ``on_drift`` says: ``pause`` until the operator accepts the shift (the
mapping is corrected by it and the job goes on) or resumes without accepting (the job looks
again: a camera put back passes) or stops (to recalibrate, then resume the job); ``accept``
the shift at once; ``stop`` the job as faulted (:class:`CameraMoved`), to be resumed once the
camera is calibrated again. A look that sees too few fiducials to say (covered, or the camera
moved far) pauses too, without a shift to accept, and stops the job in the other two modes.
Each event is in the job's records and its summary.

The marks are the table's, never parts: the detector is given the frame with the marks painted
over (both detectors see them as objects, and they draw a diffusion detector's proposals away
from the parts), and a detection on a mark is dropped all the same.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from sorter_gui.calibration.drift import (
    DriftReading,
    DriftSettings,
    corrected_mapping,
    measure_drift,
)
from sorter_gui.calibration.fiducial_mask import FiducialMask
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.job_control import JobControl
from sorter_gui.cell.job_events import JobEvents
from sorter_gui.cell.job_recorder import JobRecorder
from sorter_gui.cell.job_settings import Capture, OnDrift
from sorter_gui.domain.states import JobEventKind, RecordedState
from sorter_gui.hardware.camera import CameraError, Frame
from sorter_gui.vision.detection import Detection

log = logging.getLogger(__name__)


class CameraMoved(CameraError):
    """The camera moved since calibration and the job stops for it (``on_drift = "stop"``)."""


class DriftGuard:
    """Checks each look; holds the mapping in use (the calibration's, corrected by each shift
    accepted). :meth:`accept` may be called from any thread; the rest runs in the job's."""

    def __init__(
        self,
        settings: DriftSettings | None,
        on_drift: OnDrift,
        mapping: PlanarMapping,
        capture: Capture,
        control: JobControl,
        recorder: JobRecorder,
        events: JobEvents,
    ) -> None:
        self.settings = settings
        self.on_drift = on_drift
        self.mapping = mapping
        self._capture = capture
        self._control = control
        self._recorder = recorder
        self._events = events
        self._accepted = threading.Event()
        self.pending: DriftReading | None = None  # the shift the job is paused for
        self.checks = 0
        self.unsure = 0
        self.seconds: list[float] = []
        self.log: list[dict[str, Any]] = []  # each look that failed the check, and the outcome

    # --- any thread --------------------------------------------------------------------
    def accept(self) -> None:
        """The operator accepts the shift the job is paused for: correct the mapping, go on."""
        if self.pending is not None:
            self._accepted.set()
            self._control.resume()

    # --- the job's thread ----------------------------------------------------------------
    def checked(self, frame: Frame) -> Frame:
        """``frame`` once the camera is where the mapping says (or the shift was accepted); a
        fresh frame when the operator resumed without accepting. Raises
        :class:`CameraMoved` (``on_drift = "stop"``) or ``JobCancelled`` (stopped)."""
        if self.settings is None:
            return frame
        while True:
            reading = self._read(frame)
            if reading.sure and not reading.moved:
                return frame
            why = reading.describe()
            log.warning("frame %d: %s", frame.frame_id, why)
            if reading.moved and self.on_drift == "accept":
                self._correct(frame, reading, "accepted automatically")
                return frame
            if self.on_drift != "pause":  # stop, or a camera that cannot be checked
                self._note(frame, reading, "job stopped")
                then = "recalibrate" if reading.sure else "clear the fiducials or recalibrate"
                raise CameraMoved(f"{why}: {then}, then resume the job")
            if reading.sure:
                reason = f"{why}: recalibrate, or accept the shift"
            else:
                reason = f"{why}: clear the fiducials and resume, or stop and recalibrate"
            if self._pause(frame, reading, reason):
                return frame
            frame = self._capture(time.monotonic())  # resumed as it was: look again

    def mask(self) -> FiducialMask | None:
        """The fiducials where the job's mapping (corrected by an accepted shift) puts them."""
        if self.settings is None or not self.settings.fiducials_mm:
            return None
        return FiducialMask(self.settings.fiducials_mm, self.settings.radius_mm, self.mapping)

    def for_detector(self, frame: Frame) -> np.ndarray:
        """The frame's image as the detector gets it: the fiducials painted over."""
        mask = self.mask()
        return frame.image if mask is None else mask.paint(frame.image)

    def off_marks(self, detections: Sequence[Detection]) -> list[Detection]:
        """The detections that are not a fiducial seen as a part (or as a stranger)."""
        mask = self.mask()
        return list(detections) if mask is None else mask.off_marks(detections)

    def summary(self) -> dict[str, Any]:
        """For the job's summary: how many looks were checked, at what cost, what was found."""
        if self.settings is None:
            return {"checked": False}
        ms = sorted(1000 * s for s in self.seconds)
        return {
            "checked": True,
            "looks": self.checks,
            "unsure": self.unsure,
            "moved": sum(1 for e in self.log if e["moved"]),
            "ms_median": round(ms[len(ms) // 2], 2) if ms else None,
            "ms_max": round(ms[-1], 2) if ms else None,
            "tolerance_px": self.settings.tolerance_px,
            "events": list(self.log),
        }

    def _read(self, frame: Frame) -> DriftReading:
        assert self.settings is not None
        reading = measure_drift(frame.image, self.mapping, self.settings)
        self.checks += 1
        self.seconds.append(reading.seconds)
        self.unsure += not reading.sure
        self._events.drift_checked.emit(frame, reading)
        return reading

    def _pause(self, frame: Frame, reading: DriftReading, reason: str) -> bool:
        """Paused until the operator answers; True when the shift was accepted."""
        control = self._control
        previous = control.state
        self._accepted.clear()
        self.pending = reading if reading.moved else None  # only a measured shift is accepted
        self._recorder.state(RecordedState.PAUSED, reason)
        try:
            control.pause_until_resumed(reason)
        finally:
            self.pending = None
        self._recorder.state(RecordedState.RUNNING, "resumed by operator")
        control.set_state(previous)
        if self._accepted.is_set():
            self._correct(frame, reading, "accepted by operator")
            return True
        self._note(frame, reading, "resumed without accepting: looking again")
        return False

    def _correct(self, frame: Frame, reading: DriftReading, how: str) -> None:
        self.mapping = corrected_mapping(self.mapping, reading)
        self._note(frame, reading, f"{how}: mapping corrected")

    def _note(self, frame: Frame, reading: DriftReading, action: str) -> None:
        text = f"frame {frame.frame_id}: {reading.describe()}; {action}"
        log.info(text)
        self._recorder.note(JobEventKind.DRIFT, text)
        self.log.append({"frame": frame.frame_id, "action": action, **reading.to_dict()})
