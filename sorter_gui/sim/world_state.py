"""The simulated table's state file: :class:`~sorter_gui.sim.world.SimWorld` as plain JSON data
and back, so a simulated table outlives the process that was sorting it (a companion of
``world.py``: it reads and sets the world's own fields under the world's lock)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sorter_gui.domain.arm import GripperState
from sorter_gui.fileio import read_text
from sorter_gui.sim.scene import part_from_dict

if TYPE_CHECKING:
    from sorter_gui.sim.world import SimWorld

STATE_FORMAT = "sorter_gui.simworld"
STATE_VERSION = 1


def to_state(world: SimWorld) -> dict[str, Any]:
    """The table as plain JSON data (parts on the table, in the bins, in the jaws)."""
    with world._lock:
        held = world._held
        state = {
            "format": STATE_FORMAT,
            "version": STATE_VERSION,
            "seed": None if world.scene is None else world.scene.seed,
            "table": [asdict(p) for p in world._parts.values()],
            "held": None if held is None else asdict(held),
            "bins": {n: [asdict(p) for p in items] for n, items in world._bin_contents.items()},
            "tool": [world._tool.x, world._tool.y, world._tool.z, world._tool.r],
            "grasps": world._stats.grasps,
            "misses": world._stats.misses,
        }
        if world._on:
            state["on"] = [[upper, lower] for upper, lower in world._on.items()]
        return state


def load_state(world: SimWorld, state: Any, source: str = "simulated world state") -> None:
    """Put the table back as :func:`to_state` left it. A part that was in the jaws falls back
    where it was picked up (the process that held it is gone) and the tool starts parked,
    out of the camera's view. Raises ``ValueError`` naming ``source`` and what was expected."""
    from sorter_gui.sim.world import PARKED_TOOL, _Stats  # deferred: world imports this module

    expected = f"expected a {STATE_FORMAT} version {STATE_VERSION} object"
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        raise ValueError(f"{source}: not a simulated world state; {expected}")
    if state.get("version") != STATE_VERSION:
        raise ValueError(f"{source}: state version {state.get('version')!r}; {expected}")
    try:
        table = [part_from_dict(d) for d in state["table"]]
        if state.get("held") is not None:
            table.append(part_from_dict(state["held"]))
        bins = {str(n): [part_from_dict(d) for d in v] for n, v in state["bins"].items()}
        on = {str(u): str(lo) for u, lo in state.get("on", [])}
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{source}: malformed ({exc}); {expected}") from None
    if set(bins) != set(world._bins):
        raise ValueError(f"{source}: bins {sorted(bins)}; expected {sorted(world._bins)}")
    ids = [p.id for p in table] + [p.id for items in bins.values() for p in items]
    if len(ids) != len(set(ids)):
        raise ValueError(f"{source}: a part is in two places; {expected}")
    with world._lock:
        world._parts = {p.id: p for p in table}
        world._on = {u: lo for u, lo in on.items() if u in world._parts and lo in world._parts}
        world._bin_contents = bins
        world._held = None
        world._gripper = GripperState.OFF
        # the simulated arm of the new process starts parked at its home pose, out of the
        # camera's view (the saved pose is kept in the file, for the record)
        world._tool = PARKED_TOOL
        world._stats = _Stats(
            grasps=int(state.get("grasps", 0)), misses=int(state.get("misses", 0))
        )
        world._bump()
        world._persist()


def load_state_file(world: SimWorld, path: str | Path) -> None:
    """:func:`load_state` from a JSON file written by ``SimWorld.persist_to``."""
    p = Path(path)
    text = read_text(p, "simulated world state", ValueError)
    try:
        state = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: cannot read the simulated world state: {exc}") from None
    load_state(world, state, str(p))
