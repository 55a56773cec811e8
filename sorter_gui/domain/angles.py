"""Angles: the direction convention and the gripper's angle for a part.

Angles are undirected (a part's long axis), in degrees, counter-clockwise on screen from the
image's +u axis (image v points down), in [0, 180). The paper's four direction classes are
0 = horizontal, 1 = 45°, 2 = vertical, 3 = 135°.
"""

from __future__ import annotations

DIRECTION_DEGREES: tuple[int, ...] = (0, 45, 90, 135)
NUM_DIRECTIONS = len(DIRECTION_DEGREES)


def direction_of_angle(angle_deg: float) -> int:
    """Nearest of the four direction classes for an undirected angle."""
    return round((angle_deg % 180.0) / 45.0) % NUM_DIRECTIONS


def axial_difference(a_deg: float, b_deg: float) -> float:
    """Smallest difference between two undirected axes, in [0, 90]."""
    d = abs(a_deg - b_deg) % 180.0
    return min(d, 180.0 - d)


def wrap_degrees(angle: float) -> float:
    """Wrap to [-180, 180)."""
    return (angle + 180.0) % 360.0 - 180.0


def gripper_r_for_part(part_angle_deg: float, mount_offset_deg: float = 0.0) -> float:
    """Tool angle that puts the jaws across a part whose long axis lies at ``part_angle_deg``."""
    return wrap_degrees(part_angle_deg + mount_offset_deg)


def grasp_angle_error(r_deg: float, part_angle_deg: float, mount_offset_deg: float = 0.0) -> float:
    """How far (degrees, 0..90) the jaws are from being across the part."""
    return axial_difference(r_deg - mount_offset_deg, part_angle_deg)
