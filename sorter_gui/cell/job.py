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
"""

from __future__ import annotations

import enum
import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, TypeVar

import cv2
import numpy as np

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.records import (
    JobRecords,
    PickRecord,
    RecordOp,
    RecordsUnavailable,
    RoundRecord,
    owner_of_this_process,
)
from sorter_gui.cell.records_writer import RecordsWriter
from sorter_gui.cell.resume import pending_attempts, settle_pending
from sorter_gui.cell.tasks import PickTask, Point3, remaining_near, tasks_from_detections
from sorter_gui.domain.arm import (
    ArmAlarm,
    ArmError,
    ArmLimitError,
    ArmLinkError,
    ArmRecovery,
    ArmStopped,
    GripperState,
    PickParams,
    Pose,
)
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.hardware.camera import CameraError, Frame
from sorter_gui.planning import GenerationStats, PlanItem, PlanProblem, PlanResult
from sorter_gui.planning.problem import order_length
from sorter_gui.vision.detection import NUM_DIRECTIONS, Detection

log = logging.getLogger(__name__)

T = TypeVar("T")


class JobState(enum.Enum):
    IDLE = "idle"
    CAPTURING = "capturing"
    DETECTING = "detecting"
    PLANNING = "planning"
    PICKING = "picking"
    VERIFYING = "verifying"
    PAUSED = "paused"
    DONE = "done"
    STOPPED = "stopped"
    FAULTED = "faulted"
    INTERRUPTED = "interrupted"

    @property
    def finished(self) -> bool:
        return self in (JobState.DONE, JobState.STOPPED, JobState.FAULTED, JobState.INTERRUPTED)


PHASES = ("capturing", "detecting", "planning", "picking", "verifying")


class ArmLane(Protocol):
    """The serialised way to the arm (direct in the CLI, the arm service's thread in the GUI)."""

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams) -> None: ...

    def pose(self) -> Pose: ...

    def reconnect(self) -> ArmRecovery: ...


Capture = Callable[[float], Frame]  # a frame taken at or after the given time.monotonic()
Detect = Callable[[np.ndarray], list[Detection]]
PlanFn = Callable[[PlanProblem, Callable[[GenerationStats], None], Callable[[], bool]], PlanResult]


@dataclass(frozen=True)
class PickOutcome:
    """One pick attempt: status is ``picking`` while it runs, ``picked`` when the arm is done,
    then ``done`` (the part is gone), ``missed`` (verification still sees it) or ``failed``
    (the arm refused); ``interrupted`` when the motion was cut short (the outcome is settled
    by a resume: ``done`` or ``aborted``)."""

    task: PickTask
    round: int
    seq: int
    status: str
    error: str | None = None
    seconds: float = 0.0


@dataclass(frozen=True)
class PlannedRound:
    """One round's plan, whole, as the job made it: what a listener needs to show it without
    rebuilding the problem or reading an order out of task ids."""

    round: int
    problem: PlanProblem  # start: where the arm was; items: the tasks in detection order
    tasks: tuple[PickTask, ...]  # in detection order: ``problem.items[i]`` is ``tasks[i]``
    result: PlanResult  # ``result.order`` indexes ``tasks``; its lower bound and GA history
    detection_order_mm: float  # the path length when picking in detection order

    @property
    def ordered(self) -> tuple[PickTask, ...]:
        """The tasks in the order they are picked."""
        return tuple(self.tasks[i] for i in self.result.order)

    @property
    def length_mm(self) -> float:
        return float(self.result.length)

    @property
    def lower_bound_mm(self) -> float:
        """No order of these picks is shorter than this (the assignment relaxation)."""
        return float(self.result.lower_bound)


class JobEvents:
    """What a running job reports; every method is called in the job's thread."""

    def state_changed(self, state: JobState, reason: str) -> None: ...

    def detected(self, round: int, frame: Frame, tasks: Sequence[PickTask]) -> None: ...

    def generation(self, round: int, stats: GenerationStats) -> None: ...

    def planned(self, plan: PlannedRound) -> None: ...

    def pick_changed(self, outcome: PickOutcome) -> None: ...

    def verified(self, round: int, frame: Frame, remaining: Sequence[PickTask]) -> None: ...

    def resumed(
        self, job_id: int, session: int, settled: Sequence[tuple[PickRecord, str]]
    ) -> None: ...


@dataclass(frozen=True)
class JobSettings:
    mapping: PlanarMapping
    bins: Mapping[str, Point3]
    grip_z_mm: float
    approach_z_mm: float
    dwell_s: float
    max_retries: int = 2
    match_radius_mm: float = 12.0
    config_snapshot: dict[str, Any] = field(default_factory=dict)
    resume_radius_mm: float = 6.0  # a resumed attempt's part is still there within this
    retry_interval_s: float = 0.5  # while paused for the camera or the records
    camera_wait_s: float | None = 600.0  # then a camera that stays away faults the job
    frame_jpeg_quality: int = 90  # of the frames kept in the records (0: keep none)
    # a part whose angle is uncertain (low confidence, or class and angle disagree) is looked
    # at again, up to ``relooks`` times, rather than grasped blind; still uncertain, it waits
    # for the next round (in the last round it is grasped at the best angle seen)
    min_angle_confidence: float = 0.5
    relooks: int = 2
    # what Detection.category indexes (the detector's parts; the paper's by default)
    part_names: tuple[str, ...] = PAPER_PARTS
    reject_bin: Point3 | None = None  # where the parts the job gives up on go

    @property
    def last_round(self) -> int:
        """The last round: the retries, then the reject round where there is a reject bin."""
        return self.max_retries + (1 if self.reject_bin is not None else 0)


class JobCancelled(Exception):
    """Raised inside the job when stop or e-stop was requested."""


class SortJob:
    """One sorting job. ``run()`` blocks until the job ends; the control methods (pause, resume,
    stop, estop, interrupt) are thread-safe and may be called while it runs. ``resume``: the id
    of an unfinished job in ``records`` to continue instead of starting a new one."""

    def __init__(
        self,
        settings: JobSettings,
        capture: Capture,
        detect: Detect,
        plan_fn: PlanFn,
        arm: ArmLane,
        events: JobEvents | None = None,
        records: JobRecords | None = None,
        resume: int | None = None,
    ) -> None:
        if resume is not None and records is None:
            raise ValueError("resuming a job needs its records")
        self.settings = settings
        self._capture = capture
        self._detect = detect
        self._plan = plan_fn
        self._arm = arm
        self.events = events or JobEvents()
        self._records = records
        self._writer = RecordsWriter(records)
        self._resume_id = resume
        self._lock = threading.Lock()
        self._resume = threading.Event()
        self._resume.set()
        self._stop = threading.Event()
        self._estop = threading.Event()
        self.state = JobState.IDLE
        self.reason = ""
        self.job_id = 0
        self.session = 0
        self.phase_seconds = dict.fromkeys(PHASES, 0.0)
        self.arm_seconds = 0.0
        self.outcomes: list[PickOutcome] = []
        self.settled: list[tuple[PickRecord, str]] = []
        self.summary: dict[str, Any] = {}
        self._external_stop = ""
        self._interrupted = ""
        self._statuses: dict[tuple[int, int, int], str] = {}  # (session, round, seq) → status

    # --- control (any thread) ----------------------------------------------------------

    def pause(self) -> None:
        self._resume.clear()

    def resume(self) -> None:
        self._resume.set()

    def stop(self) -> None:
        self._stop.set()
        self._resume.set()

    def estop(self) -> None:
        """Mark the job e-stopped; the caller stops the arm itself (the e-stop lane)."""
        self._estop.set()
        self.stop()

    def interrupt(self, reason: str) -> None:
        """The process is going away (a signal): end as ``interrupted`` with ``reason``, so the
        job can be resumed. Like :meth:`estop`, the caller stops the arm itself."""
        self._interrupted = reason
        self.estop()

    @property
    def paused_requested(self) -> bool:
        return not self._resume.is_set()

    @property
    def records_pending(self) -> int:
        """Record writes kept in memory because the database refused them."""
        return self._writer.pending

    def _should_stop(self) -> bool:
        return self._stop.is_set()

    def _check(self) -> None:
        if self._stop.is_set():
            raise JobCancelled

    # --- running ---------------------------------------------------------------------

    def _set_state(self, state: JobState, reason: str = "") -> None:
        with self._lock:
            self.state = state
            self.reason = reason
        log.info("job %s%s", state.value, f": {reason}" if reason else "")
        self.events.state_changed(state, reason)

    def _timed(self, phase: str, fn: Callable[[], Any]) -> Any:
        self._check()
        self._set_state(JobState(phase))
        t0 = time.monotonic()
        try:
            return fn()
        finally:
            self.phase_seconds[phase] += time.monotonic() - t0

    def run(self) -> dict[str, Any]:
        t_start = time.monotonic()
        found: list[PickTask] = []
        remaining: list[PickTask] = []
        path = {"planned": 0.0, "detection_order": 0.0}
        rounds = 0
        try:
            self._open_record()
            start_pose = self._arm.pose()
            here = (start_pose.x, start_pose.y)
            frame = self._timed("capturing", lambda: self._capture_frame(time.monotonic()))
            remaining = self._timed("detecting", lambda: self._tasks(frame, 0))
            self._record_round(0, "detect", frame, remaining)
            if self._resume_id is not None:
                self._settle(remaining)
            found = list(remaining)
            self.events.detected(0, frame, found)
            log.info("found %d parts", len(found))
            while remaining:
                planned = self._timed(
                    "planning", lambda r=rounds, t=remaining, h=here: self._plan_round(r, t, h)
                )
                if rounds == 0:
                    path["planned"] = planned.length_mm
                    path["detection_order"] = planned.detection_order_mm
                picked = self._pick_round(rounds, planned.ordered)
                if picked:
                    last = picked[-1]
                    here = (last.task.drop[0], last.task.drop[1])
                after = time.monotonic()
                frame = self._timed("capturing", lambda a=after: self._capture_frame(a))
                remaining = self._timed(
                    "verifying", lambda f=frame, r=rounds: self._tasks(f, r + 1)
                )
                self._record_round(rounds + 1, "verify", frame, remaining)
                self.events.verified(rounds, frame, remaining)
                self._grade(picked, remaining)
                if not remaining or rounds >= self.settings.last_round:
                    break
                rounds += 1
                if rounds > self.settings.max_retries:  # the reject round
                    reject = self.settings.reject_bin
                    remaining = [t.to_reject_bin(reject) for t in remaining]  # type: ignore[arg-type]
                    why = f"round {rounds}: {len(remaining)} part(s) given up, into the reject bin"
                    log.info(why)
                    self._record_event("rejected", why)
            self._flush_records()
            if remaining:
                self._set_state(
                    JobState.DONE, f"{len(remaining)} part(s) left after {rounds} retry round(s)"
                )
            else:
                rejected = sum(1 for o in self.outcomes if o.status == "done" and o.task.rejected)
                note = f" ({rejected} part(s) in the reject bin)" if rejected else ""
                self._set_state(JobState.DONE, "table clear" + note)
        except JobCancelled:
            if self._interrupted:
                self._set_state(JobState.INTERRUPTED, self._interrupted)
            else:
                if self._estop.is_set():
                    reason = "emergency stop"
                elif self._external_stop:
                    reason = f"arm stopped: {self._external_stop}"
                else:
                    reason = "stopped by operator"
                self._set_state(JobState.STOPPED, reason)
        except (ArmError, CameraError, TimeoutError, KeyError, OSError) as exc:  # the cell said why
            log.error("job faulted: %s", exc)
            self._set_state(JobState.FAULTED, f"{type(exc).__name__}: {exc}")
        except Exception as exc:  # a bug or a library failure: keep the traceback in the log
            log.exception("job faulted")
            self._set_state(JobState.FAULTED, f"{type(exc).__name__}: {exc}")
        self.summary = self._summary(found, remaining, path, rounds, time.monotonic() - t_start)
        self._close_record()
        return self.summary

    # --- the camera and the records, waited out while they are away ----------------------

    def _wait_out(
        self,
        attempt: Callable[[], T],
        retryable: tuple[type[BaseException], ...],
        what: str,
        limit_s: float | None = None,
        failing: BaseException | None = None,
    ) -> T:
        """``attempt()`` until it succeeds. While it fails with a ``retryable`` error the job is
        paused with the reason (retried every ``retry_interval_s``); stop and e-stop end the
        wait; after ``limit_s`` of failures the error is raised (a fault). ``failing``: an error
        already seen, so the job shows the pause before the first (possibly slow) attempt."""
        previous: JobState | None = None
        first_failure: float | None = None

        def pause_for(exc: BaseException) -> None:
            nonlocal previous
            reason = f"{what}: {exc} (waiting for it to come back)"
            if previous is None:
                previous = self.state
            if (self.state, self.reason) != (JobState.PAUSED, reason):
                self._set_state(JobState.PAUSED, reason)
                if what != "records":
                    self._record_state("paused", reason)

        if failing is not None:
            first_failure = time.monotonic()
            pause_for(failing)
        while True:
            try:
                result = attempt()
            except retryable as exc:
                now = time.monotonic()
                first_failure = first_failure or now
                if limit_s is not None and now - first_failure > limit_s:
                    raise
                pause_for(exc)
                if self._stop.wait(self.settings.retry_interval_s):
                    raise JobCancelled from None
                continue
            if previous is not None:
                log.info("%s back after %.1f s", what, time.monotonic() - (first_failure or 0))
                if what != "records":
                    self._record_state("running", f"{what} is back")
                self._set_state(previous)
            return result

    def _capture_frame(self, after: float) -> Frame:
        return self._wait_out(
            lambda: self._capture(after),
            (CameraError, TimeoutError),
            "camera",
            self.settings.camera_wait_s,
        )

    def _flush_records(self) -> None:
        """Before anything moves: everything kept is written (paused until it can be)."""
        if not self._writer.pending:
            return

        def problem() -> RecordsUnavailable:
            kept = self._writer.pending
            return RecordsUnavailable(f"{self._writer.problem}; {kept} write(s) kept, none lost")

        def attempt() -> None:
            if self._writer.flush() is not None:
                raise problem()

        # a write already failed: show the pause now, not after the next busy timeout
        failing = problem() if self._writer.problem is not None else None
        self._wait_out(attempt, (RecordsUnavailable,), "records", failing=failing)

    def _put(self, op: RecordOp, durable: bool = False) -> None:
        """Write ``op`` now, or keep it; ``durable``: wait (paused) until it is written."""
        if not self._writer.put(op) and durable:
            self._flush_records()

    def _open_record(self) -> None:
        if self._records is None:
            return
        records = self._records
        owner = owner_of_this_process()
        if self._resume_id is None:
            self.job_id = self._wait_out(
                lambda: records.start_job(self.settings.config_snapshot, owner),
                (RecordsUnavailable,),
                "records",
            )
            return
        self.job_id = self._resume_id
        self.session = self._wait_out(
            lambda: records.resume_job(self.job_id, owner), (RecordsUnavailable,), "records"
        )
        for p in self._read_picks():
            self._statuses[(p.session, p.round, p.seq)] = p.status
        log.info("resuming job %d (session %d)", self.job_id, self.session)

    def _read_picks(self) -> list[PickRecord]:
        assert self._records is not None
        records = self._records
        return self._wait_out(lambda: records.picks(self.job_id), (RecordsUnavailable,), "records")

    def _settle(self, tasks: Sequence[PickTask]) -> None:
        """Settle the attempts the record left open against the parts seen now."""
        self.settled = settle_pending(
            pending_attempts(self._read_picks()), tasks, self.settings.resume_radius_mm
        )
        for rec, status in self.settled:
            self._statuses[(rec.session, rec.round, rec.seq)] = status
            self._put(RecordOp("pick", {"record": rec.with_status(status, rec.error)}))
        if self.settled:
            text = ", ".join(f"{n} {s}" for s, n in Counter(s for _, s in self.settled).items())
            self._record_event("settled", f"resume: open attempts settled: {text}")
        self.events.resumed(self.job_id, self.session, self.settled)

    def _record_event(self, kind: str, text: str) -> None:
        event = {"job_id": self.job_id, "kind": kind, "text": text, "at": time.time()}
        self._put(RecordOp("event", event))

    def _record_round(self, round: int, kind: str, frame: Frame, tasks: Sequence[PickTask]) -> None:
        if self._records is None:
            return
        image = None
        if self.settings.frame_jpeg_quality > 0:
            ok, buf = cv2.imencode(
                ".jpg", frame.image, [cv2.IMWRITE_JPEG_QUALITY, self.settings.frame_jpeg_quality]
            )
            image = buf.tobytes() if ok else None
        height, width = frame.image.shape[:2]
        detections = [
            {
                "task": t.id,
                "box": [float(v) for v in t.detection.box_xyxy],
                "category": t.category_name,
                "direction": t.direction,
                "angle_deg": t.detection.angle_deg,
                "score": t.score,
                "x_mm": t.pick[0],
                "y_mm": t.pick[1],
            }
            for t in tasks
        ]
        record = RoundRecord(
            self.job_id,
            self.session,
            round,
            kind,
            time.time(),
            frame.frame_id,
            int(width),
            int(height),
            detections,
            image,
        )
        self._put(RecordOp("round", {"record": record}))

    def _record_state(self, state: str, reason: str) -> None:
        if self._records is not None and self.job_id:
            op = {"job_id": self.job_id, "state": state, "reason": reason, "at": time.time()}
            self._put(RecordOp("state", op))

    def _close_record(self) -> None:
        self.summary["job_id"] = self.job_id
        if self._records is None:
            return
        if self.job_id:
            op = {"job_id": self.job_id, "state": self.state.value, "summary": self.summary}
            self._put(RecordOp("finish", {**op, "at": time.time()}))
            deadline = time.monotonic() + 2.0  # the database may be back in a moment
            while self._writer.pending and time.monotonic() < deadline:
                time.sleep(self.settings.retry_interval_s)
                self._writer.flush()
        if self._writer.pending:
            self.summary["records_unwritten"] = self._writer.pending
            self.summary["records_kept_in"] = str(self._records.pending_path)
        self._writer.close()  # and this thread's connection

    # --- detection, planning, picking ----------------------------------------------------

    def _tasks(self, frame: Frame, round: int) -> list[PickTask]:
        detections = self._detect(frame.image)
        return tasks_from_detections(
            detections,
            self.settings.mapping,
            self.settings.bins,
            self.settings.grip_z_mm,
            id_prefix=f"r{round}p",
            names=self.settings.part_names,
        )

    def _plan_round(
        self, round: int, tasks: Sequence[PickTask], here: tuple[float, float]
    ) -> PlannedRound:
        items = tuple(
            PlanItem(id=t.id, pick=(t.pick[0], t.pick[1]), drop=(t.drop[0], t.drop[1]))
            for t in tasks
        )
        problem = PlanProblem(start=here, items=items)
        result = self._plan(problem, lambda s: self.events.generation(round, s), self._should_stop)
        self._check()
        planned = PlannedRound(
            round, problem, tuple(tasks), result, order_length(problem, range(len(items)))
        )
        self.events.planned(planned)
        return planned

    def _wait_if_paused(self) -> None:
        if self._resume.is_set():
            return
        previous = self.state
        self._set_state(JobState.PAUSED, "paused by operator")
        self._record_state("paused", "paused by operator")
        self._resume.wait()
        self._check()
        self._record_state("running", "resumed by operator")
        self._set_state(previous)

    def _pick_round(self, round: int, ordered: Sequence[PickTask]) -> list[PickOutcome]:
        self._check()
        self._set_state(JobState.PICKING)
        done: list[PickOutcome] = []
        for seq, task in enumerate(ordered, start=1):
            self._wait_if_paused()
            self._flush_records()  # every earlier outcome is in the database
            self._check()
            sure = self._sure_of_angle(task, last_round=round >= self.settings.max_retries)
            if sure is None:
                continue  # still uncertain: the verification sees it again
            task = sure
            # the attempt is on record before the arm moves: a kill from here on leaves it open
            self._record(PickOutcome(task, round, seq, "picking"), durable=True)
            if self._stop.is_set():  # stopped while the attempt was being put on record
                self._record(PickOutcome(task, round, seq, "aborted", "stopped before moving"))
                raise JobCancelled
            self.events.pick_changed(PickOutcome(task, round, seq, "picking"))
            params = PickParams(
                grip_z_mm=task.pick[2],
                approach_z_mm=self.settings.approach_z_mm,
                drop_z_mm=task.drop[2],
                dwell_s=self.settings.dwell_s,
            )
            t0 = time.monotonic()
            error: str | None = None
            try:
                self._arm.pick_and_place(task.pick_pose, task.drop_pose, params)
            except ArmLimitError as exc:
                error = str(exc)
            except (ArmLinkError, ArmAlarm) as exc:
                try:
                    self._arm_fault(exc)  # never re-sent: verification decides if it is done
                except BaseException:  # stopped while paused for the arm
                    self._cut_short(task, round, seq, t0, f"{type(exc).__name__}: {exc}")
                    raise
            except ArmStopped as exc:
                if not self._stop.is_set():  # stopped from elsewhere (the arm panel, the pendant)
                    self._external_stop = str(exc)
                self._cut_short(task, round, seq, t0, str(exc))
                raise JobCancelled from None
            except BaseException as exc:
                self._cut_short(task, round, seq, t0, f"{type(exc).__name__}: {exc}")
                raise
            finally:
                elapsed = time.monotonic() - t0
                self.phase_seconds["picking"] += elapsed
                self.arm_seconds += elapsed
            outcome = PickOutcome(task, round, seq, "failed" if error else "picked", error, elapsed)
            if error:
                log.warning("pick %s failed: %s", task.id, error)
                self.outcomes.append(outcome)
            self._record(outcome)
            self.events.pick_changed(outcome)
            done.append(outcome)
        return done

    def _sure_of_angle(self, task: PickTask, last_round: bool) -> PickTask | None:
        """The task if its angle is certain; else the part as a fresh look sees it once its
        angle is certain; None when it stays uncertain (the best look seen in the last
        round)."""
        minimum = self.settings.min_angle_confidence
        if task.detection.angle_confidence >= minimum:
            return task
        best, looks = task, 0
        while looks < self.settings.relooks and best.detection.angle_confidence < minimum:
            looks += 1
            self._set_state(
                JobState.DETECTING,
                f"{task.id}: angle uncertain (confidence {best.detection.angle_confidence:.2f}),"
                f" look {looks} of {self.settings.relooks}",
            )
            t0 = time.monotonic()
            frame = self._capture(t0)
            fresh = [
                t
                for t in self._tasks(frame, 0)
                if t.category == task.category
                and math.dist(t.pick[:2], task.pick[:2]) <= self.settings.match_radius_mm
            ]
            self.phase_seconds["detecting"] += time.monotonic() - t0
            self._check()
            if fresh:
                seen = min(fresh, key=lambda t: math.dist(t.pick[:2], task.pick[:2]))
                if seen.detection.angle_confidence > best.detection.angle_confidence:
                    best = replace(seen, id=task.id, drop=task.drop, rejected=task.rejected)
        if looks:
            self._set_state(JobState.PICKING)
        if best.detection.angle_confidence >= minimum or last_round:
            return best
        log.info("%s: angle still uncertain after %d look(s): next round", task.id, looks)
        return None

    def _arm_fault(self, exc: ArmError) -> None:
        """A link fault or an alarm during a pick: pause, the arm's state in the reason, until
        the operator resumes; then reconnect and read what the arm did. The pick is never
        re-sent blindly: whether its cycle ran to its end (the arm's queue index) or was cut
        short, verification re-detects and a retry round picks what is still on the table. A
        cycle cut short with the gripper closed may hold the part: paused until it is opened."""
        kind = "alarm" if isinstance(exc, ArmAlarm) else "link fault"
        reason = f"arm {kind}: {exc}"
        recovery: ArmRecovery | None = None
        while recovery is None:
            self._resume.clear()
            self._set_state(JobState.PAUSED, f"{reason}; resume when the arm is ready")
            self._resume.wait()
            self._check()
            try:
                recovery = self._arm.reconnect()
            except ArmError as again:
                reason = f"arm not back: {again}"
                continue
            if recovery.alarms:
                reason = f"arm alarms still active ({recovery.describe()}): clear them"
                recovery = None
            elif not recovery.operation_finished and recovery.gripper is GripperState.CLOSED:
                reason = (
                    f"pick cut short with the gripper closed ({recovery.describe()}): it may hold "
                    "the part; open it over the table or a bin"
                )
                recovery = None
        finished = "ran to its end" if recovery.operation_finished else "was cut short"
        log.warning("after the arm %s the pick %s; verification decides", kind, finished)
        self._set_state(JobState.PICKING, f"arm back: {recovery.describe()}")

    def _cut_short(self, task: PickTask, round: int, seq: int, t0: float, why: str) -> None:
        """The motion ended early: whether the part moved is settled by a resume."""
        outcome = PickOutcome(task, round, seq, "interrupted", why, time.monotonic() - t0)
        self._record(outcome)
        self.events.pick_changed(outcome)

    def _grade(self, picked: list[PickOutcome], remaining: Sequence[PickTask]) -> None:
        still = remaining_near(
            [o.task for o in picked if o.status == "picked"],
            remaining,
            self.settings.match_radius_mm,
        )
        for i, outcome in enumerate(picked):
            if outcome.status != "picked":
                continue
            status = "missed" if outcome.task.id in still else "done"
            graded = PickOutcome(
                outcome.task, outcome.round, outcome.seq, status, None, outcome.seconds
            )
            picked[i] = graded
            self.outcomes.append(graded)
            self._record(graded)
            self.events.pick_changed(graded)

    def _record(self, outcome: PickOutcome, durable: bool = False) -> None:
        self._statuses[(self.session, outcome.round, outcome.seq)] = outcome.status
        if self._records is None or not self.job_id:
            return
        t = outcome.task
        record = PickRecord(
            self.job_id,
            outcome.round,
            outcome.seq,
            t.id,
            t.category_name,
            t.direction,
            t.pick[0],
            t.pick[1],
            t.r,
            outcome.status,
            outcome.error,
            outcome.seconds,
            self.session,
            t.detection.angle_deg,
            t.score,
            tuple(float(v) for v in t.detection.box_xyxy),  # type: ignore[arg-type]
        )
        self._put(RecordOp("pick", {"record": record}), durable)

    def _summary(
        self,
        found: Sequence[PickTask],
        remaining: Sequence[PickTask],
        path: dict[str, float],
        rounds: int,
        wall_s: float,
    ) -> dict[str, Any]:
        per_category: dict[str, Any] = {}
        for index, name in enumerate(self.settings.part_names):
            of_cat = [t for t in found if t.category == index]
            per_category[name] = {
                "found": len(of_cat),
                "by_direction": {
                    str(d): sum(1 for t in of_cat if t.direction == d)
                    for d in range(NUM_DIRECTIONS)
                },
                "done": sum(
                    1 for o in self.outcomes if o.status == "done" and o.task.category == index
                ),
                "left": sum(1 for t in remaining if t.category == index),
                "rejected": sum(
                    1
                    for o in self.outcomes
                    if o.status == "done" and o.task.rejected and o.task.category == index
                ),
            }
        return {
            "state": self.state.value,
            "reason": self.reason,
            "parts_found": len(found),
            "parts_left": len(remaining),
            "picks": {
                "done": sum(1 for o in self.outcomes if o.status == "done"),
                "failed": sum(1 for o in self.outcomes if o.status in ("failed", "missed")),
                "retried": sum(1 for o in self.outcomes if o.round > 0),
            },
            "rejected": sum(1 for o in self.outcomes if o.status == "done" and o.task.rejected),
            "per_category": per_category,
            "path_mm": {k: round(v, 1) for k, v in path.items()},
            "phase_seconds": {k: round(v, 3) for k, v in self.phase_seconds.items()},
            "arm_seconds": round(self.arm_seconds, 3),
            "wall_seconds": round(wall_s, 3),
            "retry_rounds": rounds,
            "session": self.session,
            "settled": dict(Counter(status for _, status in self.settled)),
            "job_picks": dict(Counter(self._statuses.values())),
        }
