"""What the parts the renderer knows look like from above, by name.

:func:`renderable_parts` lists them: the paper's three (``stabilivolt``, ``drcode``,
``inductance``; :mod:`sorter_gui.sim.paper_looks`) and common through-hole components
(``resistor``, ``ceramic_capacitor``, ``electrolytic_capacitor``, ``to92_transistor``, ``led``,
``fuse``, ``dip_ic``; :mod:`sorter_gui.sim.component_looks`). :func:`random_look` draws a
plausible look of one, :func:`draw_canonical` paints it in its own frame (long axis along +x,
millimetres, centred on its full extent, so the centre of an axis-aligned box around the drawn
part is the part's centre) into a premultiplied BGR float image and an alpha mask; the renderer
warps that into the scene. :func:`check_renderable` refuses, with one clear message, a
catalogue the renderer cannot draw.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from sorter_gui.domain.catalogue import CatalogueError, check_part_names, describe
from sorter_gui.sim import component_looks, paper_looks, stranger_looks
from sorter_gui.sim.canvas import Canvas, Colour, PartLook
from sorter_gui.sim.paper_looks import (
    DRCODE,
    INDUCTANCE,
    LENGTH_RANGE_MM,
    STABILIVOLT,
    WIDTH_RANGE_MM,
)

#: Every look, in the order of ``PartLook.category`` (the paper's three first).
LOOK_NAMES: tuple[str, ...] = (*paper_looks.NAMES, *component_looks.COMPONENTS)


def renderable_parts() -> tuple[str, ...]:
    """The part names the simulated camera and the synthetic datasets can draw."""
    return LOOK_NAMES


def check_renderable(names: Iterable[str], where: str = "catalogue") -> tuple[str, ...]:
    """``names`` as a tuple when the renderer can draw every one; else :class:`CatalogueError`
    naming the parts it cannot draw and the ones it can."""
    parts = check_part_names(names, where)
    unknown = [n for n in parts if n not in LOOK_NAMES]
    if unknown:
        raise CatalogueError(
            f"{where}: the simulated cell cannot draw {', '.join(unknown)}; it draws the parts "
            f"{describe(LOOK_NAMES)}"
        )
    return parts


def look_index(part: int | str) -> int:
    """The look's index in :data:`LOOK_NAMES` (an int is taken as one already)."""
    if isinstance(part, str):
        check_renderable([part], "part")
        return LOOK_NAMES.index(part)
    if not 0 <= int(part) < len(LOOK_NAMES):
        raise ValueError(
            f"unknown part category {part!r}; expected 0..{len(LOOK_NAMES) - 1} or a name of "
            f"{describe(LOOK_NAMES)}"
        )
    return int(part)


def size_range_mm(part: int | str) -> tuple[tuple[float, float], tuple[float, float]]:
    """(length range, width range) in mm of a look: what :func:`sample_size` draws from."""
    index = look_index(part)
    if index < len(paper_looks.NAMES):
        return LENGTH_RANGE_MM[index], WIDTH_RANGE_MM[index]
    spec = component_looks.COMPONENTS[LOOK_NAMES[index]]
    return spec[3], spec[4]


def sample_size(part: int | str, rng: np.random.Generator) -> tuple[float, float]:
    """A plausible (length, width) in mm (the paper's parts: uniform over their ranges)."""
    index = look_index(part)
    if index < len(paper_looks.NAMES):
        length = float(rng.uniform(*LENGTH_RANGE_MM[index]))
        return length, float(rng.uniform(*WIDTH_RANGE_MM[index]))
    return component_looks.COMPONENTS[LOOK_NAMES[index]][0](rng)


def random_look(
    category: int | str,
    rng: np.random.Generator,
    length_mm: float | None = None,
    width_mm: float | None = None,
) -> PartLook:
    """A plausible look of ``category`` (an index into :data:`LOOK_NAMES`, or a name); sizes
    are drawn unless given."""
    index = look_index(category)
    if index < len(paper_looks.NAMES):
        lo, hi = LENGTH_RANGE_MM[index]
        length = float(length_mm if length_mm is not None else rng.uniform(lo, hi))
        wlo, whi = WIDTH_RANGE_MM[index]
        width = float(width_mm if width_mm is not None else rng.uniform(wlo, whi))
        return paper_looks.paper_look(index, length, width, rng)
    sampler, maker, _draw, _lr, _wr = component_looks.COMPONENTS[LOOK_NAMES[index]]
    if length_mm is None or width_mm is None:
        length, width = sampler(rng)
        length = float(length_mm) if length_mm is not None else length
        width = float(width_mm) if width_mm is not None else width
    else:
        length, width = float(length_mm), float(width_mm)
    return maker(index, length, width, rng)


def draw_canonical(
    look: PartLook, ppm: float
) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Draw ``look`` with its axis along +x at ``ppm`` pixels per mm.

    Returns premultiplied BGR (H, W, 3) float32, alpha (H, W) float32 in [0, 1], and the canvas
    pixel (pixel-edge coordinates) where the part-frame origin lies.
    """
    kind = look.kind or LOOK_NAMES[look.category]
    cv = Canvas(look, ppm)
    if kind in paper_looks.DRAW:
        paper_looks.DRAW[kind](cv, look)
    elif kind in stranger_looks.DRAW:
        stranger_looks.DRAW[kind](cv, look)
    else:
        component_looks.COMPONENTS[kind][2](cv, look)
    return cv.result()


__all__ = [
    "DRCODE",
    "INDUCTANCE",
    "LENGTH_RANGE_MM",
    "LOOK_NAMES",
    "STABILIVOLT",
    "WIDTH_RANGE_MM",
    "Colour",
    "PartLook",
    "check_renderable",
    "draw_canonical",
    "look_index",
    "random_look",
    "renderable_parts",
    "sample_size",
    "size_range_mm",
]
