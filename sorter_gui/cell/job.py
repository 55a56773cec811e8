"""The sorting job as a plain, blocking state machine (no Qt): the CLI runs it directly and the
GUI runs it inside :class:`sorter_gui.cell.job_service.JobService`'s worker thread.

idle → capturing → detecting → planning → picking → verifying → (retry: planning …) → done,
or paused (between picks: by the operator, or while the camera or the records are away) /
stopped (operator or e-stop) / faulted (an error) / interrupted (a signal ended the process).

Records: each pick attempt's row is written before the arm moves (``picking``) and updated the
moment its outcome is known (``picked`` / ``failed`` / ``interrupted``, then ``done`` /
``missed`` after verification), each its own transaction. A write that fails is kept and the job
pauses before the next motion until it is written (:mod:`sorter_gui.cell.records_writer`). A
job can resume an unfinished one (``resume=job_id``): it re-detects, settles the attempts whose
outcome was open (:mod:`sorter_gui.cell.resume`) and picks every part still on the table.

Parts are named by the detector's part names (``JobSettings.part_names``) and dropped in the bin
of their name. With a reject bin (``JobSettings.reject_bin``), the parts still on the table once
every retry round is spent get one more round, into the reject bin: the job gives up sorting
them and clears them aside.

By concern: :mod:`~sorter_gui.cell.job_control` holds the state and the operator's controls,
:mod:`~sorter_gui.cell.job_picking` the pick policy (re-looks, arm faults, grading),
:mod:`~sorter_gui.cell.job_recorder` the records, :mod:`~sorter_gui.cell.job_tally` the counts
and the summary, :mod:`~sorter_gui.cell.job_events` what the job reports,
:mod:`~sorter_gui.cell.job_drift` each look checked for a camera that moved; this module runs
the rounds.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from sorter_gui.cell.grasp_room import LeftReason, TableLook
from sorter_gui.cell.job_control import JobControl
from sorter_gui.cell.job_drift import DriftGuard
from sorter_gui.cell.job_events import JobEvents, PickOutcome, PlannedRound, subscribe
from sorter_gui.cell.job_looks import Looker, left_parts, stranger_entry
from sorter_gui.cell.job_picking import RoundPicker
from sorter_gui.cell.job_recorder import JobRecorder
from sorter_gui.cell.job_settings import (
    ArmLane,
    Capture,
    Detect,
    JobCancelled,
    JobSettings,
    PlanFn,
)
from sorter_gui.cell.job_singulate import Singulator
from sorter_gui.cell.job_tally import JobTally, settled_counts, status_counts
from sorter_gui.cell.record_types import PickRecord
from sorter_gui.cell.records import JobRecords
from sorter_gui.cell.tasks import PickTask
from sorter_gui.domain.arm import ArmError, ArmStopped, Pose
from sorter_gui.domain.states import JobEventKind, JobState, PickStatus, RoundKind
from sorter_gui.hardware.camera import CameraError, Frame
from sorter_gui.planning import PlanItem, PlanProblem
from sorter_gui.planning.problem import order_length

log = logging.getLogger(__name__)
CLEAR_MM = 1.0  # the arm this near the look pose is there
AIMED_MM = 3.0  # a miss this near a part's centre was a grasp at that part


class SortJob:
    """One sorting job. ``run()`` blocks until the job ends; the control methods (pause, resume,
    stop, estop, interrupt) are thread-safe and may be called while it runs. ``resume``: the id
    of an unfinished job in ``records`` to continue instead of starting a new one. Listeners
    connect to ``events`` (:class:`~sorter_gui.cell.job_events.JobEvents`); ``listener``: an
    object whose methods named as those events are connected to them."""

    def __init__(
        self,
        settings: JobSettings,
        capture: Capture,
        detect: Detect,
        plan_fn: PlanFn,
        arm: ArmLane,
        listener: object = None,
        records: JobRecords | None = None,
        resume: int | None = None,
    ) -> None:
        if resume is not None and records is None:
            raise ValueError("resuming a job needs its records")
        self.settings = settings
        self._arm = arm
        capture = self._clear_view(capture)
        self._capture = capture
        self._detect = detect
        self._plan = plan_fn
        self.events = JobEvents()
        if listener is not None:
            subscribe(self.events, listener)
        self._resume_id = resume
        self.control = JobControl(self.events, settings.retry_interval_s)
        self.recorder = JobRecorder(records, self.control, settings.frame_jpeg_quality)
        self.tally = JobTally(self.events)
        self.drift = DriftGuard(
            settings.drift,
            settings.on_drift,
            settings.mapping,
            capture,
            self.control,
            self.recorder,
            self.events,
        )
        self._picker = RoundPicker(
            settings,
            arm,
            capture,
            self._tasks,
            self.control,
            self.recorder,
            self.tally,
            self.events,
        )
        self._singulator = Singulator(settings, arm, self.control, self.recorder, self.tally)
        self._looker = Looker(
            settings.mapping, settings.bins, settings.grip_z_mm, settings.part_names, settings.room
        )
        self._strangers_noted: set[tuple[int, int]] = set()
        self._misses: list[tuple[float, ...]] = []  # where grasps missed (mm)
        self._looked_round = 0  # the round the last look is on record as
        self.summary: dict[str, Any] = {}

    # --- control (any thread) ----------------------------------------------------------

    def pause(self) -> None:
        self.control.pause()

    def resume(self) -> None:
        self.control.resume()

    def stop(self) -> None:
        self.control.stop()

    def estop(self) -> None:
        """Mark the job e-stopped; the caller stops the arm itself (the e-stop lane)."""
        self.control.estop()

    def interrupt(self, reason: str) -> None:
        """The process is going away (a signal): end as ``interrupted`` with ``reason``, so the
        job can be resumed. Like :meth:`estop`, the caller stops the arm itself."""
        self.control.interrupt(reason)

    def fault(self, reason: str) -> None:
        """The job's thread failed outside :meth:`run`: the job is faulted."""
        self.control.set_state(JobState.FAULTED, reason)

    # --- what it holds (read from any thread) ---------------------------------------------

    @property
    def state(self) -> JobState:
        return self.control.state

    @property
    def reason(self) -> str:
        return self.control.reason

    @property
    def paused_requested(self) -> bool:
        return self.control.paused_requested

    @property
    def records_pending(self) -> int:
        """Record writes kept in memory because the database refused them."""
        return self.recorder.pending

    @property
    def job_id(self) -> int:
        return self.recorder.job_id

    @property
    def session(self) -> int:
        return self.recorder.session

    @property
    def settled(self) -> list[tuple[PickRecord, PickStatus]]:
        return self.recorder.settled

    @property
    def outcomes(self) -> list[PickOutcome]:
        return self.tally.outcomes

    @property
    def phase_seconds(self) -> dict[JobState, float]:
        return self.tally.phase_seconds

    @property
    def arm_seconds(self) -> float:
        return self.tally.arm_seconds

    # --- running ---------------------------------------------------------------------

    def _timed(self, phase: JobState, fn: Callable[[], Any]) -> Any:
        self.control.check()
        self.control.set_state(phase)
        t0 = time.monotonic()
        try:
            return fn()
        finally:
            self.tally.phase_seconds[phase] += time.monotonic() - t0

    def run(self) -> dict[str, Any]:
        t_start = time.monotonic()
        found: list[PickTask] = []
        remaining: list[PickTask] = []
        path = {"planned": 0.0, "detection_order": 0.0}
        rounds = retries = deferred_rounds = 0
        control, recorder = self.control, self.recorder
        look: TableLook | None = None
        frame: Frame | None = None
        left: list[dict[str, Any]] = []  # each part left, when the job ends needing a person
        try:
            recorder.open(self._resume_id, self.settings.config_snapshot)
            start_pose = self._arm.pose()
            here = (start_pose.x, start_pose.y)
            frame = self._timed(JobState.CAPTURING, lambda: self._capture_frame(time.monotonic()))
            look = self._timed(JobState.DETECTING, lambda: self._look(frame, 0))
            remaining = [p.task for p in look.parts]
            recorder.round(0, RoundKind.DETECT, frame, remaining)
            self._note_strangers(look)
            if self._resume_id is not None:
                recorder.settle(remaining, self.settings.resume_radius_mm)
                self.events.resumed.emit(self.job_id, self.session, tuple(self.settled))
            found = list(remaining)
            self.events.detected.emit(0, frame, tuple(found))
            self.events.looked.emit(0, frame, look)
            self.tally.found(len(found))
            log.info("found %d parts", len(found))
            while remaining:
                pickable = look.free
                if retries > self.settings.max_retries:  # the reject round
                    reject = self.settings.reject_bin
                    pickable = [t.to_reject_bin(reject) for t in pickable]  # type: ignore[arg-type]
                    why = f"round {rounds}: {len(pickable)} part(s) given up, into the reject bin"
                    log.info(why)
                    recorder.note(JobEventKind.REJECTED, why)
                if not pickable:
                    push = None if self._singulator.spent else self._singulator.plan(look)
                    if push is None:
                        break  # only deferred parts, and no push frees one: a person's turn
                    self._singulator.push(push)
                    frame, look, remaining = self._fresh_look(rounds)
                    continue
                deferred = len(look.deferred)
                planned = self._timed(
                    JobState.PLANNING,
                    lambda r=rounds, t=pickable, h=here: self._plan_round(r, t, h),
                )
                if rounds == 0:
                    path["planned"] = planned.length_mm
                    path["detection_order"] = planned.detection_order_mm
                picked = self._picker.pick_round(
                    rounds, planned.ordered, last=retries >= self.settings.max_retries
                )
                if picked:
                    last = picked[-1]
                    here = (last.task.drop[0], last.task.drop[1])
                frame, look, remaining = self._fresh_look(rounds, verify=True)
                self._picker.grade(picked, remaining)
                self._misses += [
                    o.task.pick[:2]
                    for o in picked
                    if o.status in (PickStatus.MISSED, PickStatus.FAILED)
                ]
                look = self._with_misses(look)  # the look came before this round's grading
                if not remaining:
                    break
                if deferred and deferred_rounds < self.settings.max_deferred_rounds:
                    deferred_rounds += 1  # parts waited for their neighbours: not a retry
                elif retries >= self.settings.last_round:
                    break
                else:
                    retries += 1
                rounds += 1
            recorder.flush()
            left = [] if look is None else left_parts(look, self.drift.mapping)
            # part-sized foreground no detection explains: the table only looks clear
            if remaining or any(entry["reason"] == LeftReason.UNSEEN for entry in left):
                self._needs_operator(frame, left, rounds, retries)
            else:
                rejected = self.tally.counts.rejected
                note = f" ({rejected} part(s) in the reject bin)" if rejected else ""
                control.set_state(JobState.DONE, "table clear" + note)
        except JobCancelled:
            control.set_state(*control.ended())
        except (ArmError, CameraError, TimeoutError, KeyError, OSError) as exc:  # the cell said why
            log.error("job faulted: %s", exc)
            control.set_state(JobState.FAULTED, f"{type(exc).__name__}: {exc}")
        except Exception as exc:  # a bug or a library failure: keep the traceback in the log
            log.exception("job faulted")
            control.set_state(JobState.FAULTED, f"{type(exc).__name__}: {exc}")
        self.summary = {
            "state": self.state.value,
            "reason": self.reason,
            **self.tally.summary(
                self.settings.part_names,
                found,
                remaining,
                path,
                rounds,
                time.monotonic() - t_start,
            ),
            "session": self.session,
            "settled": settled_counts(self.settled),
            "job_picks": status_counts(recorder.statuses),
            "obstacles": [] if look is None else [stranger_entry(s) for s in look.strangers],
            "pushes": list(self._singulator.tried),
            "drift": self.drift.summary(),
        }
        if self.state is JobState.NEEDS_OPERATOR and look is not None and frame is not None:
            self.summary["left"] = left
            # the frame is in the records as this round's (the last look's)
            self.summary["left_frame"] = {"round": self._looked_round, "frame_id": frame.frame_id}
        recorder.close(self.state, self.summary, self.settings.retry_interval_s)
        self.events.finished.emit(self.summary)
        return self.summary

    def _fresh_look(
        self, round: int, verify: bool = False
    ) -> tuple[Frame, TableLook, list[PickTask]]:
        """A new frame and its look, on record as the frame round + 1 is planned from."""
        after = time.monotonic()
        frame = self._timed(JobState.CAPTURING, lambda: self._capture_frame(after))
        look = self._timed(JobState.VERIFYING, lambda: self._look(frame, round + 1))
        remaining = [p.task for p in look.parts]
        self.recorder.round(round + 1, RoundKind.VERIFY, frame, remaining)
        self._looked_round = round + 1
        self._note_strangers(look)
        if verify:
            self.events.verified.emit(round, frame, tuple(remaining))
        self.events.looked.emit(round + 1, frame, look)
        return frame, look, remaining

    def _note_strangers(self, look: TableLook) -> None:
        for stranger in look.strangers:
            key = (round(stranger.footprint.centre[0]), round(stranger.footprint.centre[1]))
            if key in self._strangers_noted:
                continue
            self._strangers_noted.add(key)
            self.recorder.note(
                JobEventKind.OBSTACLE,
                f"{stranger.id} at ({key[0]}, {key[1]}) mm: an obstacle, never picked "
                f"({stranger.why})",
            )

    def _needs_operator(
        self, frame: Frame | None, left: list[dict[str, Any]], rounds: int, retries: int
    ) -> None:
        counts: dict[str, int] = {}
        for entry in left:
            counts[entry["reason"]] = counts.get(entry["reason"], 0) + 1
        why = ", ".join(f"{n} {r}" for r, n in counts.items())
        reason = (
            f"{len(left)} part(s) left after {rounds} round(s), {retries} retry round(s): {why}"
        )
        self.recorder.note(JobEventKind.NEEDS_OPERATOR, reason)
        if frame is not None:
            self.events.needs_operator.emit(frame, tuple(left))
        self.control.set_state(JobState.NEEDS_OPERATOR, reason)

    def _clear_view(self, capture: Capture) -> Capture:
        """``capture`` with the arm first moved to ``settings.look_from`` (at approach height)
        when it is elsewhere: the arm and its shadow out of the frame the job looks at."""
        look_from = self.settings.look_from
        if look_from is None:
            return capture

        def clear_then_capture(after: float) -> Frame:
            here = self._arm.pose()
            z = self.settings.approach_z_mm
            if math.dist((here.x, here.y, here.z), (*look_from, z)) > CLEAR_MM:
                t0 = time.monotonic()
                try:
                    self._arm.move_clear(Pose(look_from[0], look_from[1], z, here.r))
                except ArmStopped as exc:
                    if not self.control.stopping:
                        self.control.external_stop = str(exc)
                    raise JobCancelled from None
                finally:
                    self.tally.arm_seconds += time.monotonic() - t0
                after = max(after, time.monotonic())  # a frame taken once the arm is there
            return capture(after)

        return clear_then_capture

    def _capture_frame(self, after: float) -> Frame:
        return self.control.wait_out(
            lambda: self._capture(after),
            (CameraError, TimeoutError),
            "camera",
            self.settings.camera_wait_s,
            note=self.recorder.state,
        )

    # --- detection, planning ----------------------------------------------------------

    def _tasks(self, frame: Frame, round: int) -> list[PickTask]:
        return [p.task for p in self._look(frame, round).parts]

    def _look(self, frame: Frame, round: int) -> TableLook:
        frame = self.drift.checked(frame)  # the camera where the mapping says, or paused
        self._looker.mapping = self.drift.mapping  # an accepted shift corrects every look
        image = self.drift.for_detector(frame)  # the fiducials painted over: not parts, not clutter
        detections = self.drift.off_marks(self._detect(image))
        return self._with_misses(self._looker.look(detections, image, f"r{round}p"))

    def _with_misses(self, look: TableLook) -> TableLook:
        """``look`` with what the grasps that missed say about the parts there."""
        if self.settings.room is None or not self._misses:
            return look
        # a part grasped at every retry where it lies now is left to a person, so the job can
        # turn to the blocked ones (and an empty jaw never keeps a round going)
        radius, most = self.settings.match_radius_mm, self.settings.max_retries + 1
        parts = []
        under: dict[str, str] = {}  # part id -> the part taken to lie on it
        covers = {p.task.id: p.by for p in look.parts if p.reason == LeftReason.COVERED}
        for part in look.parts:
            tries = sum(1 for m in self._misses if math.dist(m, part.task.pick[:2]) <= radius)
            aimed = any(math.dist(m, part.task.pick[:2]) <= AIMED_MM for m in self._misses)
            upper = part.overlaps[0] if part.overlaps else ""
            if part.free and aimed and upper:
                # missed where it overlaps another: it was the one underneath after all; or,
                # where that one is taken to lie under this one, the two are only in each
                # other's way (a push may part them)
                mutual = under.get(upper) == part.task.id or covers.get(upper) == part.task.id
                kind = LeftReason.BLOCKED if mutual else LeftReason.COVERED
                under[part.task.id] = upper
                detail = f"in the way of {upper}" if mutual else f"under {upper}"
                part = replace(part, reason=kind, by=upper, detail=detail)
            elif part.free and tries >= most:
                part = replace(
                    part, reason=LeftReason.MISSED, detail=f"grasped {tries} times, still there"
                )
            parts.append(part)
        return replace(look, parts=tuple(parts))

    def _plan_round(
        self, round: int, tasks: Sequence[PickTask], here: tuple[float, float]
    ) -> PlannedRound:
        items = tuple(
            PlanItem(id=t.id, pick=(t.pick[0], t.pick[1]), drop=(t.drop[0], t.drop[1]))
            for t in tasks
        )
        problem = PlanProblem(start=here, items=items)
        result = self._plan(
            problem, lambda s: self.events.generation.emit(round, s), lambda: self.control.stopping
        )
        self.control.check()
        pixels = self.drift.mapping.table_to_pixel([here, *(t.drop[:2] for t in tasks)])
        start_px, *drops_px = ((float(u), float(v)) for u, v in pixels)
        planned = PlannedRound(
            round,
            problem,
            tuple(tasks),
            result,
            order_length(problem, range(len(items))),
            start_px,
            tuple(drops_px),
        )
        self.tally.planned(len(tasks))
        self.events.planned.emit(planned)
        return planned
