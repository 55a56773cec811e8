"""Seeded tables for the simulated cell: the parts (``SimPart``), a table of them
(``SimScene``) and :func:`make_scene`, which places non-overlapping parts inside the camera's
view and the arm's reach. The live table they are put on is :class:`sorter_gui.sim.world.SimWorld`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Any

import numpy as np

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.domain.angles import DIRECTION_DEGREES
from sorter_gui.domain.arm import ArmLimits, Pose
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.sim.geometry import CameraMount
from sorter_gui.sim.looks import (
    LOOK_NAMES,
    PartLook,
    check_renderable,
    look_index,
    random_look,
    size_range_mm,
)
from sorter_gui.sim.stranger_looks import STRANGER_KINDS, stranger_look

DEFAULT_TABLE_Z_MM = -50.0


@dataclass(frozen=True)
class SimPart:
    """A part on the table. ``category`` is its look's index in ``sim.looks.LOOK_NAMES`` (the
    renderer's parts; the paper's three are 0..2); ``angle_deg`` is its long axis in the table
    frame (CCW from +x seen from above, in [0, 180)); ``length_mm`` includes the leads;
    ``style_seed`` fixes its look. ``kind`` names a stranger's look that is no part the
    renderer's catalogue knows (a screw, a nut: ``sim.stranger_looks.STRANGER_KINDS``; its
    ``category`` is then -1); empty for a part of ``LOOK_NAMES``."""

    id: str
    category: int
    x_mm: float
    y_mm: float
    angle_deg: float
    length_mm: float
    width_mm: float
    height_mm: float
    style_seed: int = 0
    kind: str = ""

    @property
    def center(self) -> tuple[float, float]:
        return (self.x_mm, self.y_mm)

    @property
    def size(self) -> tuple[float, float]:
        """(length, width) in mm."""
        return (self.length_mm, self.width_mm)

    @property
    def category_name(self) -> str:
        return self.kind or LOOK_NAMES[self.category]

    @cached_property
    def look(self) -> PartLook:
        rng = np.random.default_rng(self.style_seed)
        if self.kind:
            return stranger_look(self.kind, rng, self.length_mm, self.width_mm)
        return random_look(self.category, rng, self.length_mm, self.width_mm)

    def moved(self, x_mm: float, y_mm: float, angle_deg: float | None = None) -> SimPart:
        angle = self.angle_deg if angle_deg is None else angle_deg % 180.0
        return replace(self, x_mm=float(x_mm), y_mm=float(y_mm), angle_deg=float(angle))


_PART_FIELDS = {f.name for f in fields(SimPart)}
_OPTIONAL_FIELDS = {"kind"}  # absent from files written before strangers existed


def part_from_dict(data: Any) -> SimPart:
    """A part back from ``dataclasses.asdict``; ``ValueError`` when keys or values are wrong."""
    if not isinstance(data, dict) or not (
        _PART_FIELDS - _OPTIONAL_FIELDS <= set(data) <= _PART_FIELDS
    ):
        raise ValueError(f"a part must have exactly the keys {sorted(_PART_FIELDS)}")
    kind = str(data.get("kind", ""))
    part = SimPart(
        id=str(data["id"]),
        category=int(data["category"]),
        x_mm=float(data["x_mm"]),
        y_mm=float(data["y_mm"]),
        angle_deg=float(data["angle_deg"]),
        length_mm=float(data["length_mm"]),
        width_mm=float(data["width_mm"]),
        height_mm=float(data["height_mm"]),
        style_seed=int(data["style_seed"]),
        kind=kind,
    )
    numbers = (part.x_mm, part.y_mm, part.angle_deg, part.length_mm, part.width_mm, part.height_mm)
    known = (
        part.category == -1 and kind in STRANGER_KINDS
        if kind
        else part.category in range(len(LOOK_NAMES))
    )
    if not known or not all(map(math.isfinite, numbers)):
        raise ValueError(f"part {part.id}: category or coordinates out of range")
    return part


@dataclass(frozen=True)
class SimScene:
    """A seeded table: the parts it starts with, drawn from the catalogue ``names``. ``on``:
    (upper id, lower id) for each part lying partly on another (a heap; the lower one cannot be
    lifted while the upper one is there); ``look``: the hostile table's surface, light and
    camera faults (a :class:`sorter_gui.sim.hostile.TableLook`; None: today's plain table)."""

    seed: int
    parts: tuple[SimPart, ...]
    names: tuple[str, ...] = PAPER_PARTS
    on: tuple[tuple[str, str], ...] = ()
    look: Any = None


def _rect_corners(part: SimPart, grow: float) -> np.ndarray:
    a = math.radians(part.angle_deg)
    ax = np.array([math.cos(a), math.sin(a)])
    ay = np.array([-math.sin(a), math.cos(a)])
    hl, hw = part.length_mm / 2 + grow, part.width_mm / 2 + grow
    c = np.array(part.center)
    return np.array(
        [c + sx * hl * ax + sy * hw * ay for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    )


def rectangles_overlap(a: SimPart, b: SimPart, gap_mm: float = 0.0) -> bool:
    """Whether the two parts' footprints, each grown by ``gap_mm / 2``, intersect (SAT test)."""
    reach = (math.hypot(a.length_mm, a.width_mm) + math.hypot(b.length_mm, b.width_mm)) / 2
    if math.hypot(a.x_mm - b.x_mm, a.y_mm - b.y_mm) > reach + gap_mm:
        return False
    pa, pb = _rect_corners(a, gap_mm / 2), _rect_corners(b, gap_mm / 2)
    for poly in (pa, pb):
        for i in range(2):
            edge = poly[i + 1] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            qa, qb = pa @ axis, pb @ axis
            if qa.max() < qb.min() or qb.max() < qa.min():
                return False
    return True


ANGLE_MODES = ("any", "paper")


def check_angle_mode(angles: str, where: str) -> None:
    if angles not in ANGLE_MODES:
        raise ValueError(f"{where}: angles must be one of {ANGLE_MODES}, got {angles!r}")


def draw_image_angle(rng: np.random.Generator, angles: str, jitter_deg: float) -> float:
    """An image angle (degrees, CCW on screen): uniform for "any", near a class for "paper"."""
    if angles == "any":
        return float(rng.uniform(0.0, 180.0))
    return float(DIRECTION_DEGREES[int(rng.integers(4))] + rng.uniform(-1, 1) * jitter_deg)


def make_scene(
    seed: int,
    parts: int,
    *,
    mount: CameraMount | None = None,
    margin_mm: float = 10.0,
    min_gap_mm: float = 4.0,
    angles: str = "any",
    angle_jitter_deg: float = 4.0,
    names: Sequence[str] = PAPER_PARTS,
    categories: Iterable[int] | None = None,
    limits: ArmLimits | None = None,
) -> SimScene:
    """A seeded table of ``parts`` non-overlapping parts inside the camera's view.

    ``names``: the catalogue the parts are drawn from (any renderable parts; a name the renderer
    cannot draw is a ``CatalogueError``, a ``ValueError``); ``categories``: indices into
    ``names`` to draw from (default: all).

    ``angles="any"``: parts lie at any angle (uniform over [0, 180) on screen), as on a real
    table; ``"paper"``: in the paper's four direction classes (0/45/90/135 degrees on screen)
    with up to ``angle_jitter_deg`` of jitter. Parts are at least ``min_gap_mm`` apart, all
    within the arm's reach, so every part can be picked. The same arguments always give the
    same scene.
    """
    check_angle_mode(angles, "make_scene")
    if parts < 0:
        raise ValueError(f"make_scene: parts must be >= 0, got {parts}")
    mount = mount or CameraMount()
    limits = limits or ArmLimits()
    catalogue = check_renderable(names, "make_scene: parts")
    cats = tuple(range(len(catalogue))) if categories is None else tuple(int(c) for c in categories)
    if not cats or any(c not in range(len(catalogue)) for c in cats):
        raise ValueError(
            f"make_scene: categories must be indices 0..{len(catalogue) - 1}, got {cats}"
        )
    looks = [look_index(n) for n in catalogue]
    geometry = mount.geometry()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7AB1E]))
    hu = mount.view_mm[0] / 2 - margin_mm
    hv = mount.view_mm[1] / 2 - margin_mm
    placed: list[SimPart] = []
    for index in range(parts):
        category = looks[cats[int(rng.integers(len(cats)))]]
        length_range, width_range = size_range_mm(category)
        length = float(rng.uniform(*length_range))
        width = float(rng.uniform(*width_range))
        image_angle = draw_image_angle(rng, angles, angle_jitter_deg)
        style = int(rng.integers(2**31))
        for _attempt in range(400):
            eu = rng.uniform(-hu + length / 2, hu - length / 2)
            ev = rng.uniform(-hv + length / 2, hv - length / 2)
            x, y = mount.table_from_camera_axes([eu, ev])[0]
            u, v = geometry.table_to_ideal_pixel([x, y])[0]
            angle = _table_angle(geometry.pixel_to_table_h, u, v, image_angle)
            candidate = SimPart(
                f"p{index:03d}", category, float(x), float(y), angle, length, width, width, style
            )
            if limits.violation(Pose(x, y, DEFAULT_TABLE_Z_MM)) is not None:
                continue
            if not any(rectangles_overlap(candidate, other, min_gap_mm) for other in placed):
                placed.append(candidate)
                break
        else:
            raise ValueError(
                f"make_scene: could not place {parts} parts at least {min_gap_mm} mm apart in "
                f"the camera's view (placed {len(placed)}); ask for fewer parts"
            )
    return SimScene(int(seed), tuple(placed), catalogue)


def _table_angle(pixel_to_table_h: np.ndarray, u: float, v: float, image_angle: float) -> float:
    return PlanarMapping(pixel_to_table_h).table_angle(u, v, image_angle)
