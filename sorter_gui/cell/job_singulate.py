"""Singulation: when only blocked parts are left, one short push with the gripper closed, low
over the table, slides a blocked part clear of its neighbours (:func:`plan_push`); the job then
takes a fresh look. The push goes through the arm lane's ``push`` (the :class:`Arm` ABC's
checked moves), its time counts as arm time, and each push is a note in the records."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

from sorter_gui.cell.grasp_room import Foreground, LeftReason, PartRoom, TableLook, sides_mm
from sorter_gui.cell.job_control import JobControl
from sorter_gui.cell.job_recorder import JobRecorder
from sorter_gui.cell.job_settings import ArmLane, JobCancelled, JobSettings
from sorter_gui.cell.job_tally import JobTally
from sorter_gui.domain.angles import wrap_degrees
from sorter_gui.domain.arm import ArmError, ArmLimitError, ArmStopped, Pose
from sorter_gui.domain.states import JobEventKind, JobState
from sorter_gui.planning.grasp_clearance import Footprint, Polygon, lies_on
from sorter_gui.planning.singulation import Push, plan_push

log = logging.getLogger(__name__)
PER_PART = 2  # pushes that may put a part at one place
PLACE_MM = 2.5  # a part this near where a push moved one from or to is that part


class Singulator:
    def __init__(
        self,
        settings: JobSettings,
        arm: ArmLane,
        control: JobControl,
        recorder: JobRecorder,
        tally: JobTally,
    ) -> None:
        self.settings = settings
        self.arm = arm
        self.control = control
        self.recorder = recorder
        self.tally = tally
        self.pushes = 0
        self.tried: list[dict[str, Any]] = []

    @property
    def spent(self) -> bool:
        return self.pushes >= self.settings.max_pushes

    def pushed(self, here: tuple[float, ...]) -> int:
        """How many pushes moved a part from or to ``here`` (table mm)."""
        return sum(1 for e in self.tried if _near(e, here))

    def plan(self, look: TableLook) -> Push | None:
        """The best push of one of the look's blocked parts (one that frees it first)."""
        room = self.settings.room
        if room is None:
            return None
        everything = look.footprints()
        best: Push | None = None
        pushed_before = no_push = 0
        for part in look.deferred:
            if part.reason not in (LeftReason.BLOCKED, LeftReason.STRANGER):
                continue
            here = part.task.pick[:2]
            # a push of a neighbour ends its jaws near here too: only a part pushed from here
            # or put here counts
            if self.pushed(here) >= PER_PART:
                pushed_before += 1
                continue  # pushed here before and still blocked: a person's turn
            others = [
                f for f in everything if f.id != part.task.id and not lies_on(part.footprint, f)
            ]
            push = plan_push(
                part.footprint,
                others,
                room.jaws,
                reachable=self._reachable,
                frees=lambda moved, p=part, o=others: self._frees(p, moved, o),
                inside=lambda moved, size=look.image_size: self._in_view(moved, size),
                clear=None if look.occupied is None else _clear(look.occupied),
            )
            no_push += push is None
            if push is not None and (best is None or _rank(push) > _rank(best)):
                best = push
        if best is None:
            log.info(
                "no singulation push: %d part(s) pushed twice already, %d with no free push",
                pushed_before,
                no_push,
            )
        return best

    def _frees(self, part: PartRoom, moved: Footprint, others: list[Footprint]) -> bool:
        room = self.settings.room
        assert room is not None
        _length, width, axis = sides_mm(moved.corners)
        x, y = moved.centre
        return room.choose(x, y, axis, width, others).free

    def _in_view(self, moved: Footprint, size: tuple[int, int]) -> bool:
        """The pushed part stays in the camera's view, a margin from its edges."""
        if size == (0, 0):
            return True
        px = self.settings.mapping.table_to_pixel(moved.corners)
        margin = 0.04 * size[0]
        return bool(
            (px[:, 0] > margin).all()
            and (px[:, 0] < size[0] - margin).all()
            and (px[:, 1] > margin).all()
            and (px[:, 1] < size[1] - margin).all()
        )

    def _pose(self, xy: tuple[float, float], axis_deg: float) -> Pose:
        z = self.settings.grip_z_mm + self.settings.push_height_mm
        return Pose(
            xy[0], xy[1], z, wrap_degrees(axis_deg + self.settings.mapping.gripper_offset_deg)
        )

    def _reachable(self, start: tuple[float, float], end: tuple[float, float], axis: float) -> bool:
        room = self.settings.room
        assert room is not None
        try:
            for xy in (start, end):
                room.limits.fit_rotation(self._pose(xy, axis))
        except ArmError:
            return False
        return all(
            room.limits.violation(self._pose(xy, axis).with_z(self.settings.approach_z_mm)) is None
            for xy in (start, end)
        )

    def push(self, push: Push) -> None:
        """Make ``push`` through the arm (a refused move is noted and counted, not raised)."""
        self.pushes += 1
        start, end = self._pose(push.start, push.axis_deg), self._pose(push.end, push.axis_deg)
        what = (
            f"push {self.pushes} of {self.settings.max_pushes}: {push.part_id} "
            f"{push.moved_mm:.0f} mm towards {push.axis_deg:.0f} deg"
        )
        self.control.set_state(JobState.PICKING, f"singulating: {what}")
        t0 = time.monotonic()
        error = ""
        try:
            here = self.arm.pose()
            self.arm.push(start, end, self.settings.approach_z_mm)
            if self.settings.look_from is None:
                # back where the last look was taken from: not hovering over the pushed part
                self.arm.move_clear(here)
        except ArmLimitError as exc:
            error = str(exc)
        except ArmStopped as exc:
            if not self.control.stopping:
                self.control.external_stop = str(exc)
            raise JobCancelled from None
        finally:
            elapsed = time.monotonic() - t0
            self.tally.phase_seconds[JobState.PICKING] += elapsed
            self.tally.arm_seconds += elapsed
        entry = {
            "part": push.part_id,
            "start_mm": [round(v, 1) for v in push.start],
            "end_mm": [round(v, 1) for v in push.end],
            "part_at_mm": [round(v, 1) for v in push.part_at],
            "part_from_mm": [round(v, 1) for v in push.part_from],
            "moved_mm": push.moved_mm,
            "frees": push.frees,
            "error": error or None,
        }
        self.tried.append(entry)
        text = what + (f": refused ({error})" if error else "")
        log.info("singulation %s", text)
        self.recorder.note(JobEventKind.SINGULATED, text)


def _near(entry: dict[str, Any], here: tuple[float, ...]) -> bool:
    """Whether a push (a :attr:`Singulator.tried` entry) moved a part from or to ``here``."""
    return any(math.dist(entry[key], here) <= PLACE_MM for key in ("part_from_mm", "part_at_mm"))


def _clear(occupied: Foreground, limit: float = 0.05) -> Callable[[Polygon], bool]:
    """Whether an area holds (almost) no foreground that no detection explains."""

    def clear(area: Polygon) -> bool:
        return occupied(area) <= limit

    return clear


def _rank(push: Push) -> tuple[bool, float, float]:
    return (push.frees, -push.moved_mm, push.room_mm)
