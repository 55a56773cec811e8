"""Image directions → part angles on the table → gripper angle ``r`` the arm can reach.

An axis seen at an image angle through pixel (u, v) is pushed through the mapping's local
Jacobian (so a tilted camera's perspective and a lens correction are accounted for), giving the
part's axis in the arm frame. The gripper convention of :mod:`sorter_gui.hardware.arm` then gives
``r`` (jaws across the part, plus the mounting offset), and the jaws' 180° symmetry keeps it
inside the rotation limits (:meth:`ArmLimits.fit_rotation`).
"""

from __future__ import annotations

import math

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.domain.angles import gripper_r_for_part
from sorter_gui.domain.arm import ArmLimits, Pose
from sorter_gui.vision.detection import DIRECTION_DEGREES, NUM_DIRECTIONS, Detection


def direction_image_angle(direction: int) -> float:
    """The nominal image angle (deg, CCW on screen) of a direction class 0..3."""
    if not 0 <= int(direction) < NUM_DIRECTIONS or int(direction) != direction:
        raise ValueError(f"direction must be an integer 0..{NUM_DIRECTIONS - 1}, got {direction!r}")
    return float(DIRECTION_DEGREES[int(direction)])


def part_table_angle(mapping: PlanarMapping, u: float, v: float, image_angle_deg: float) -> float:
    """The part's axis on the table (deg, CCW seen from above, in [0, 180))."""
    if not all(math.isfinite(x) for x in (u, v, image_angle_deg)):
        raise ValueError(f"pixel and angle must be finite, got ({u}, {v}) at {image_angle_deg}")
    return mapping.table_angle(u, v, image_angle_deg)


def gripper_rotation(
    mapping: PlanarMapping,
    u: float,
    v: float,
    image_angle_deg: float,
    limits: ArmLimits | None = None,
    *,
    mount_offset_deg: float | None = None,
) -> float:
    """Tool angle r (deg) that puts the jaws across a part seen at (u, v) along
    ``image_angle_deg``; with ``limits``, the one of r and r ± 180 inside the rotation range at
    the part's place. ``mount_offset_deg`` overrides the mapping's gripper offset."""
    offset = mapping.gripper_offset_deg if mount_offset_deg is None else mount_offset_deg
    r = gripper_r_for_part(part_table_angle(mapping, u, v, image_angle_deg), offset)
    if limits is None:
        return r
    x, y = mapping.pixel_to_table([[u, v]])[0]
    return limits.fit_rotation(Pose(float(x), float(y), 0.0, r)).r


def pick_pose(
    mapping: PlanarMapping,
    detection: Detection,
    z_mm: float,
    limits: ArmLimits | None = None,
) -> Pose:
    """Where and how to grip a detected part: table position of its centre, height ``z_mm`` and
    the gripper angle for its continuous angle (or its direction class)."""
    u, v = detection.center
    x, y = mapping.pixel_to_table([[u, v]])[0]
    r = gripper_rotation(mapping, u, v, detection.angle_deg, limits)
    return Pose(float(x), float(y), float(z_mm), r)
