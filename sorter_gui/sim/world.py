"""The simulated cell's one shared table, in arm coordinates (mm, degrees).

``SimWorld`` holds the parts on the table, the bins, the arm's tool (pose, gripper, the part it
holds) and the camera mounting. It is thread-safe: the arm thread changes it, the camera thread
renders :meth:`SimWorld.snapshot` copies of it. Every change bumps ``version`` so a renderer can
keep what did not change.

The table's parts are a catalogue of part names the renderer can draw
(:func:`sorter_gui.sim.looks.renderable_parts`; the paper's three by default, with one bin each);
a catalogue it cannot draw is refused (:func:`sorter_gui.sim.looks.check_renderable`). The
tables it starts from are made by :mod:`sorter_gui.sim.scene`.
"""

from __future__ import annotations

import json
import logging
import math
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sorter_gui.domain.angles import grasp_angle_error
from sorter_gui.domain.arm import ArmLimits, GripperState, Pose
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.fileio import atomic_write_json, read_text
from sorter_gui.sim.geometry import CameraMount
from sorter_gui.sim.looks import LOOK_NAMES, check_renderable
from sorter_gui.sim.scene import DEFAULT_TABLE_Z_MM, SimPart, SimScene, make_scene, part_from_dict

log = logging.getLogger(__name__)

# one bin per part of the default catalogue (the paper's three), beside the camera's view and
# inside the DOBOT's reach (x, y, z mm)
DEFAULT_BINS: dict[str, tuple[float, float, float]] = {
    "stabilivolt": (150.0, 160.0, -20.0),
    "drcode": (225.0, 165.0, -20.0),
    "inductance": (190.0, -165.0, -20.0),
}
DEFAULT_BIN_RADIUS_MM = 25.0
PARKED_TOOL = Pose(200.0, -150.0, 30.0, 0.0)  # beside the camera's view (the sim arm's home)


@dataclass(frozen=True)
class GraspResult:
    """What closing the jaws did: the part now held, or why nothing was picked."""

    part: SimPart | None
    reason: str
    nudged: SimPart | None = None


@dataclass(frozen=True)
class WorldSnapshot:
    """A consistent copy of the world for rendering."""

    version: int
    parts: tuple[SimPart, ...]
    tool: Pose
    gripper: GripperState
    held: SimPart | None
    tool_marker_visible: bool
    bins: Mapping[str, tuple[float, float, float]]
    bin_radius_mm: float


@dataclass
class _Stats:
    grasps: int = 0
    misses: int = 0
    table_drops: int = 0
    events: list[str] = field(default_factory=list)


class SimWorld:
    """The shared simulated table (thread-safe)."""

    def __init__(
        self,
        scene: SimScene | None = None,
        *,
        mount: CameraMount | None = None,
        table_z_mm: float = DEFAULT_TABLE_Z_MM,
        bins: Mapping[str, tuple[float, float, float]] | None = None,
        bin_radius_mm: float = DEFAULT_BIN_RADIUS_MM,
        gripper_offset_deg: float = 0.0,
        seed: int = 0,
        limits: ArmLimits | None = None,
        part_names: Sequence[str] | None = None,
        part_bins: Mapping[str, str] | None = None,
    ) -> None:
        """``bins``: {bin name: drop point} (default: one per paper part); ``part_names``: the
        catalogue :meth:`reset` draws tables from (default: the scene's, else the paper's);
        ``part_bins``: {part name: bin name} where a bin is not named after its part."""
        self.mount = mount or CameraMount()
        self.table_z_mm = float(table_z_mm)
        self.bin_radius_mm = float(bin_radius_mm)
        self.gripper_offset_deg = float(gripper_offset_deg)
        self._limits = limits or ArmLimits()
        bins = self._checked_bins(DEFAULT_BINS if bins is None else bins)
        self._bins = bins
        default = scene.names if scene is not None else PAPER_PARTS
        self.part_names = check_renderable(part_names or default, "SimWorld: parts")
        self._part_bins = dict(part_bins or {})
        self._lock = threading.RLock()
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xB0B]))
        self._parts: dict[str, SimPart] = {}
        self._bin_contents: dict[str, list[SimPart]] = {name: [] for name in bins}
        self._tool = PARKED_TOOL
        self._gripper = GripperState.OFF
        self._held: SimPart | None = None
        self._held_r = 0.0
        self._marker = False
        self._version = 0
        self._stats = _Stats()
        self._persist_path: Path | None = None
        self.scene = scene
        if scene is not None:
            self.load_scene(scene)

    def _checked_bins(
        self, bins: Mapping[str, tuple[float, float, float]]
    ) -> dict[str, tuple[float, float, float]]:
        checked = {}
        for name, point in bins.items():
            bx, by, bz = (float(v) for v in point)
            problem = self._limits.violation(Pose(bx, by, bz))
            if problem is not None:
                raise ValueError(
                    f"SimWorld: bin {name!r} at ({bx}, {by}, {bz}) unreachable: {problem}"
                )
            checked[name] = (bx, by, bz)
        return checked

    def check_parts(self, names: Iterable[str], where: str) -> tuple[str, ...]:
        """``names`` when the table can show every one (else :class:`CatalogueError`)."""
        return check_renderable(names, where)

    def set_catalogue(
        self,
        part_names: Sequence[str],
        bins: Mapping[str, tuple[float, float, float]],
        part_bins: Mapping[str, str] | None = None,
    ) -> None:
        """Another catalogue and bins (a saved config): the bins move at once (a bin that stays
        keeps what it holds), the next :meth:`reset` draws from ``part_names``."""
        names = check_renderable(part_names, "SimWorld: parts")
        checked = self._checked_bins(bins)
        with self._lock:
            self.part_names = names
            self._part_bins = dict(part_bins or {})
            self._bins = checked
            self._bin_contents = {n: self._bin_contents.get(n, []) for n in checked}
            self._bump()
            self._persist()

    # --- scene ------------------------------------------------------------------------
    def load_scene(self, scene: SimScene) -> None:
        """Put ``scene``'s parts on an empty table and empty the bins."""
        with self._lock:
            self.scene = scene
            self._parts = {p.id: p for p in scene.parts}
            self._bin_contents = {name: [] for name in self._bins}
            self._held = None
            self._stats = _Stats()
            self._bump()
            self._persist()

    def reset(self, seed: int, parts: int, **scene_options: object) -> SimScene:
        """A new seeded table of ``parts`` parts of the world's catalogue."""
        scene_options.setdefault("names", self.part_names)
        scene = make_scene(seed, parts, mount=self.mount, **scene_options)  # type: ignore[arg-type]
        self.load_scene(scene)
        return scene

    def add_part(self, part: SimPart) -> None:
        with self._lock:
            if part.id in self._parts:
                raise ValueError(f"SimWorld: a part with id {part.id!r} is already on the table")
            self._parts[part.id] = part
            self._bump()
            self._persist()

    def remove_part(self, part_id: str) -> SimPart:
        with self._lock:
            try:
                part = self._parts.pop(part_id)
            except KeyError:
                raise KeyError(f"SimWorld: no part {part_id!r} on the table") from None
            self._bump()
            self._persist()
            return part

    def _bump(self) -> None:
        self._version += 1

    # --- read access ------------------------------------------------------------------
    @property
    def version(self) -> int:
        with self._lock:
            return self._version

    @property
    def parts(self) -> tuple[SimPart, ...]:
        with self._lock:
            return tuple(self._parts.values())

    def part(self, part_id: str) -> SimPart:
        with self._lock:
            return self._parts[part_id]

    @property
    def bins(self) -> dict[str, tuple[float, float, float]]:
        """{bin name: (x, y, z) mm} of the drop point above each bin (a bin is named after its
        part unless parts share it)."""
        with self._lock:
            return dict(self._bins)

    def bin_for_category(self, category: int | str) -> tuple[float, float, float]:
        """The drop point of a part's bin: a part name, or a look index (``SimPart.category``)."""
        name = category if isinstance(category, str) else LOOK_NAMES[category]
        with self._lock:
            return self._bins[self._part_bins.get(name, name)]

    @property
    def bin_counts(self) -> dict[str, int]:
        with self._lock:
            return {name: len(items) for name, items in self._bin_contents.items()}

    @property
    def bin_contents(self) -> dict[str, tuple[SimPart, ...]]:
        with self._lock:
            return {name: tuple(items) for name, items in self._bin_contents.items()}

    @property
    def misses(self) -> int:
        with self._lock:
            return self._stats.misses

    @property
    def events(self) -> tuple[str, ...]:
        """Human-readable log of grasps, misses and drops (oldest first)."""
        with self._lock:
            return tuple(self._stats.events)

    @property
    def held(self) -> SimPart | None:
        with self._lock:
            return self._held

    @property
    def tool_pose(self) -> Pose:
        with self._lock:
            return self._tool

    @property
    def gripper(self) -> GripperState:
        with self._lock:
            return self._gripper

    @property
    def tool_marker_visible(self) -> bool:
        with self._lock:
            return self._marker

    @tool_marker_visible.setter
    def tool_marker_visible(self, visible: bool) -> None:
        with self._lock:
            if self._marker != bool(visible):
                self._marker = bool(visible)
                self._bump()

    def snapshot(self) -> WorldSnapshot:
        with self._lock:
            return WorldSnapshot(
                self._version,
                tuple(self._parts.values()),
                self._tool,
                self._gripper,
                self._held_at_tool(),
                self._marker,
                dict(self._bins),
                self.bin_radius_mm,
            )

    def _held_at_tool(self) -> SimPart | None:
        if self._held is None:
            return None
        turn = self._tool.r - self._held_r
        return self._held.moved(self._tool.x, self._tool.y, self._held.angle_deg + turn)

    # --- the arm's side ---------------------------------------------------------------
    def set_tool_pose(self, pose: Pose) -> None:
        with self._lock:
            if pose != self._tool:
                self._tool = pose
                self._bump()

    def close_gripper(
        self, position_tolerance_mm: float, angle_tolerance_deg: float, z_tolerance_mm: float = 2.0
    ) -> GraspResult:
        """The jaws close at the tool pose: pick the part under them if it is held right."""
        with self._lock:
            self._gripper = GripperState.CLOSED
            self._bump()
            if self._held is not None:
                return GraspResult(self._held, "already holding a part")
            tool = self._tool
            if not self._parts:
                return self._miss("no part on the table")
            nearest = min(
                self._parts.values(), key=lambda p: math.hypot(p.x_mm - tool.x, p.y_mm - tool.y)
            )
            dist = math.hypot(nearest.x_mm - tool.x, nearest.y_mm - tool.y)
            reach = nearest.length_mm / 2 + 4.0  # the open jaws can touch it
            top = self.table_z_mm + nearest.height_mm + z_tolerance_mm
            if tool.z > top:
                return self._miss(
                    f"jaws closed at z {tool.z:.1f} mm, above the parts (max {top:.1f})"
                )
            if dist > reach:
                return self._miss(f"nothing under the jaws (nearest part {dist:.1f} mm away)")
            err = grasp_angle_error(tool.r, nearest.angle_deg, self.gripper_offset_deg)
            if dist <= position_tolerance_mm and err <= angle_tolerance_deg:
                del self._parts[nearest.id]
                self._held = nearest
                self._held_r = tool.r
                self._stats.grasps += 1
                self._stats.events.append(f"picked {nearest.id} ({nearest.category_name})")
                log.debug("picked %s at %.1f mm / %.1f deg off", nearest.id, dist, err)
                self._bump()
                self._persist()
                return GraspResult(nearest, "picked")
            why = (
                f"{nearest.id} missed: {dist:.1f} mm from its centre (tolerance "
                f"{position_tolerance_mm:g}), gripper {err:.1f} deg off its axis (tolerance "
                f"{angle_tolerance_deg:g})"
            )
            nudged = self._nudge(nearest)
            return self._miss(why, nudged)

    def _miss(self, why: str, nudged: SimPart | None = None) -> GraspResult:
        self._stats.misses += 1
        self._stats.events.append(why)
        log.debug("grasp miss: %s", why)
        return GraspResult(None, why, nudged)

    def _nudge(self, part: SimPart) -> SimPart:
        """Closing jaws push a part they did not grip: a small shift and turn."""
        step = self._rng.uniform(0.5, 2.0)
        direction = self._rng.uniform(0, 2 * math.pi)
        turn = self._rng.uniform(-8.0, 8.0)
        moved = part.moved(
            part.x_mm + step * math.cos(direction),
            part.y_mm + step * math.sin(direction),
            part.angle_deg + turn,
        )
        self._parts[part.id] = moved
        self._bump()
        self._persist()
        return moved

    def open_gripper(self) -> tuple[SimPart, str] | None:
        """The jaws open: a held part falls into the bin under the tool, or onto the table.
        Returns (part, bin name or "table"), or None when nothing was held."""
        with self._lock:
            self._gripper = GripperState.OPEN
            self._bump()
            return self._release()

    def relax_gripper(self) -> tuple[SimPart, str] | None:
        with self._lock:
            self._gripper = GripperState.OFF
            self._bump()
            return self._release()

    def _release(self) -> tuple[SimPart, str] | None:
        if self._held is None:
            return None
        part = self._held_at_tool()
        assert part is not None
        self._held = None
        tool = self._tool
        for name, (bx, by, _bz) in self._bins.items():
            if math.hypot(tool.x - bx, tool.y - by) <= self.bin_radius_mm:
                self._bin_contents[name].append(part)
                self._stats.events.append(f"dropped {part.id} ({part.category_name}) into {name}")
                self._bump()
                self._persist()
                return part, name
        self._parts[part.id] = part
        self._stats.table_drops += 1
        self._stats.events.append(f"dropped {part.id} on the table at ({tool.x:.1f}, {tool.y:.1f})")
        self._bump()
        self._persist()
        return part, "table"

    # --- persistence (a simulated table that outlives the process) ------------------
    def persist_to(self, path: str | Path | None) -> None:
        """Write the world to ``path`` now and after every grasp, nudge and release (atomically),
        so a process killed mid-job leaves the table as it was at its last physical change."""
        with self._lock:
            self._persist_path = None if path is None else Path(path)
            self._persist()

    def _persist(self) -> None:
        if self._persist_path is None:
            return
        try:
            atomic_write_json(self._persist_path, self.to_state(), indent=None)
        except OSError as exc:
            log.error("simulated world: cannot write %s: %s", self._persist_path, exc)

    def to_state(self) -> dict[str, Any]:
        """The table as plain JSON data (parts on the table, in the bins, in the jaws)."""
        with self._lock:
            return {
                "format": STATE_FORMAT,
                "version": STATE_VERSION,
                "seed": None if self.scene is None else self.scene.seed,
                "table": [asdict(p) for p in self._parts.values()],
                "held": None if self._held is None else asdict(self._held),
                "bins": {n: [asdict(p) for p in items] for n, items in self._bin_contents.items()},
                "tool": [self._tool.x, self._tool.y, self._tool.z, self._tool.r],
                "grasps": self._stats.grasps,
                "misses": self._stats.misses,
            }

    def load_state(self, state: Any, source: str = "simulated world state") -> None:
        """Put the table back as :meth:`to_state` left it. A part that was in the jaws falls back
        where it was picked up (the process that held it is gone) and the tool starts parked,
        out of the camera's view. Raises ``ValueError`` naming ``source`` and what was
        expected."""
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
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{source}: malformed ({exc}); {expected}") from None
        if set(bins) != set(self._bins):
            raise ValueError(f"{source}: bins {sorted(bins)}; expected {sorted(self._bins)}")
        ids = [p.id for p in table] + [p.id for items in bins.values() for p in items]
        if len(ids) != len(set(ids)):
            raise ValueError(f"{source}: a part is in two places; {expected}")
        with self._lock:
            self._parts = {p.id: p for p in table}
            self._bin_contents = bins
            self._held = None
            self._gripper = GripperState.OFF
            # the simulated arm of the new process starts parked at its home pose, out of the
            # camera's view (the saved pose is kept in the file, for the record)
            self._tool = PARKED_TOOL
            self._stats = _Stats(
                grasps=int(state.get("grasps", 0)), misses=int(state.get("misses", 0))
            )
            self._bump()
            self._persist()

    def load_state_file(self, path: str | Path) -> None:
        """:meth:`load_state` from a JSON file written by :meth:`persist_to`."""
        p = Path(path)
        text = read_text(p, "simulated world state", ValueError)
        try:
            state = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{p}: cannot read the simulated world state: {exc}") from None
        self.load_state(state, str(p))


STATE_FORMAT = "sorter_gui.simworld"
STATE_VERSION = 1
