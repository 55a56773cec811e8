"""Closed jaws sliding over the simulated table push what they meet (a companion of
``world.py``: it reads and changes the world's own fields under the world's lock).

With the gripper closed and holding nothing, the jaws are one block (``Jaws.width_mm`` along the
tool axis, two thicknesses across it). Whenever the tool moves across the table below the top of
a part, every part the block meets on its way is slid along the motion, just clear of the block's
front (a part lying on another slides off it; one lying on a pushed part rides along). Flat
things (tape) pass under the jaws. The motion is followed in sub-millimetre steps, so a fast
update rate never lets the jaws jump over a part.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sorter_gui.domain.arm import GripperState, Pose
from sorter_gui.sim.jaws import FLAT_MM, polygons_overlap
from sorter_gui.sim.scene import _rect_corners
from sorter_gui.sim.world_grasp import _base_z

if TYPE_CHECKING:
    from sorter_gui.sim.world import SimWorld

STEP_MM = 0.5


def closed_block(world: SimWorld, x: float, y: float, r_deg: float) -> np.ndarray:
    """The closed jaws' footprint (4x2 mm) at (x, y), tool angle ``r_deg``."""
    assert world.jaws is not None
    axis = math.radians(r_deg - world.gripper_offset_deg)
    e1 = np.array([math.cos(axis), math.sin(axis)])
    e2 = np.array([-e1[1], e1[0]])
    hl, hw = world.jaws.width_mm / 2, world.jaws.thickness_mm
    centre = np.array([x, y])
    return np.array([centre + a * hl * e1 + b * hw * e2 for a, b in _SIGNS])


_SIGNS = ((-1, -1), (1, -1), (1, 1), (-1, 1))


def sweep(world: SimWorld, old: Pose, new: Pose) -> None:
    """Push the parts the closed jaws meet moving from ``old`` to ``new`` (under the lock)."""
    if world.jaws is None or world._gripper is not GripperState.CLOSED or world._held is not None:
        return
    dx, dy = new.x - old.x, new.y - old.y
    dist = math.hypot(dx, dy)
    if dist < 1e-6 or not world._parts:
        return
    direction = np.array([dx, dy]) / dist
    steps = max(1, math.ceil(dist / STEP_MM))
    moved: dict[str, float] = {}
    for i in range(1, steps + 1):
        f = i / steps
        z = old.z + (new.z - old.z) * f
        block = closed_block(world, old.x + dx * f, old.y + dy * f, old.r + (new.r - old.r) * f)
        _push_out(world, block, direction, z, moved)
    for part_id, shift in moved.items():
        world._stats.pushes.append((part_id, round(shift, 2)))
        world._stats.events.append(f"the closed jaws pushed {part_id} {shift:.1f} mm")
    if moved:
        world._bump()
        world._persist()


def _push_out(
    world: SimWorld, block: np.ndarray, direction: np.ndarray, z: float, moved: dict[str, float]
) -> None:
    front = float(np.max(block @ direction))
    for part in list(world._parts.values()):
        if part.height_mm < FLAT_MM:
            continue
        if z >= _base_z(world, part) + part.height_mm:
            continue  # the jaws pass above it
        corners = _rect_corners(part, 0.0)
        if not polygons_overlap(corners, block):
            continue
        shift = front - float(np.min(corners @ direction)) + 0.05
        if shift <= 0:
            continue
        _slide(world, part.id, direction * shift)
        moved[part.id] = moved.get(part.id, 0.0) + shift


def _slide(world: SimWorld, part_id: str, step: np.ndarray) -> None:
    part = world._parts[part_id]
    world._parts[part_id] = part.moved(part.x_mm + step[0], part.y_mm + step[1])
    world._on.pop(part_id, None)  # it slides off what it lay on
    for upper, lower in list(world._on.items()):
        if lower == part_id and upper in world._parts:
            riding = world._parts[upper]
            world._parts[upper] = riding.moved(riding.x_mm + step[0], riding.y_mm + step[1])
