"""The pick policy of one round: each planned task in order, a part whose angle is uncertain
looked at again first, the arm's faults waited out (never re-sent blindly), and the outcomes
graded against the verification that follows."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

from sorter_gui.cell.job_control import JobControl
from sorter_gui.cell.job_events import JobEvents, PickOutcome
from sorter_gui.cell.job_recorder import JobRecorder
from sorter_gui.cell.job_settings import ArmLane, Capture, JobCancelled, JobSettings
from sorter_gui.cell.job_tally import JobTally
from sorter_gui.cell.tasks import PickTask, remaining_near
from sorter_gui.domain.angles import wrap_degrees
from sorter_gui.domain.arm import (
    ArmAlarm,
    ArmError,
    ArmLimitError,
    ArmLinkError,
    ArmRecovery,
    ArmStopped,
    GripperState,
    PickParams,
)
from sorter_gui.domain.states import JobState, PickStatus
from sorter_gui.hardware.camera import Frame

log = logging.getLogger(__name__)

FindTasks = Callable[[Frame, int], list[PickTask]]  # a frame's tasks, named for the round


class RoundPicker:
    def __init__(
        self,
        settings: JobSettings,
        arm: ArmLane,
        capture: Capture,
        find_tasks: FindTasks,
        control: JobControl,
        recorder: JobRecorder,
        tally: JobTally,
        events: JobEvents,
    ) -> None:
        self.settings = settings
        self.arm = arm
        self.capture = capture
        self.find_tasks = find_tasks
        self.control = control
        self.recorder = recorder
        self.tally = tally
        self.events = events

    def _report(self, outcome: PickOutcome) -> None:
        self.recorder.pick(outcome)
        self.events.pick_changed.emit(outcome)

    def pick_round(
        self, round: int, ordered: Sequence[PickTask], last: bool | None = None
    ) -> list[PickOutcome]:
        """Pick ``ordered``; ``last``: the retries are spent (an uncertain angle is grasped at
        the best look; default: ``round`` is the last retry)."""
        if last is None:
            last = round >= self.settings.max_retries
        control = self.control
        control.check()
        control.set_state(JobState.PICKING)
        done: list[PickOutcome] = []
        for seq, task in enumerate(ordered, start=1):
            control.wait_if_paused(self.recorder.state)
            self.recorder.flush()  # every earlier outcome is in the database
            control.check()
            sure = self.sure_of_angle(task, last_round=last)
            if sure is None:
                continue  # still uncertain: the verification sees it again
            outcome = self._pick(sure, round, seq)
            done.append(outcome)
        return done

    def _pick(self, task: PickTask, round: int, seq: int) -> PickOutcome:
        # the attempt is on record before the arm moves: a kill from here on leaves it open
        picking = PickOutcome(task, round, seq, PickStatus.PICKING)
        self.recorder.pick(picking, durable=True)
        if self.control.stopping:  # stopped while the attempt was being put on record
            aborted = PickOutcome(task, round, seq, PickStatus.ABORTED, "stopped before moving")
            self.recorder.pick(aborted)
            raise JobCancelled
        self.events.pick_changed.emit(picking)
        params = PickParams(
            grip_z_mm=task.pick[2],
            approach_z_mm=self.settings.approach_z_mm,
            drop_z_mm=task.drop[2],
            dwell_s=self.settings.dwell_s,
        )
        t0 = time.monotonic()
        error: str | None = None
        try:
            self.arm.pick_and_place(task.pick_pose, task.drop_pose, params)
        except ArmLimitError as exc:
            error = str(exc)
        except (ArmLinkError, ArmAlarm) as exc:
            try:
                self._arm_fault(exc)  # never re-sent: verification decides if it is done
            except BaseException:  # stopped while paused for the arm
                self._cut_short(task, round, seq, t0, f"{type(exc).__name__}: {exc}")
                raise
        except ArmStopped as exc:
            if not self.control.stopping:  # stopped from elsewhere (the arm panel, a pendant)
                self.control.external_stop = str(exc)
            self._cut_short(task, round, seq, t0, str(exc))
            raise JobCancelled from None
        except BaseException as exc:
            self._cut_short(task, round, seq, t0, f"{type(exc).__name__}: {exc}")
            raise
        finally:
            elapsed = time.monotonic() - t0
            self.tally.phase_seconds[JobState.PICKING] += elapsed
            self.tally.arm_seconds += elapsed
        status = PickStatus.FAILED if error else PickStatus.PICKED
        outcome = PickOutcome(task, round, seq, status, error, elapsed)
        if error:
            log.warning("pick %s failed: %s", task.id, error)
            self.tally.final(outcome)
        self._report(outcome)
        self.tally.made(outcome)
        return outcome

    def sure_of_angle(self, task: PickTask, last_round: bool) -> PickTask | None:
        """The task if its angle is certain; else the part as a fresh look sees it once its
        angle is certain; None when it stays uncertain (the best look seen in the last
        round)."""
        minimum = self.settings.min_angle_confidence
        if task.detection.angle_confidence >= minimum:
            return task
        best, looks = task, 0
        while looks < self.settings.relooks and best.detection.angle_confidence < minimum:
            looks += 1
            self.control.set_state(
                JobState.DETECTING,
                f"{task.id}: angle uncertain (confidence {best.detection.angle_confidence:.2f}),"
                f" look {looks} of {self.settings.relooks}",
            )
            t0 = time.monotonic()
            frame = self.capture(t0)
            fresh = [
                t
                for t in self.find_tasks(frame, 0)
                if t.category == task.category
                and math.dist(t.pick[:2], task.pick[:2]) <= self.settings.match_radius_mm
            ]
            self.tally.phase_seconds[JobState.DETECTING] += time.monotonic() - t0
            self.control.check()
            if fresh:
                seen = min(fresh, key=lambda t: math.dist(t.pick[:2], task.pick[:2]))
                if seen.detection.angle_confidence > best.detection.angle_confidence:
                    best = replace(
                        seen,
                        id=task.id,
                        drop=task.drop,
                        rejected=task.rejected,
                        r=wrap_degrees(seen.r + task.turn_deg),
                        turn_deg=task.turn_deg,
                    )
        if looks:
            self.control.set_state(JobState.PICKING)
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
            self.control.pause_until_resumed(f"{reason}; resume when the arm is ready")
            try:
                recovery = self.arm.reconnect()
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
        self.control.set_state(JobState.PICKING, f"arm back: {recovery.describe()}")

    def _cut_short(self, task: PickTask, round: int, seq: int, t0: float, why: str) -> None:
        """The motion ended early: whether the part moved is settled by a resume."""
        seconds = time.monotonic() - t0
        self._report(PickOutcome(task, round, seq, PickStatus.INTERRUPTED, why, seconds))

    def grade(self, picked: list[PickOutcome], remaining: Sequence[PickTask]) -> None:
        """Each picked attempt done, or missed where the verification still sees its part."""
        still = remaining_near(
            [o.task for o in picked if o.status == PickStatus.PICKED],
            remaining,
            self.settings.match_radius_mm,
        )
        for i, outcome in enumerate(picked):
            if outcome.status != PickStatus.PICKED:
                continue
            status = PickStatus.MISSED if outcome.task.id in still else PickStatus.DONE
            graded = replace(outcome, status=status, error=None)
            picked[i] = graded
            self.tally.final(graded)
            self._report(graded)
