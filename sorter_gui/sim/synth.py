"""Synthetic labelled images of loose components for the dataset generator.

``synth_sample(seed, width, height, **options)`` draws a random table (background, lighting,
parts at any angle, or with ``angles="paper"`` in the four direction classes with a few degrees
of jitter, some touching or partly overlapping) with the same renderer the simulated camera
uses, and returns the image with exact labels. A label's box is the axis-aligned extent of the
part's visible drawn pixels (body and leads, not its shadow, not what a part lying on top of it
hides) in COCO pixel-edge coordinates, clipped to the image; ``boxes="full"`` keeps the whole
part's box instead. Overlaps are capped (``max_overlap``) so every part stays mostly visible.

``catalogue`` names the parts the labels index (any of ``sim.looks.renderable_parts()``; the
paper's three by default), ``categories`` which of them to draw (all by default);
``distractors`` are other renderable parts drawn as unlabelled clutter among them
(``distractor_count`` per image).

``table="hostile"`` draws from the hostile table's generator (:mod:`sorter_gui.sim.hostile`):
strangers (screws, nuts, cable ties, tape, wire offcuts, coins; ``strangers`` per image) as
unlabelled clutter, more parts touching and in heaps, the printed sheet among the surfaces, a
colour cast and specular glints. It is off by default (``"apart"``), so the shipped model's
recipe draws the same images as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from sorter_gui.domain.catalogue import CatalogueError, describe
from sorter_gui.sim.geometry import CameraMount
from sorter_gui.sim.hostile import TABLE_BACKGROUNDS
from sorter_gui.sim.hostile_light import make_table_background
from sorter_gui.sim.looks import (
    WIDTH_RANGE_MM,
    PartLook,
    check_renderable,
    random_look,
    size_range_mm,
)
from sorter_gui.sim.render import (
    BACKGROUNDS,
    Lighting,
    Shadow,
    Sprite,
    add_noise,
    apply_lighting,
    composite,
    image_axis_matrix,
    make_background,
    make_sprite,
    part_affine,
    visible_masks,
)
from sorter_gui.sim.scene import check_angle_mode, draw_image_angle
from sorter_gui.sim.stranger_looks import STRANGER_KINDS, stranger_look
from sorter_gui.vision.detection import CATEGORIES, direction_of_angle


@dataclass(frozen=True)
class PartAnnotation:
    """One labelled part: ``category`` indexes the sample's catalogue (CATEGORIES by default),
    ``bbox_xywh`` in pixels (COCO),
    ``direction`` 0..3 and ``angle_deg`` the long axis's image angle in [0, 180), CCW on screen."""

    category: int
    bbox_xywh: tuple[float, float, float, float]
    direction: int
    angle_deg: float


@dataclass(frozen=True)
class SynthOptions:
    """Knobs of :func:`synth_sample` (all have defaults; pass them as keyword options)."""

    parts: int | tuple[int, int] = (4, 14)
    background: str | None = None  # one of BACKGROUNDS; None picks at random
    px_per_mm: float | tuple[float, float] | None = None  # None: 5.5..7.2 at 1280 px wide
    angles: str = "any"  # "any": uniform over [0, 180); "paper": the four classes + jitter
    angle_jitter_deg: float = 4.0
    max_overlap: float = 0.2  # largest fraction of a part another may cover
    boxes: str = "visible"  # "visible": box of the pixels not hidden by a part on top; "full"
    touching: float = 0.3  # probability that a part is put right next to an earlier one
    shadows: bool = True
    lighting: bool = True
    blur: float = 1.0  # largest Gaussian blur sigma (px); 0 = sharp
    noise: float = 5.0  # largest sensor noise sigma (grey levels); 0 = none
    distortion: float = 0.0  # radial k1 of the lens (0 = ideal)
    categories: tuple[int, ...] | None = None  # indices into the catalogue; None: every part
    catalogue: tuple[str, ...] | None = None  # part names the labels index; None: CATEGORIES
    distractors: tuple[str, ...] = ()  # renderable parts drawn unlabelled (clutter)
    distractor_count: int | tuple[int, int] = (0, 3)
    table: str = "apart"  # "hostile": strangers, heaps, printed sheets, colour cast, glints
    strangers: int | tuple[int, int] = (1, 4)  # with table="hostile": strangers per image

    @property
    def names(self) -> tuple[str, ...]:
        return CATEGORIES if self.catalogue is None else tuple(self.catalogue)

    @property
    def drawn(self) -> tuple[int, ...]:
        return tuple(range(len(self.names))) if self.categories is None else self.categories


def check_options(raw: dict[str, Any]) -> SynthOptions:
    """The options of :func:`synth_sample`, checked (``TypeError``/``ValueError`` name the bad
    one)."""
    known = SynthOptions.__dataclass_fields__
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise TypeError(
            f"synth_sample: unknown option(s) {', '.join(unknown)}; expected {', '.join(known)}"
        )
    opts = SynthOptions(**raw)
    surfaces = TABLE_BACKGROUNDS if opts.table == "hostile" else BACKGROUNDS
    if opts.background is not None and opts.background not in surfaces:
        raise ValueError(
            f"synth_sample: background {opts.background!r}; expected one of {surfaces}"
        )
    names = check_renderable(opts.names, "synth_sample: catalogue")
    k = len(names)
    bad = [c for c in opts.drawn if c not in range(k)]
    if bad or not opts.drawn:
        raise ValueError(
            f"synth_sample: categories must be indices 0..{k - 1} of the catalogue "
            f"{describe(names)}, got {opts.categories}"
        )
    if opts.distractors:
        clutter = check_renderable(opts.distractors, "synth_sample: distractors")
        labelled = [n for n in clutter if n in names]
        if labelled:
            raise CatalogueError(
                f"synth_sample: distractors {', '.join(labelled)} are parts of the catalogue "
                f"{describe(names)}; an unlabelled one would be a wrong label"
            )
    check_angle_mode(opts.angles, "synth_sample")
    if opts.table not in ("apart", "hostile"):
        raise ValueError(f"synth_sample: table must be 'apart' or 'hostile', got {opts.table!r}")
    if opts.boxes not in ("visible", "full"):
        raise ValueError(f"synth_sample: boxes must be 'visible' or 'full', got {opts.boxes!r}")
    if not 0 <= opts.max_overlap < 1:
        raise ValueError(f"synth_sample: max_overlap must be in [0, 1), got {opts.max_overlap}")
    return opts


def _rect_polygon(cx: float, cy: float, angle_deg: float, length: float, width: float):
    a = math.radians(angle_deg)
    ax = np.array([math.cos(a), -math.sin(a)])
    ay = np.array([math.sin(a), math.cos(a)])
    c = np.array([cx, cy])
    hl, hw = length / 2, width / 2
    return np.array(
        [c + sx * hl * ax + sy * hw * ay for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    )


def _overlap_fraction(occupied: np.ndarray, poly: np.ndarray) -> tuple[float, tuple, np.ndarray]:
    """Fraction of ``poly`` already covered, and its mask within its bounding rectangle."""
    h, w = occupied.shape
    x0, y0 = max(int(poly[:, 0].min()) - 1, 0), max(int(poly[:, 1].min()) - 1, 0)
    x1, y1 = min(int(poly[:, 0].max()) + 2, w), min(int(poly[:, 1].max()) + 2, h)
    window = (slice(y0, y1), slice(x0, x1))
    mask = np.zeros((max(y1 - y0, 0), max(x1 - x0, 0)), np.uint8)
    if mask.size:
        local = np.round((poly - [x0, y0]) * 4).astype(np.int32)
        cv2.fillConvexPoly(mask, local, 1, cv2.LINE_8, shift=2)
    area = int(mask.sum())
    if area == 0:
        return 1.0, window, mask
    return float((mask & occupied[window]).sum()) / area, window, mask


def _hostile_light(
    image: np.ndarray,
    sprites: list[tuple[Sprite, int, float, float, float]],
    rng: np.random.Generator,
) -> np.ndarray:
    """A colour cast (the light's colour temperature) and glints on a few parts' ends."""
    for sprite, *_rest in sprites:
        if rng.random() < 0.25:
            ys, xs = np.nonzero(sprite.mask())
            if len(xs):
                i = int(rng.integers(len(xs)))
                centre = (int(sprite.x0 + xs[i]), int(sprite.y0 + ys[i]))
                cv2.circle(image, centre, int(rng.integers(1, 3)), (255, 255, 255), -1, cv2.LINE_AA)
    warm = float(rng.uniform(-0.12, 0.12))
    gains = np.diag([1.0 + warm, 1.0, 1.0 - warm]).astype(np.float32)
    return cv2.transform(image, gains)


def synth_sample(
    seed: int, width: int = 1280, height: int = 1024, **options: Any
) -> tuple[np.ndarray, list[PartAnnotation]]:
    """A synthetic (H, W, 3) BGR uint8 image and its labels; the same seed gives the same pair.

    Options are the fields of :class:`SynthOptions`.
    """
    if int(width) < 64 or int(height) < 64:
        raise ValueError(f"synth_sample: image must be at least 64x64, got {width}x{height}")
    opts = check_options(options)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
    w, h = int(width), int(height)
    res = w / 1280.0
    if opts.px_per_mm is None:
        scale = float(rng.uniform(5.5, 7.2)) * res
    elif isinstance(opts.px_per_mm, tuple):
        scale = float(rng.uniform(*opts.px_per_mm))
    else:
        scale = float(opts.px_per_mm)
    n = (
        opts.parts
        if isinstance(opts.parts, int)
        else int(rng.integers(opts.parts[0], opts.parts[1] + 1))
    )
    hostile = opts.table == "hostile"
    surfaces = TABLE_BACKGROUNDS if hostile else BACKGROUNDS
    kind = opts.background or surfaces[int(rng.integers(len(surfaces)))]
    lighting = Lighting.random(rng) if opts.lighting else Lighting((0.0, 0.0), 0.0, 1.0)
    light = lighting.field(w, h) if opts.lighting else None
    if kind == "printed":
        image = make_table_background(kind, w, h, rng, px_per_mm=scale)
        if light is not None:
            image = apply_lighting(image, lighting)
    else:
        image = make_background(kind, w, h, rng, px_per_mm=scale, light=light)
    light_dir = rng.uniform(0, 2 * math.pi)
    shadow = None
    if opts.shadows:
        d = scale * rng.uniform(0.25, 0.6)
        shadow = Shadow(
            d * math.cos(light_dir),
            d * math.sin(light_dir),
            float(rng.uniform(0.25, 0.5)),
            float(scale * rng.uniform(0.2, 0.45)),
        )

    occupied = np.zeros((h, w), np.uint8)
    placed: list[tuple[float, float, float, PartLook]] = []
    # (sprite, category or -1 for clutter, angle, cx, cy)
    sprites: list[tuple[Sprite, int, float, float, float]] = []
    names, drawn = opts.names, opts.drawn
    slots: list[str | None] = [None] * n  # None: a labelled part, else a distractor's look
    if opts.distractors:
        count = opts.distractor_count
        extra = count if isinstance(count, int) else int(rng.integers(count[0], count[1] + 1))
        slots += [opts.distractors[int(rng.integers(len(opts.distractors)))] for _ in range(extra)]
        slots = [slots[int(i)] for i in rng.permutation(len(slots))]
    if hostile:
        count = opts.strangers
        extra = count if isinstance(count, int) else int(rng.integers(count[0], count[1] + 1))
        slots += [STRANGER_KINDS[int(rng.integers(len(STRANGER_KINDS)))] for _ in range(extra)]
        slots = [slots[int(i)] for i in rng.permutation(len(slots))]
    touching = max(opts.touching, 0.5) if hostile else opts.touching
    max_overlap = max(opts.max_overlap, 0.35) if hostile else opts.max_overlap
    for clutter in slots:
        if clutter is None:
            category = int(drawn[int(rng.integers(len(drawn)))])
            kind: int | str = category if opts.catalogue is None else names[category]
        else:
            category, kind = -1, clutter
        angle = draw_image_angle(rng, opts.angles, opts.angle_jitter_deg) % 180.0
        look = stranger_look(kind, rng) if kind in STRANGER_KINDS else random_look(kind, rng)
        length_px, width_px = look.length_mm * scale, look.width_mm * scale
        margin = length_px / 2 + 2
        if w <= 2 * margin or h <= 2 * margin:
            continue
        for _attempt in range(25):
            if placed and rng.random() < touching:
                pcx, pcy, pang, plook = placed[int(rng.integers(len(placed)))]
                gap = (plook.width_mm + look.width_mm) / 2 * scale * rng.uniform(0.95, 1.15)
                a = math.radians(pang + 90.0)
                side = 1 if rng.random() < 0.5 else -1
                along = rng.uniform(-0.3, 0.3) * plook.length_mm * scale
                cx = pcx + side * gap * math.cos(a) + along * math.cos(math.radians(pang))
                cy = pcy - side * gap * math.sin(a) - along * math.sin(math.radians(pang))
            else:
                cx = float(rng.uniform(margin, w - margin))
                cy = float(rng.uniform(margin, h - margin))
            if not (margin <= cx <= w - margin and margin <= cy <= h - margin):
                continue
            poly = _rect_polygon(cx, cy, angle, length_px, width_px)
            frac, window, mask = _overlap_fraction(occupied, poly)
            if frac <= max_overlap:
                occupied[window] |= mask
                placed.append((cx, cy, angle, look))
                break
        else:
            continue
        affine = part_affine((cx, cy), image_axis_matrix(angle, scale))
        sprite = make_sprite(look, affine, shadow)
        composite(image, sprite, lighting.at(cx, cy, w, h))
        sprites.append((sprite, category, angle, cx, cy))

    if hostile:
        image = _hostile_light(image, sprites, rng)
    if opts.blur > 0:
        sigma = float(rng.uniform(0, opts.blur))
        if sigma > 0.15:
            image = cv2.GaussianBlur(image, (0, 0), sigma)
    if opts.noise > 0:
        image = add_noise(image, float(rng.uniform(0.3, 1.0)) * opts.noise, rng)
    geometry = None
    if opts.distortion:
        geometry = CameraMount(k1=float(opts.distortion)).geometry(w, h)
        image = geometry.apply_distortion(image)

    labels: list[PartAnnotation] = []
    pasted = [entry[0] for entry in sprites]
    masks = visible_masks(pasted) if opts.boxes == "visible" else [s.mask() for s in pasted]
    for (sprite, category, angle, _cx, _cy), mask in zip(sprites, masks, strict=True):
        if category < 0:
            continue  # clutter: drawn, hides what lies under it, never labelled
        if geometry is None:
            box = sprite.bbox_xyxy(mask=mask)
        else:
            pts = geometry.distort(sprite.outline_points(mask=mask))
            box = (
                (
                    float(pts[:, 0].min() - 0.5),
                    float(pts[:, 1].min() - 0.5),
                    float(pts[:, 0].max() + 0.5),
                    float(pts[:, 1].max() + 0.5),
                )
                if len(pts)
                else None
            )
        if box is None:
            continue
        x0, y0 = max(box[0], 0.0), max(box[1], 0.0)
        x1, y1 = min(box[2], float(w)), min(box[3], float(h))
        if x1 - x0 < 2 or y1 - y0 < 2:
            continue
        labels.append(
            PartAnnotation(category, (x0, y0, x1 - x0, y1 - y0), direction_of_angle(angle), angle)
        )
    return image, labels


def part_size_ranges_px(
    width: int = 1280, names: tuple[str, ...] = CATEGORIES
) -> dict[str, tuple[float, float]]:
    """Length range (px) of each part at the default scale range, for documentation/tests."""
    res = width / 1280.0
    out = {}
    for name in names:
        lo, hi = size_range_mm(name)[0]
        out[name] = (lo * 5.5 * res, hi * 7.2 * res)
    return out


__all__ = [
    "WIDTH_RANGE_MM",
    "PartAnnotation",
    "SynthOptions",
    "check_options",
    "part_size_ranges_px",
    "synth_sample",
]
