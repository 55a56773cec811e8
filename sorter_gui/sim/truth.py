"""The simulated table's own truth about a job, to score it from outside
(``SimWorld.sim_truth``; ``sorter-job --json`` puts it in its summary as ``sim_truth``).

- ``catalogue_parts``: the catalogue's parts anywhere (table, jaws, bins); strangers never count;
- ``sorted``: catalogue parts in their own bin; ``wrong_bin``: in another one;
  ``strangers_binned``: strangers in any bin;
- ``bins``: {bin: {part name: count}};
- ``left``: every thing still on the table (or in the jaws), with the reason the sim knows:
  ``stranger`` (never to be picked), ``covered`` (another part lies on it), ``out of view``,
  ``out of reach``, ``blocked`` (no grasp across its axis clears the neighbours, with jaws on),
  ``held`` (in the jaws), else ``unpicked`` (unseen, or seen and not picked);
- ``grasps``: grasps tried, parts tried, parts picked at their first try, tries at a covered part,
  strangers lifted, disturbed parts, grasps astray (more than 3 mm from the nearest part's
  centre, as a bumped camera makes them), parts pushed by the closed jaws;
  ``camera_shift_px``: the bumped camera's shift now.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sorter_gui.domain.arm import Pose
from sorter_gui.sim.hostile import _camera_axes
from sorter_gui.sim.jaws import check_jaws

if TYPE_CHECKING:
    from sorter_gui.sim.scene import SimPart
    from sorter_gui.sim.world import SimWorld


def sim_truth(world: SimWorld) -> dict[str, Any]:
    """The truth of ``world`` now (call it under the world's lock)."""
    own = world._part_bins
    bins: dict[str, dict[str, int]] = {}
    sorted_ok = wrong = strangers = catalogue = 0
    for name, items in world._bin_contents.items():
        counts: dict[str, int] = {}
        for part in items:
            kind = part.category_name
            counts[kind] = counts.get(kind, 0) + 1
            if world.is_stranger(part):
                strangers += 1
            else:
                catalogue += 1
                if own.get(kind, kind) == name:
                    sorted_ok += 1
                else:
                    wrong += 1
        bins[name] = counts
    left = [
        {"id": p.id, "part": p.category_name, "reason": _reason(world, p)}
        for p in world._parts.values()
    ]
    if world._held is not None:
        held = world._held
        left.append({"id": held.id, "part": held.category_name, "reason": "held"})
    catalogue += sum(1 for entry in left if entry["reason"] != "stranger")
    stats = world._stats
    return {
        "catalogue_parts": catalogue,
        "sorted": sorted_ok,
        "wrong_bin": wrong,
        "strangers_binned": strangers,
        "bins": bins,
        "left": left,
        "grasps": {
            "tried": stats.grasps + stats.misses,
            "parts_tried": len(stats.tries),
            "first_attempt_ok": stats.first_ok,
            "on_covered": stats.on_covered,
            "strangers_picked": stats.stranger_picks,
            "disturbed": len(stats.disturbed),
            "astray": stats.astray,
            "pushes": len(stats.pushes),
        },
        "camera_shift_px": list(world._shift()),
    }


def _reason(world: SimWorld, part: SimPart) -> str:
    if world.is_stranger(part):
        return "stranger"
    if any(lower == part.id for lower in world._on.values()):
        return "covered"
    u, v = _camera_axes(world.mount, part.x_mm, part.y_mm)
    half_u, half_v = world.mount.view_mm[0] / 2, world.mount.view_mm[1] / 2
    if abs(u) > half_u or abs(v) > half_v:
        return "out of view"
    if world._limits.violation(Pose(part.x_mm, part.y_mm, world.table_z_mm)) is not None:
        return "out of reach"
    if world.jaws is not None and _blocked(world, part):
        return "blocked"
    return "unpicked"


def _blocked(world: SimWorld, part: SimPart) -> bool:
    """The grasp across the part's axis (its two symmetric grasps share the jaws' footprints)
    lands a jaw on a neighbour."""
    below = {lo for up, lo in world._on.items() if up == part.id}
    offset = world.gripper_offset_deg
    tool = Pose(part.x_mm, part.y_mm, world.table_z_mm, part.angle_deg + offset)
    found = check_jaws(world.jaws, tool, part, world._parts.values(), below, offset)  # type: ignore[arg-type]
    return found.blocked_by is not None
