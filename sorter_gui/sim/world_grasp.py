"""Closing the simulated gripper's jaws on the table (a companion of ``world.py``: it reads and
changes the world's own fields under the world's lock).

The jaws go for the topmost part under the tool point (else the nearest); a part another lies
on cannot be lifted; with :attr:`SimWorld.jaws` set, the open jaws' footprints push aside a
neighbour whose edge they catch and fail on one they come down on
(:func:`sorter_gui.sim.jaws.check_jaws`); a stranger can be picked like any part, and the
world records it. Every disturbed part is in ``SimWorld.disturbed`` and the events.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sorter_gui.domain.angles import grasp_angle_error
from sorter_gui.domain.arm import GripperState
from sorter_gui.sim.jaws import check_jaws, grasp_target
from sorter_gui.sim.scene import SimPart

if TYPE_CHECKING:
    from sorter_gui.sim.world import SimWorld

log = logging.getLogger(__name__)
ASTRAY_MM = 3.0  # a grasp farther than this from the nearest part's centre went astray


@dataclass(frozen=True)
class GraspResult:
    """What closing the jaws did: the part now held, or why nothing was picked."""

    part: SimPart | None
    reason: str
    nudged: SimPart | None = None
    disturbed: tuple[SimPart, ...] = ()  # neighbours the jaws pushed (moved copies)


def close_gripper(
    world: SimWorld, position_tolerance_mm: float, angle_tolerance_deg: float, z_tolerance_mm: float
) -> GraspResult:
    """The jaws close at the world's tool pose: pick the part under them if it is held right."""
    with world._lock:
        world._gripper = GripperState.CLOSED
        world._bump()
        if world._held is not None:
            return GraspResult(world._held, "already holding a part")
        tool = world._tool
        if not world._parts:
            return _miss(world, "no part on the table")
        levels = world._levels()
        nearest = grasp_target(tool, world._parts, levels)
        dist = math.hypot(nearest.x_mm - tool.x, nearest.y_mm - tool.y)
        world._stats.astray += dist > ASTRAY_MM
        reach = nearest.length_mm / 2 + 4.0  # the open jaws can touch it
        top = _base_z(world, nearest) + nearest.height_mm + z_tolerance_mm
        if tool.z > top:
            return _miss(
                world, f"jaws closed at z {tool.z:.1f} mm, above the parts (max {top:.1f})"
            )
        if dist > reach:
            return _miss(world, f"nothing under the jaws (nearest part {dist:.1f} mm away)")
        tries = world._stats.tries[nearest.id] = world._stats.tries.get(nearest.id, 0) + 1
        upper = next((u for u, lo in world._on.items() if lo == nearest.id), None)
        if upper is not None:
            world._stats.on_covered += 1
            return _miss(world, f"{nearest.id} is covered by {upper}: it cannot be lifted")
        err = grasp_angle_error(tool.r, nearest.angle_deg, world.gripper_offset_deg)
        pushed: tuple[SimPart, ...] = ()
        if world.jaws is not None and nearest.width_mm > world.jaws.opening_mm:
            return _miss(
                world,
                f"{nearest.id} missed: {nearest.width_mm:.1f} mm across, wider than the open "
                f"jaws ({world.jaws.opening_mm:g} mm)",
            )
        if world.jaws is not None:
            below = {lo for u, lo in world._on.items() if u == nearest.id}
            found = check_jaws(
                world.jaws, tool, nearest, world._parts.values(), below, world.gripper_offset_deg
            )
            pushed = _push(world, found.pushed)
            if found.blocked_by is not None:
                other = found.blocked_by
                moved = _nudge(world, other)
                world._stats.disturbed.append((other.id, f"a jaw landed on it ({nearest.id})"))
                return _miss(
                    world,
                    f"{nearest.id} missed: a jaw landed on {other.id}",
                    moved,
                    (*pushed, moved),
                )
        if dist <= position_tolerance_mm and err <= angle_tolerance_deg:
            del world._parts[nearest.id]
            world._on.pop(nearest.id, None)
            world._held = nearest
            world._held_r = tool.r
            world._stats.grasps += 1
            world._stats.first_ok += tries == 1
            stranger = ""
            if world.is_stranger(nearest):
                world._stats.stranger_picks += 1
                stranger = " (a stranger: it must never be picked)"
            world._stats.events.append(f"picked {nearest.id} ({nearest.category_name}){stranger}")
            log.debug("picked %s at %.1f mm / %.1f deg off", nearest.id, dist, err)
            world._bump()
            world._persist()
            return GraspResult(nearest, "picked", disturbed=pushed)
        why = (
            f"{nearest.id} missed: {dist:.1f} mm from its centre (tolerance "
            f"{position_tolerance_mm:g}), gripper {err:.1f} deg off its axis (tolerance "
            f"{angle_tolerance_deg:g})"
        )
        nudged = _nudge(world, nearest)
        return _miss(world, why, nudged, pushed)


def _miss(
    world: SimWorld, why: str, nudged: SimPart | None = None, disturbed: tuple[SimPart, ...] = ()
) -> GraspResult:
    world._stats.misses += 1
    world._stats.events.append(why)
    log.debug("grasp miss: %s", why)
    return GraspResult(None, why, nudged, disturbed)


def _base_z(world: SimWorld, part: SimPart) -> float:
    """The height the part lies at (on the table, or on the part under it)."""
    lower = world._on.get(part.id)
    return (
        world.table_z_mm
        if lower is None
        else _base_z(world, world._parts[lower]) + (world._parts[lower].height_mm)
    )


def _push(world: SimWorld, pushed: tuple[SimPart, ...]) -> tuple[SimPart, ...]:
    for moved in pushed:
        was = world._parts[moved.id]
        world._parts[moved.id] = moved
        step = math.hypot(moved.x_mm - was.x_mm, moved.y_mm - was.y_mm)
        world._stats.disturbed.append((moved.id, f"pushed {step:.1f} mm by a jaw"))
        world._stats.events.append(f"a jaw pushed {moved.id} {step:.1f} mm")
    if pushed:
        world._bump()
        world._persist()
    return pushed


def _nudge(world: SimWorld, part: SimPart) -> SimPart:
    """Closing jaws push a part they did not grip: a small shift and turn."""
    step = world._rng.uniform(0.5, 2.0)
    direction = world._rng.uniform(0, 2 * math.pi)
    turn = world._rng.uniform(-8.0, 8.0)
    moved = part.moved(
        part.x_mm + step * math.cos(direction),
        part.y_mm + step * math.sin(direction),
        part.angle_deg + turn,
    )
    world._parts[part.id] = moved
    world._bump()
    world._persist()
    return moved
