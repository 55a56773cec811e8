"""What the three part types look like from above, drawn in the part's own frame.

A part's frame has its long axis along +x and is measured in millimetres, centred on the middle
of its full extent (body and leads), so the centre of an axis-aligned box around the drawn part
is the part's centre. :func:`draw_canonical` paints a part at a given resolution into a
premultiplied BGR float image and an alpha mask; the renderer warps that into the scene.

- stabilivolt: a Zener diode: a small orange glass (or black epoxy) body with a cathode band,
  two axial leads.
- drcode: a drum-core radial coil lying on its side: two dark ferrite flanges with copper
  winding between and two parallel leads leaving one flange along the axis.
- inductance: a colour-ring axial inductor: a green or blue body with bulged ends, colour
  bands, two axial leads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STABILIVOLT, DRCODE, INDUCTANCE = 0, 1, 2

# total length including leads (mm) and body width (mm) per category: ranges to sample from
LENGTH_RANGE_MM = {STABILIVOLT: (7.5, 11.0), DRCODE: (9.5, 14.0), INDUCTANCE: (11.5, 17.0)}
WIDTH_RANGE_MM = {STABILIVOLT: (1.8, 2.4), DRCODE: (4.8, 6.5), INDUCTANCE: (2.6, 3.6)}

Colour = tuple[float, float, float]  # BGR 0..255

_LEAD = (178.0, 180.0, 186.0)
_BAND_CODES: tuple[Colour, ...] = (
    (20.0, 20.0, 20.0),  # black
    (30.0, 60.0, 120.0),  # brown
    (40.0, 40.0, 200.0),  # red
    (30.0, 130.0, 240.0),  # orange
    (40.0, 220.0, 235.0),  # yellow
    (60.0, 170.0, 40.0),  # green
    (200.0, 90.0, 30.0),  # blue
    (170.0, 60.0, 140.0),  # violet
    (130.0, 130.0, 130.0),  # grey
    (235.0, 235.0, 235.0),  # white
    (60.0, 170.0, 210.0),  # gold
    (200.0, 200.0, 205.0),  # silver
)


@dataclass(frozen=True)
class PartLook:
    """Everything needed to draw one part, in millimetres. ``width_mm`` is the widest extent
    across the axis; ``height_mm`` how far the part stands above the table."""

    category: int
    length_mm: float
    width_mm: float
    body_length_mm: float
    lead_width_mm: float
    body_colour: Colour
    band_colours: tuple[Colour, ...]
    variant: int = 0  # stabilivolt: 0 glass, 1 black; inductance: 0 green, 1 blue
    lead_pitch_mm: float = 0.0  # drcode: distance between its two parallel leads
    flip: bool = False  # band / flange end at -x instead of +x

    @property
    def height_mm(self) -> float:
        return self.width_mm


def random_look(
    category: int,
    rng: np.random.Generator,
    length_mm: float | None = None,
    width_mm: float | None = None,
) -> PartLook:
    """A plausible look for ``category`` (sizes drawn from the category's range unless given)."""
    if category not in LENGTH_RANGE_MM:
        raise ValueError(f"unknown part category {category!r}; expected 0, 1 or 2")
    lo, hi = LENGTH_RANGE_MM[category]
    length = float(length_mm if length_mm is not None else rng.uniform(lo, hi))
    wlo, whi = WIDTH_RANGE_MM[category]
    width = float(width_mm if width_mm is not None else rng.uniform(wlo, whi))
    flip = bool(rng.random() < 0.5)
    jitter = rng.uniform(-12, 12, size=3)

    def tint(c: Colour) -> Colour:
        return tuple(float(np.clip(v + j, 0, 255)) for v, j in zip(c, jitter, strict=True))  # type: ignore[return-value]

    if category == STABILIVOLT:
        variant = int(rng.random() < 0.35)
        body = (35.0, 34.0, 38.0) if variant else (70.0, 120.0, 215.0)
        band = (200.0, 200.0, 205.0) if variant else (25.0, 25.0, 30.0)
        return PartLook(
            category,
            length,
            width,
            body_length_mm=min(length * 0.5, rng.uniform(3.4, 4.6)),
            lead_width_mm=0.5,
            body_colour=tint(body),
            band_colours=(band,),
            variant=variant,
            flip=flip,
        )
    if category == DRCODE:
        body_len = min(length * 0.62, max(width * 1.05, rng.uniform(5.0, 7.5)))
        winding = (40.0, 105.0, 185.0)
        return PartLook(
            category,
            length,
            width,
            body_length_mm=body_len,
            lead_width_mm=0.6,
            body_colour=tint(winding),
            band_colours=((48.0, 46.0, 50.0),),
            lead_pitch_mm=width * rng.uniform(0.45, 0.6),
            flip=flip,
        )
    variant = int(rng.random() < 0.5)
    body = (175.0, 120.0, 45.0) if variant else (95.0, 165.0, 105.0)
    codes = rng.choice(10, size=3)
    bands = (*(_BAND_CODES[int(c)] for c in codes), _BAND_CODES[10 + int(rng.random() < 0.5)])
    return PartLook(
        category,
        length,
        width,
        body_length_mm=min(length * 0.58, rng.uniform(6.0, 9.0)),
        lead_width_mm=0.6,
        body_colour=tint(body),
        band_colours=bands,
        variant=variant,
        flip=flip,
    )


# --- canonical drawing -------------------------------------------------------------------


class _Canvas:
    """A premultiplied BGR float image and alpha, in part-frame millimetres."""

    def __init__(self, look: PartLook, ppm: float, pad_px: int = 3) -> None:
        self.look = look
        self.ppm = ppm
        self.pad = pad_px
        self.w = math.ceil(look.length_mm * ppm) + 2 * pad_px
        self.h = math.ceil(look.width_mm * ppm) + 2 * pad_px
        self.colour = np.zeros((self.h, self.w, 3), np.float32)
        self.alpha = np.zeros((self.h, self.w), np.float32)
        # pixel centres in part-frame mm
        self.xs = (np.arange(self.w) + 0.5 - self.w / 2.0) / ppm
        self.ys = (np.arange(self.h) + 0.5 - self.h / 2.0) / ppm

    def origin_px(self) -> tuple[float, float]:
        """Where the part-frame origin lies in canvas pixels (pixel-edge coordinates)."""
        return self.w / 2.0, self.h / 2.0

    def cylinder(
        self,
        x0: float,
        x1: float,
        half_w: float,
        colour: Colour,
        *,
        y0: float = 0.0,
        round_ends: float = 0.0,
        opacity: float = 1.0,
        gloss: float = 0.35,
    ) -> np.ndarray:
        """Paint a horizontal cylinder seen from above; returns its mask. ``round_ends`` is the
        radius (mm) of the rounded caps."""
        yy = (self.ys - y0)[:, None]
        xx = self.xs[None, :]
        inside = (np.abs(yy) <= half_w) & (xx >= x0) & (xx <= x1)
        if round_ends > 0:
            for cx in (x0 + round_ends, x1 - round_ends):
                outside_cap = (
                    (xx < x0 + round_ends) if cx < (x0 + x1) / 2 else (xx > x1 - round_ends)
                )
                ry = half_w
                cap = ((xx - cx) / round_ends) ** 2 + (yy / ry) ** 2 <= 1.0
                inside &= ~outside_cap | cap
        t = np.clip(np.abs(yy) / max(half_w, 1e-6), 0, 1)
        shade = (
            0.5 + 0.5 * np.sqrt(1 - t * t) + gloss * np.exp(-((((yy / half_w) + 0.35) / 0.2) ** 2))
        )
        col = np.asarray(colour, np.float32)[None, None, :] * shade[..., None]
        col = np.clip(col, 0, 255)
        a = inside.astype(np.float32) * opacity
        self.colour = self.colour * (1 - a[..., None]) + col * a[..., None]
        self.alpha = self.alpha * (1 - a) + a
        return inside

    def band(self, mask: np.ndarray, x0: float, x1: float, half_w: float, colour: Colour) -> None:
        """Repaint the part of ``mask`` between x0 and x1 with ``colour`` (same shading)."""
        region = mask & (self.xs[None, :] >= x0) & (self.xs[None, :] <= x1)
        yy = self.ys[:, None]
        t = np.clip(np.abs(yy) / half_w, 0, 1)
        shade = (
            0.5 + 0.5 * np.sqrt(1 - t * t) + 0.3 * np.exp(-((((yy / half_w) + 0.35) / 0.2) ** 2))
        )
        col = np.clip(np.asarray(colour, np.float32) * shade[..., None], 0, 255)
        col = np.broadcast_to(col, (*region.shape, 3))
        self.colour[region] = col[region] * self.alpha[region][:, None]


def draw_canonical(
    look: PartLook, ppm: float
) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Draw ``look`` with its axis along +x at ``ppm`` pixels per mm.

    Returns premultiplied BGR (H, W, 3) float32, alpha (H, W) float32 in [0, 1], and the canvas
    pixel (pixel-edge coordinates) where the part-frame origin lies.
    """
    cv = _Canvas(look, ppm)
    half_len = look.length_mm / 2.0
    s = -1.0 if look.flip else 1.0
    lead_r = look.lead_width_mm / 2.0
    body_half = look.width_mm / 2.0
    if look.category == DRCODE:
        # body at one end, the two parallel leads leave the other flange along the axis
        b0, b1 = (-half_len, -half_len + look.body_length_mm)
        if look.flip:
            b0, b1 = half_len - look.body_length_mm, half_len
        l0, l1 = (b1 - 0.3, half_len) if not look.flip else (-half_len, b0 + 0.3)
        for y0 in (-look.lead_pitch_mm / 2, look.lead_pitch_mm / 2):
            cv.cylinder(l0, l1, lead_r, _LEAD, y0=y0, round_ends=lead_r)
        flange = max(0.7, look.body_length_mm * 0.16)
        winding_half = body_half * 0.78
        wmask = cv.cylinder(b0 + flange * 0.8, b1 - flange * 0.8, winding_half, look.body_colour)
        # the turns of wire: thin darker lines across the axis
        pitch = max(0.22, 1.6 / ppm)
        xs = cv.xs[None, :]
        turns = (np.mod((xs - b0) / pitch, 1.0) < 0.3) & wmask
        cv.colour[turns] *= 0.72
        ferrite = look.band_colours[0]
        cv.cylinder(b0, b0 + flange, body_half, ferrite, round_ends=0.25, gloss=0.2)
        cv.cylinder(b1 - flange, b1, body_half, ferrite, round_ends=0.25, gloss=0.2)
        return cv.colour, cv.alpha, cv.origin_px()

    body_half_len = look.body_length_mm / 2.0
    cv.cylinder(-half_len, half_len, lead_r, _LEAD, round_ends=lead_r)
    if look.category == STABILIVOLT:
        if look.variant == 0:
            # glass: the leads' slugs show through, a dark die in the middle
            mask = cv.cylinder(
                -body_half_len,
                body_half_len,
                body_half,
                look.body_colour,
                round_ends=body_half * 0.9,
                opacity=0.88,
                gloss=0.6,
            )
            cv.cylinder(-0.35, 0.35, body_half * 0.45, (40.0, 50.0, 70.0), opacity=0.7)
        else:
            mask = cv.cylinder(
                -body_half_len,
                body_half_len,
                body_half,
                look.body_colour,
                round_ends=body_half * 0.5,
                gloss=0.25,
            )
        bw = look.body_length_mm * 0.18
        x_end = s * body_half_len
        lo, hi = sorted((x_end - s * (bw * 0.6), x_end - s * (bw * 1.6)))
        cv.band(mask, lo, hi, body_half, look.band_colours[0])
        return cv.colour, cv.alpha, cv.origin_px()

    # inductance: bulged ends, a narrower middle, colour bands
    end_len = look.body_length_mm * 0.22
    mid = cv.cylinder(
        -body_half_len + end_len * 0.5,
        body_half_len - end_len * 0.5,
        body_half * 0.86,
        look.body_colour,
        gloss=0.35,
    )
    for e0 in (-body_half_len, body_half_len - end_len):
        cv.cylinder(e0, e0 + end_len, body_half, look.body_colour, round_ends=end_len * 0.5)
    span = look.body_length_mm - 2 * end_len
    width = span * 0.12
    positions = (0.12, 0.32, 0.52, 0.85)
    for pos, colour in zip(positions, look.band_colours, strict=False):
        c = s * (-span / 2 + pos * span)
        cv.band(mid, c - width / 2, c + width / 2, body_half * 0.86, colour)
    return cv.colour, cv.alpha, cv.origin_px()
