"""What a sorting job is given: its settings and the callables it reaches the cell through."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from sorter_gui.calibration.drift import DriftSettings
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.grasp_room import RoomSettings
from sorter_gui.cell.tasks import Point3
from sorter_gui.domain.arm import ArmRecovery, PickParams, Pose
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.hardware.camera import Frame
from sorter_gui.planning import GenerationStats, PlanProblem, PlanResult
from sorter_gui.vision.detection import Detection


class ArmLane(Protocol):
    """The serialised way to the arm (direct in the CLI, the arm service's thread in the GUI)."""

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams) -> None: ...

    def push(self, start: Pose, end: Pose, approach_z_mm: float) -> None: ...

    def move_clear(self, target: Pose) -> None: ...

    def pose(self) -> Pose: ...

    def reconnect(self) -> ArmRecovery: ...


OnDrift = Literal["pause", "accept", "stop"]  # what a camera that moved does to the job
Capture = Callable[[float], Frame]  # a frame taken at or after the given time.monotonic()
Detect = Callable[[np.ndarray], list[Detection]]
# the planner: a problem, a callback per generation, "should it stop?" → the plan
PlanFn = Callable[[PlanProblem, Callable[[GenerationStats], None], Callable[[], bool]], PlanResult]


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
    # the jaws' room on the table (None: every part is taken to be free, strangers unknown)
    room: RoomSettings | None = None
    max_pushes: int = 0  # singulation pushes per job, when only blocked parts are left
    push_height_mm: float = 1.0  # the closed jaws slide this far above grip_z_mm
    # rounds that pick parts deferred until then, on top of the retries
    max_deferred_rounds: int = 12
    # the fiducials every look is checked against (None: no check), and what a camera that
    # moved does to the job: "pause" for the operator, "accept" the shift, or "stop"
    drift: DriftSettings | None = None
    on_drift: OnDrift = "pause"
    # where the arm waits (x, y mm, at approach height) while the camera looks, clear of the
    # view and of its shadow (None: it looks wherever the arm is)
    look_from: tuple[float, float] | None = None

    @property
    def last_round(self) -> int:
        """The last round: the retries, then the reject round where there is a reject bin."""
        return self.max_retries + (1 if self.reject_bin is not None else 0)


class JobCancelled(Exception):
    """Raised inside the job when stop or e-stop was requested."""
