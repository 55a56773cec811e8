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

import logging
import math
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sorter_gui.domain.arm import ArmLimits, GripperState, Pose
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.fileio import atomic_write_json
from sorter_gui.sim import truth, world_grasp, world_push, world_state
from sorter_gui.sim.geometry import CameraMount
from sorter_gui.sim.hostile import HostileSettings, TableLook, make_hostile_scene
from sorter_gui.sim.jaws import Jaws
from sorter_gui.sim.looks import LOOK_NAMES, check_renderable
from sorter_gui.sim.marks import DEFAULT_FIDUCIAL_RADIUS_MM
from sorter_gui.sim.scene import DEFAULT_TABLE_Z_MM, SimPart, SimScene, make_scene
from sorter_gui.sim.world_grasp import GraspResult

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
    clock: int = 0  # grasps tried so far (the hostile light drifts over them)
    shift_px: tuple[float, float] = (0.0, 0.0)  # the bumped camera's image shift


@dataclass
class _Stats:
    grasps: int = 0
    misses: int = 0
    table_drops: int = 0
    events: list[str] = field(default_factory=list)
    tries: dict[str, int] = field(default_factory=dict)  # grasps aimed at each part
    first_ok: int = 0  # parts picked at the first grasp aimed at them
    on_covered: int = 0  # grasps at a part another lay on
    disturbed: list[tuple[str, str]] = field(default_factory=list)  # (part id, what happened)
    stranger_picks: int = 0  # strangers the jaws lifted (never a good thing)
    astray: int = 0  # grasps more than 3 mm from the nearest part's centre
    pushes: list[tuple[str, float]] = field(default_factory=list)  # (part id, mm) closed jaws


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
        jaws: Jaws | None = None,
        settings: HostileSettings | None = None,
        fiducials_mm: Sequence[tuple[float, float]] = (),
        fiducial_radius_mm: float = DEFAULT_FIDUCIAL_RADIUS_MM,
    ) -> None:
        """``jaws``: the gripper's jaws take room on the table (None: they take none);
        ``settings``: the hostile features a :meth:`reset` draws (None: today's table);
        ``bins``: {bin name: drop point} (default: one per paper part); ``part_names``: the
        catalogue :meth:`reset` draws tables from (default: the scene's, else the paper's);
        ``part_bins``: {part name: bin name} where a bin is not named after its part;
        ``fiducials_mm``: the marks printed on the table, ``fiducial_radius_mm`` big (the cell's
        table has :data:`~sorter_gui.sim.marks.DEFAULT_FIDUCIALS_MM` unless the config says)."""
        self.mount = mount or CameraMount()
        self.fiducials_mm = tuple((float(x), float(y)) for x, y in fiducials_mm)
        self.fiducial_radius_mm = float(fiducial_radius_mm)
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
        self._on: dict[str, str] = {}  # upper part id -> the part it lies on
        self.jaws = jaws
        self.settings = settings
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
            self._on = {u: lo for u, lo in scene.on if u in self._parts and lo in self._parts}
            self._bin_contents = {name: [] for name in self._bins}
            self._held = None
            self._stats = _Stats()
            self._bump()
            self._persist()

    def reset(self, seed: int, parts: int, **scene_options: object) -> SimScene:
        """A new seeded table of ``parts`` parts of the world's catalogue (a hostile one when
        the table it replaces was: :func:`sorter_gui.sim.hostile.make_hostile_scene`)."""
        options: dict[str, Any] = {"names": self.part_names, "mount": self.mount, **scene_options}
        if self.settings is not None and not self.settings.plain:
            scene = make_hostile_scene(seed, parts, self.settings, **options)
        else:
            scene = make_scene(seed, parts, **options)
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

    # --- the hostile table ------------------------------------------------------------
    @property
    def look(self) -> TableLook | None:
        """The table's surface, light and camera faults (None: today's plain table)."""
        return None if self.scene is None else self.scene.look

    def is_stranger(self, part: SimPart) -> bool:
        """Not a part of the world's catalogue: it must never be picked."""
        return part.category_name not in self.part_names

    def covered_by(self, part_id: str) -> str | None:
        """The id of a part lying on ``part_id``, or None."""
        with self._lock:
            return next((u for u, lo in self._on.items() if lo == part_id), None)

    def lies_on(self) -> dict[str, str]:
        """{upper part id: the part it lies on} for the heaps on the table now."""
        with self._lock:
            return dict(self._on)

    def _levels(self) -> dict[str, int]:
        levels: dict[str, int] = {}
        for pid in self._parts:
            n, seen = 0, pid
            while seen in self._on and n < len(self._on):
                seen, n = self._on[seen], n + 1
            levels[pid] = n
        return levels

    def camera_shift_px(self) -> tuple[float, float]:
        """How far the bumped camera's image has moved (pixels; (0, 0) before the bump)."""
        with self._lock:
            return self._shift()

    def _shift(self) -> tuple[float, float]:
        look = self.look
        # every closing of the jaws counts, a miss too: the bump is the arm's, not the detector's
        tried = self._stats.grasps + self._stats.misses
        if look is None or not look.bump_at_pick or tried < look.bump_at_pick:
            return (0.0, 0.0)
        return look.bump_px

    @property
    def disturbed(self) -> tuple[tuple[str, str], ...]:
        """Every part the jaws disturbed: (part id, what happened), oldest first."""
        with self._lock:
            return tuple(self._stats.disturbed)

    def sim_truth(self) -> dict[str, Any]:
        """What lies where, as the simulation knows it (:func:`sorter_gui.sim.truth.sim_truth`)."""
        with self._lock:
            return truth.sim_truth(self)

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
            levels = self._levels()
            return WorldSnapshot(
                self._version,
                tuple(sorted(self._parts.values(), key=lambda p: levels[p.id])),
                self._tool,
                self._gripper,
                self._held_at_tool(),
                self._marker,
                dict(self._bins),
                self.bin_radius_mm,
                self._stats.grasps + self._stats.misses,
                self._shift(),
            )

    def _held_at_tool(self) -> SimPart | None:
        if self._held is None:
            return None
        turn = self._tool.r - self._held_r
        return self._held.moved(self._tool.x, self._tool.y, self._held.angle_deg + turn)

    # --- the arm's side ---------------------------------------------------------------
    def set_tool_pose(self, pose: Pose) -> None:
        """Move the tool; closed jaws below the parts' tops push what they meet
        (:func:`sorter_gui.sim.world_push.sweep`)."""
        with self._lock:
            if pose != self._tool:
                world_push.sweep(self, self._tool, pose)
                self._tool = pose
                self._bump()

    def close_gripper(
        self, position_tolerance_mm: float, angle_tolerance_deg: float, z_tolerance_mm: float = 2.0
    ) -> GraspResult:
        """The jaws close at the tool pose: pick the part under them if it is held right
        (:func:`sorter_gui.sim.world_grasp.close_gripper`: heaps, jaws, strangers)."""
        return world_grasp.close_gripper(
            self, position_tolerance_mm, angle_tolerance_deg, z_tolerance_mm
        )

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
        return world_state.to_state(self)

    def load_state(self, state: Any, source: str = "simulated world state") -> None:
        """Put the table back as :meth:`to_state` left it (:func:`world_state.load_state`)."""
        world_state.load_state(self, state, source)

    def load_state_file(self, path: str | Path) -> None:
        """:meth:`load_state` from a JSON file written by :meth:`persist_to`."""
        world_state.load_state_file(self, path)


STATE_FORMAT = world_state.STATE_FORMAT
STATE_VERSION = world_state.STATE_VERSION
