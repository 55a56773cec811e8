"""Strangers: what lies on a real sorting table that is no part of any catalogue, drawn from
above in its own frame (long axis along +x, millimetres) like the parts in ``looks.py``.

- screw: an M2.5-M4 pan-head screw lying on its side: a round head with a cross slot, a
  threaded shank (bright zinc or black oxide).
- nut: an M2.5-M5 hex nut lying flat, the hole showing the table through it.
- cable_tie: a nylon tie's cut tail or a whole short tie (white, black or natural), with its
  ratchet head.
- tape: a torn scrap of masking or clear tape, translucent.
- wire: a wire offcut: insulated hook-up wire with stripped ends, or a clipped lead (bare tinned
  copper, as every soldering session leaves).
- coin: a coin, copper, brass or silver, with a rim and worn relief.

A stranger is a :class:`sorter_gui.sim.scene.SimPart` with ``kind`` set and ``category`` -1; the
sorting job must never put one in a bin.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

from sorter_gui.sim.canvas import LEAD, Canvas, Colour, PartLook, tint

Size = tuple[float, float, float]  # length, width, height (mm)


def _screw_size(rng: np.random.Generator) -> Size:
    head = float(rng.uniform(4.5, 7.0))
    return head * 0.6 + float(rng.uniform(5.0, 14.0)), head, head * 0.45


def _nut_size(rng: np.random.Generator) -> Size:
    corners = float(rng.uniform(5.5, 9.2))
    return corners, corners, corners * 0.4


def _tie_size(rng: np.random.Generator) -> Size:
    w = float(rng.uniform(2.4, 3.6))
    return float(rng.uniform(22.0, 80.0)), w + 2.0, 1.6


def _tape_size(rng: np.random.Generator) -> Size:
    return float(rng.uniform(10.0, 28.0)), float(rng.uniform(7.0, 18.0)), 0.1


def _wire_size(rng: np.random.Generator) -> Size:
    if rng.random() < 0.5:  # a clipped lead
        return float(rng.uniform(6.0, 22.0)), 0.6, 0.6
    return float(rng.uniform(10.0, 40.0)), float(rng.uniform(1.2, 1.9)), 1.5


def _coin_size(rng: np.random.Generator) -> Size:
    d = float(rng.uniform(16.0, 25.5))
    return d, d, 1.7


_STEEL: Colour = (188.0, 186.0, 184.0)
_BLACK_OXIDE: Colour = (52.0, 50.0, 50.0)


def _look(kind: str, length: float, width: float, height: float, rng: np.random.Generator):
    jitter = rng.uniform(-12, 12, size=3)
    variant = int(rng.integers(3))
    body: Colour
    if kind == "screw":
        body = _STEEL if variant else _BLACK_OXIDE
    elif kind == "nut":
        body = (172.0, 170.0, 168.0) if variant else (120.0, 160.0, 175.0)  # zinc, brass-ish
    elif kind == "cable_tie":
        body = ((235.0, 238.0, 238.0), (35.0, 35.0, 38.0), (190.0, 215.0, 222.0))[variant]
    elif kind == "tape":
        body = ((150.0, 205.0, 225.0), (230.0, 230.0, 225.0), (60.0, 170.0, 230.0))[variant]
    elif kind == "wire":
        body = ((40.0, 40.0, 200.0), (30.0, 30.0, 30.0), (200.0, 110.0, 40.0))[variant]
        variant = 9 if width < 1.0 else variant  # 9: a clipped bare lead
    else:  # coin
        body = ((80.0, 115.0, 185.0), (80.0, 170.0, 200.0), (195.0, 195.0, 198.0))[variant]
    return PartLook(
        category=-1,
        length_mm=length,
        width_mm=width,
        body_length_mm=width * 0.6 if kind == "screw" else length,
        lead_width_mm=min(width, 0.6),
        body_colour=tint(body, jitter),
        band_colours=(),
        variant=variant,
        flip=bool(rng.random() < 0.5),
        kind=kind,
        pins=int(rng.integers(1 << 30)),  # the stranger's own pattern seed
        thickness_mm=height,
    )


def _draw_screw(cv: Canvas, look: PartLook) -> None:
    half = look.length_mm / 2
    head_len = look.body_length_mm
    sign = -1.0 if look.flip else 1.0
    shank_r = look.width_mm * 0.26
    head_lo, head_hi = (half - head_len, half) if sign > 0 else (-half, -half + head_len)
    shank_lo, shank_hi = (-half, head_lo) if sign > 0 else (head_hi, half)
    mask = cv.cylinder(shank_lo, shank_hi, shank_r, look.body_colour, round_ends=shank_r * 0.5)
    pitch = 0.5 + shank_r * 0.15
    x = shank_lo + pitch / 2
    dark = tuple(v * 0.55 for v in look.body_colour)
    while x < shank_hi - pitch / 2:
        cv.band(mask, x, x + pitch * 0.35, shank_r, dark)  # type: ignore[arg-type]
        x += pitch
    cv.cylinder(head_lo, head_hi, look.width_mm / 2, look.body_colour, round_ends=head_len * 0.45)
    mid = (head_lo + head_hi) / 2
    cv.box(mid - 0.3, mid + 0.3, -look.width_mm * 0.3, look.width_mm * 0.3, dark)  # type: ignore[arg-type]


def _draw_nut(cv: Canvas, look: PartLook) -> None:
    r = look.width_mm / 2
    turn = (look.pins % 60) * math.pi / 180
    xx, yy = cv.xs[None, :], cv.ys[:, None]
    ang = np.arctan2(yy, xx) - turn
    rad = np.hypot(xx, yy)
    # a regular hexagon of circumradius r: distance to the edge at angle a
    sector = np.mod(ang, math.pi / 3) - math.pi / 6
    edge = r * math.cos(math.pi / 6) / np.cos(sector)
    hexagon = rad <= edge
    shade = 0.8 + 0.25 * np.clip((edge - rad) / (0.25 * r), 0, 1)
    cv.paint(hexagon, np.asarray(look.body_colour, np.float32) * shade[..., None])
    hole = rad <= r * 0.42
    thread = (rad <= r * 0.5) & ~hole
    cv.paint(thread, np.asarray(look.body_colour, np.float32) * 0.6)
    cv.colour[hole] = 0.0
    cv.alpha[hole] = 0.0


def _draw_tie(cv: Canvas, look: PartLook) -> None:
    half = look.length_mm / 2
    strap = look.width_mm - 2.0
    sign = -1.0 if look.flip else 1.0
    cv.box(-half, half, -strap / 2, strap / 2, look.body_colour, corner=0.3, bevel=0.4)
    rng = np.random.default_rng(look.pins)
    if rng.random() < 0.5:  # a whole tie: the ratchet head at one end; else a cut tail
        hx = sign * (half - 2.6)
        cv.box(hx - 2.6, hx + 2.6, -look.width_mm / 2, look.width_mm / 2, look.body_colour,
               corner=0.6, bevel=0.8)  # fmt: skip
        cv.box(hx - 1.0, hx + 1.0, -strap * 0.35, strap * 0.35,
               tuple(v * 0.45 for v in look.body_colour))  # type: ignore[arg-type]  # fmt: skip
    xx = cv.xs[None, :]
    teeth = (np.mod(xx, 0.8) < 0.25) & (np.abs(cv.ys[:, None]) < strap * 0.3) & (cv.alpha > 0.5)
    cv.colour[teeth] *= 0.85


def _draw_tape(cv: Canvas, look: PartLook) -> None:
    rng = np.random.default_rng(look.pins)
    half_l, half_w = look.length_mm / 2, look.width_mm / 2
    xx, yy = cv.xs[None, :], cv.ys[:, None]
    # torn ends: the length wanders across the width
    ragged = rng.uniform(-0.8, 0.8, size=8)
    t = (yy + half_w) / max(2 * half_w, 1e-6) * 7
    i = np.clip(t.astype(int), 0, 6)
    frac = t - i
    tear = ragged[i] * (1 - frac) + ragged[i + 1] * frac
    inside = (np.abs(yy) <= half_w) & (np.abs(xx) <= half_l - 0.8 + tear)
    opacity = 0.85 if look.variant != 1 else 0.45  # clear tape shows the table through it
    sheen = 1.0 + 0.12 * np.exp(-((((yy / half_w) + 0.3) / 0.25) ** 2))
    cv.paint(inside, np.asarray(look.body_colour, np.float32) * sheen[..., None], opacity)


def _draw_wire(cv: Canvas, look: PartLook) -> None:
    half = look.length_mm / 2
    if look.variant == 9:
        cv.cylinder(-half, half, look.width_mm / 2, LEAD, round_ends=look.width_mm / 2, gloss=0.5)
        return
    strip = min(3.0, look.length_mm * 0.15)
    core = look.width_mm * 0.3
    cv.cylinder(-half, half, core, LEAD, round_ends=core)
    cv.cylinder(-half + strip, half - strip, look.width_mm / 2, look.body_colour, gloss=0.3)


def _draw_coin(cv: Canvas, look: PartLook) -> None:
    r = look.width_mm / 2
    cv.disc(0.0, 0.0, r, look.body_colour, dome=0.1, gloss=0.2)
    xx, yy = cv.xs[None, :], cv.ys[:, None]
    rad = np.hypot(xx, yy)
    rim = (rad > r * 0.86) & (rad <= r * 0.93)
    cv.colour[rim] *= 0.78
    rng = np.random.default_rng(look.pins)
    relief = cv2.resize(rng.random((6, 6)).astype(np.float32), (cv.w, cv.h), cv2.INTER_CUBIC)
    relief = cv2.GaussianBlur(relief, (0, 0), max(cv.w / 40, 0.5))
    inner = rad < r * 0.8
    shade = np.where(inner, 0.97 - 0.2 * np.clip(relief - 0.55, 0, 0.3) / 0.3, 1.0)
    cv.colour *= shade[..., None].astype(np.float32)


SIZES: dict[str, Callable[[np.random.Generator], Size]] = {
    "screw": _screw_size,
    "nut": _nut_size,
    "cable_tie": _tie_size,
    "tape": _tape_size,
    "wire": _wire_size,
    "coin": _coin_size,
}
DRAW: dict[str, Callable[[Canvas, PartLook], None]] = {
    "screw": _draw_screw,
    "nut": _draw_nut,
    "cable_tie": _draw_tie,
    "tape": _draw_tape,
    "wire": _draw_wire,
    "coin": _draw_coin,
}
STRANGER_KINDS: tuple[str, ...] = tuple(SIZES)


def stranger_size(kind: str, rng: np.random.Generator) -> Size:
    """A plausible (length, width, height) in mm of a stranger ``kind``."""
    return SIZES[check_kind(kind)](rng)


def check_kind(kind: str) -> str:
    if kind not in SIZES:
        raise ValueError(f"unknown stranger {kind!r}; expected one of {', '.join(STRANGER_KINDS)}")
    return kind


def stranger_look(
    kind: str,
    rng: np.random.Generator,
    length_mm: float | None = None,
    width_mm: float | None = None,
) -> PartLook:
    """How a stranger ``kind`` looks (its sizes drawn unless given)."""
    length, width, height = stranger_size(kind, rng)
    if length_mm is not None and width_mm is not None:
        scale = width_mm / max(width, 1e-6)
        length, width, height = float(length_mm), float(width_mm), height * scale
    return _look(kind, length, width, height, rng)
