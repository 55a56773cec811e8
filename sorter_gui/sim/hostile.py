"""The hostile table: seeded tables as a real one is, not as a test would like it.

:func:`make_hostile_scene` places the catalogue's parts touching (a fraction of them right next
to another, 0.05-1 mm apart) and in small heaps (a part lying partly on another: drawn on top,
physically stacked, recorded in ``SimScene.on``), and puts strangers among them (screws, nuts,
cable ties, tape, wire offcuts, coins, and renderable parts that are not in the catalogue:
``sim.stranger_looks``). :class:`TableLook` is the table's surface, its light that drifts during
a job (brightness, colour temperature, the arm's moving shadow), exposure flicker, specular
glints, and a camera bumped by a few pixels after so many picks; the simulated camera draws it
(:mod:`sorter_gui.sim.hostile_light`).

:class:`HostileSettings` is what ``[sim]`` asks for: ``table = "hostile"`` turns every feature
on at the values of :data:`HOSTILE_DEFAULTS`, ``"apart"`` (today's table) turns them off, and
each feature's own key overrides either.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from sorter_gui.domain.arm import ArmLimits, Pose
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.sim.geometry import CameraMount
from sorter_gui.sim.looks import LOOK_NAMES, check_renderable, look_index, size_range_mm
from sorter_gui.sim.render import BACKGROUNDS
from sorter_gui.sim.scene import (
    DEFAULT_TABLE_Z_MM,
    SimPart,
    SimScene,
    _table_angle,
    draw_image_angle,
    rectangles_overlap,
)
from sorter_gui.sim.stranger_looks import STRANGER_KINDS, stranger_size

TABLE_BACKGROUNDS: tuple[str, ...] = (*BACKGROUNDS, "printed")
FOREIGN_PART = "part"  # a stranger that is a renderable part outside the catalogue


@dataclass(frozen=True)
class TableLook:
    """How the table and its light look over a job (all off: today's table).

    ``light_drift``: brightness swing (fraction) and ``colour_drift``: colour-temperature swing
    (fraction, blue against red), both over ``drift_picks`` grasps; ``arm_shadow``: darkness of
    the arm's shadow (0..1); ``flicker``: exposure gain noise per frame (sigma, fraction);
    ``glints``: specular highlights on metal (0..1); ``bump_px``: the camera's image shift
    (dx, dy pixels) once ``bump_at_pick`` grasps have been tried, missed ones too (0, 0: never
    bumped)."""

    background: str = "mat"
    light_drift: float = 0.0
    colour_drift: float = 0.0
    drift_picks: float = 16.0
    arm_shadow: float = 0.0
    flicker: float = 0.0
    glints: float = 0.0
    bump_px: tuple[float, float] = (0.0, 0.0)
    bump_at_pick: int = 0

    @property
    def plain(self) -> bool:
        return self == TableLook(background=self.background)

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["bump_px"] = list(self.bump_px)
        return data

    @staticmethod
    def from_dict(data: Any, where: str) -> TableLook:
        """A look from :meth:`to_dict` (``ValueError`` naming ``where`` and the key)."""
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected an object with keys {_LOOK_KEYS}")
        unknown = sorted(set(data) - set(_LOOK_KEYS))
        if unknown:
            raise ValueError(f"{where}.{unknown[0]}: unknown key; expected one of {_LOOK_KEYS}")
        values: dict[str, Any] = {}
        for key, value in data.items():
            try:
                if key == "background":
                    if value not in TABLE_BACKGROUNDS:
                        raise ValueError
                    values[key] = str(value)
                elif key == "bump_px":
                    dx, dy = (float(v) for v in value)
                    values[key] = (dx, dy)
                elif key == "bump_at_pick":
                    values[key] = int(value)
                else:
                    values[key] = float(value)
                    if not math.isfinite(values[key]) or values[key] < 0:
                        raise ValueError
            except (TypeError, ValueError):
                expected = (
                    f"one of {TABLE_BACKGROUNDS}"
                    if key == "background"
                    else "[dx, dy] pixels"
                    if key == "bump_px"
                    else "a number >= 0"
                )
                raise ValueError(f"{where}.{key}: got {value!r}; expected {expected}") from None
        return TableLook(**values)


_LOOK_KEYS = [f.name for f in fields(TableLook)]


@dataclass(frozen=True)
class HostileSettings:
    """The hostile features ``[sim]`` turns on (see :func:`settings_from_config`)."""

    touching: float = 0.0  # fraction of parts put right next to another
    heaps: int = 0  # parts lying partly on another
    strangers: int = 0
    background: str = "mat"  # one of TABLE_BACKGROUNDS, or "random"
    light_drift: float = 0.0
    flicker: float = 0.0
    glints: bool = False
    arm_shadow: bool = False
    bump_px: float = 0.0  # how far the camera is bumped (pixels, in a seeded direction)
    bump_at_pick: int = 8
    fingers: bool = False  # the jaws take room on the table (``SimWorld.jaws``)

    @property
    def plain(self) -> bool:
        return self == HostileSettings()

    def look(self, rng: np.random.Generator) -> TableLook:
        bg = self.background
        if bg == "random":
            bg = TABLE_BACKGROUNDS[int(rng.integers(len(TABLE_BACKGROUNDS)))]
        turn = float(rng.uniform(0, 2 * math.pi))
        bump = (self.bump_px * math.cos(turn), self.bump_px * math.sin(turn))
        return TableLook(
            background=bg,
            light_drift=self.light_drift,
            colour_drift=self.light_drift * 0.8,
            drift_picks=float(rng.uniform(12.0, 24.0)),
            arm_shadow=0.35 if self.arm_shadow else 0.0,
            flicker=self.flicker,
            glints=0.8 if self.glints else 0.0,
            bump_px=(round(bump[0], 2), round(bump[1], 2)),
            bump_at_pick=self.bump_at_pick if self.bump_px else 0,
        )


#: ``table = "hostile"``: every feature on, at these values (the bump is a fault you ask for).
HOSTILE_DEFAULTS = HostileSettings(
    touching=0.5,
    heaps=3,
    strangers=3,
    background="random",
    light_drift=0.15,
    flicker=0.03,
    glints=True,
    arm_shadow=True,
    bump_px=0.0,
    fingers=True,
)
SETTING_KEYS: tuple[str, ...] = tuple(f.name for f in fields(HostileSettings))


def settings_from_config(sim: Any) -> HostileSettings:
    """What a ``[sim]`` section (``SimConfig``) asks for: the table's preset, each key set
    in the section over it (a key left unset follows ``table``)."""
    base = HOSTILE_DEFAULTS if getattr(sim, "table", "apart") == "hostile" else HostileSettings()
    given = {k: getattr(sim, k) for k in SETTING_KEYS if getattr(sim, k, None) is not None}
    if isinstance(given.get("touching"), bool):
        given["touching"] = HOSTILE_DEFAULTS.touching if given["touching"] else 0.0
    return replace(base, **given)


def make_hostile_scene(
    seed: int,
    parts: int,
    settings: HostileSettings = HOSTILE_DEFAULTS,
    *,
    mount: CameraMount | None = None,
    margin_mm: float = 10.0,
    angles: str = "any",
    names: Sequence[str] = PAPER_PARTS,
    limits: ArmLimits | None = None,
) -> SimScene:
    """A seeded hostile table: ``parts`` catalogue parts (``settings.heaps`` of them lying
    partly on another, ``settings.touching`` of the rest right next to one) and
    ``settings.strangers`` strangers, all in view and in reach. The same arguments always give
    the same table."""
    mount = mount or CameraMount()
    limits = limits or ArmLimits()
    catalogue = check_renderable(names, "make_hostile_scene: parts")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x4057]))
    placer = _Placer(mount, limits, margin_mm, angles, rng)
    looks = [look_index(n) for n in catalogue]
    heaps = min(settings.heaps, parts // 2)
    on: list[tuple[str, str]] = []
    for index in range(parts):
        category = looks[int(rng.integers(len(looks)))]
        (lo_l, hi_l), (lo_w, hi_w) = size_range_mm(category)
        size = (float(rng.uniform(lo_l, hi_l)), float(rng.uniform(lo_w, hi_w)))
        base = SimPart(f"p{index:03d}", category, 0, 0, 0, *size, size[1], int(rng.integers(2**31)))
        upper = index >= parts - heaps
        part = placer.place(base, touching=settings.touching, heap=upper)
        if part is None:
            raise ValueError(
                f"make_hostile_scene: could not place {parts} parts in the camera's view "
                f"(placed {index}); ask for fewer parts"
            )
        if placer.lower is not None:
            on.append((part.id, placer.lower.id))
    foreign = [n for n in LOOK_NAMES if n not in catalogue]
    pool = [*STRANGER_KINDS, *([FOREIGN_PART] if foreign else [])]
    for index in range(settings.strangers):
        kind = pool[int(rng.integers(len(pool)))]
        style = int(rng.integers(2**31))
        if kind == FOREIGN_PART:
            category = look_index(foreign[int(rng.integers(len(foreign)))])
            (lo_l, hi_l), (lo_w, hi_w) = size_range_mm(category)
            length, width = float(rng.uniform(lo_l, hi_l)), float(rng.uniform(lo_w, hi_w))
            base = SimPart(f"s{index:03d}", category, 0, 0, 0, length, width, width, style)
        else:
            length, width, height = stranger_size(kind, rng)
            base = SimPart(f"s{index:03d}", -1, 0, 0, 0, length, width, height, style, kind)
        part = placer.place(base, touching=settings.touching, heap=False)
        if part is None:
            raise ValueError(
                f"make_hostile_scene: no room for stranger {index + 1} of {settings.strangers}"
            )
    return SimScene(int(seed), tuple(placer.placed), catalogue, tuple(on), settings.look(rng))


def _camera_axes(mount: CameraMount, x: float, y: float) -> tuple[float, float]:
    """The inverse of ``CameraMount.table_from_camera_axes`` for one point."""
    a, b = mount.center_mm[1] - y, mount.center_mm[0] - x
    c, s = math.cos(math.radians(mount.rotation_deg)), math.sin(math.radians(mount.rotation_deg))
    return c * a + s * b, -s * a + c * b


class _Placer:
    """Places parts one by one: free, right next to a placed one, or partly on one."""

    def __init__(
        self,
        mount: CameraMount,
        limits: ArmLimits,
        margin_mm: float,
        angles: str,
        rng: np.random.Generator,
    ) -> None:
        self.mount, self.limits, self.rng, self.angles = mount, limits, rng, angles
        self.geometry = mount.geometry()
        self.hu = mount.view_mm[0] / 2 - margin_mm
        self.hv = mount.view_mm[1] / 2 - margin_mm
        self.placed: list[SimPart] = []
        self.stacked: set[str] = set()  # parts in a heap (upper or lower)
        self.lower: SimPart | None = None

    def _at(self, base: SimPart, x: float, y: float, angle: float) -> SimPart | None:
        u, v = _camera_axes(self.mount, x, y)
        reach = base.length_mm / 2
        if abs(u) > self.hu - reach or abs(v) > self.hv - reach:
            return None
        if self.limits.violation(Pose(x, y, DEFAULT_TABLE_Z_MM)) is not None:
            return None
        return base.moved(x, y, angle)

    def _free_angle(self, x: float, y: float) -> float:
        image_angle = draw_image_angle(self.rng, self.angles, 4.0)
        u, v = self.geometry.table_to_ideal_pixel([x, y])[0]
        return _table_angle(self.geometry.pixel_to_table_h, u, v, image_angle)

    def place(self, base: SimPart, *, touching: float, heap: bool) -> SimPart | None:
        rng = self.rng
        self.lower = None
        for attempt in range(600):
            mode = "free"
            if self.placed and attempt < 400:
                if heap:
                    mode = "heap"
                elif rng.random() < touching:
                    mode = "touch"
            if mode == "free":
                eu = rng.uniform(-self.hu, self.hu)
                ev = rng.uniform(-self.hv, self.hv)
                x, y = self.mount.table_from_camera_axes([eu, ev])[0]
                cand = self._at(base, x, y, self._free_angle(x, y))
                others, lower = self.placed, None
            else:
                pool = [p for p in self.placed if p.id not in self.stacked and not p.kind]
                if not pool:
                    continue
                lower = pool[int(rng.integers(len(pool)))]
                a = math.radians(lower.angle_deg)
                ax, ay = (math.cos(a), math.sin(a)), (-math.sin(a), math.cos(a))
                side = 1 if rng.random() < 0.5 else -1
                if mode == "touch":
                    angle = lower.angle_deg + float(rng.uniform(-12, 12))
                    off = (lower.width_mm + base.width_mm) / 2 + float(rng.uniform(0.05, 1.0))
                    along = float(rng.uniform(-0.35, 0.35)) * lower.length_mm
                else:  # lying across one end of the lower part, its centre off it
                    angle = lower.angle_deg + float(rng.uniform(35, 145))
                    off = float(rng.uniform(-0.3, 0.3)) * lower.width_mm
                    along = side * float(rng.uniform(0.2, 0.38)) * lower.length_mm
                    side = 1
                x = lower.x_mm + along * ax[0] + side * off * ay[0]
                y = lower.y_mm + along * ax[1] + side * off * ay[1]
                cand = self._at(base, x, y, angle % 180.0)
                others = [p for p in self.placed if mode == "touch" or p.id != lower.id]
            if cand is None:
                continue
            gap = 0.0 if mode != "free" else 0.5
            if any(rectangles_overlap(cand, other, gap) for other in others):
                continue
            if mode == "heap":
                assert lower is not None
                self.stacked |= {cand.id, lower.id}
                self.lower = lower
            self.placed.append(cand)
            return cand
        return None
