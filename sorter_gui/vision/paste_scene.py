"""One pasted table: cut-outs turned, scaled and laid on a background, each on top of those
before it, and the labels of what can still be seen.

Placement: a part goes anywhere on the table or, with probability ``touching``, against a part
already down (at about the sum of their radii, so that they touch or overlap a little). A
placement is refused (and tried again elsewhere) when it would leave a labelled part under it
less than ``min_visible`` of its pixels in the image; so no label is ever of a part mostly
hidden. A part the image's edge cuts is labelled, by the extent in view, while
:data:`MIN_IN_IMAGE` of it lies in the image (as a labeller boxes a part at the photo's edge),
and dropped otherwise (its sliver stays unlabelled).

Labels (the project's dataset format, :mod:`sorter_gui.vision.dataset`): ``bbox`` is the
visible extent of the part's mask (alpha > 0.5, not covered by a later paste, inside the
image), as the synthetic renderer writes it. ``angle`` (and the direction it implies) is
written when the cut-out had one (its source label's angle, or its mask's clear long axis),
turned by the paste's rotation and mirrored by its flip; otherwise the label is axis-aligned
with no angle, which the detector's training masks out. Clutter (``category`` -1) is drawn,
hides what it lies on, and is never labelled.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sorter_gui.vision.cutouts import Cutout

#: A part the image's edge cuts keeps its label while this share of it is in the image.
MIN_IN_IMAGE = 0.3
#: Given the generator and a typical part's long side (pixels), one clutter cut-out.
ClutterSource = Callable[[np.random.Generator, float], Cutout]


@dataclass(frozen=True)
class PasteOptions:
    """How a table is laid out. Scales multiply a cut-out's own size (the photos and the
    backgrounds are from the same camera); counts are per image."""

    scale_range: tuple[float, float] = (0.75, 1.33)
    touching: float = 0.4
    min_visible: float = 0.6
    parts_factor: tuple[float, float] = (0.7, 1.4)  # x a source photo's part count
    max_parts: int = 60
    clutter_range: tuple[int, int] = (0, 4)
    flip: bool = True
    shadow: bool = True
    part_gain: tuple[float, float] = (1.0, 1.0)  # per-part brightness (photometric sets it)
    attempts: int = 20

    def __post_init__(self) -> None:
        lo, hi = self.scale_range
        if not 0 < lo <= hi:
            raise ValueError(f"scale_range must be 0 < low <= high (got {self.scale_range})")
        if not 0.0 <= self.touching <= 1.0:
            raise ValueError(f"touching must be in [0, 1] (got {self.touching})")
        if not 0.0 < self.min_visible <= 1.0:
            raise ValueError(f"min_visible must be in (0, 1] (got {self.min_visible})")
        if not 0 <= self.clutter_range[0] <= self.clutter_range[1]:
            raise ValueError(f"clutter_range must be 0 <= low <= high ({self.clutter_range})")


@dataclass(frozen=True)
class Layer:
    """A cut-out as laid: premultiplied colour and coverage over the image rectangle whose
    top-left pixel is (x0, y0); ``angle`` in image terms (None where unknown)."""

    x0: int
    y0: int
    colour: np.ndarray  # (h, w, 3) float32, premultiplied
    alpha: np.ndarray  # (h, w) float32
    category: int
    angle: float | None

    @property
    def mask(self) -> np.ndarray:
        return self.alpha > 0.5

    @property
    def radius(self) -> float:
        return math.sqrt(float(self.mask.sum()) / math.pi)


@dataclass(frozen=True)
class PastedLabel:
    category: int
    bbox: tuple[float, float, float, float]  # x, y, w, h (COCO pixel edges)
    angle: float | None
    visible: float  # share of the part's pixels seen (in the image and not covered)


def turned(
    cutout: Cutout,
    angle_deg: float,
    scale: float,
    centre: tuple[float, float],
    flip: bool = False,
    gain: float = 1.0,
) -> Layer:
    """``cutout`` mirrored left-right (``flip``), turned ``angle_deg`` counter-clockwise on
    screen and scaled about its middle, which lands on ``centre`` (image pixel coordinates,
    pixel centres)."""
    pixels, alpha, axis = cutout.pixels, cutout.alpha, cutout.angle
    if flip:
        pixels, alpha = pixels[:, ::-1], alpha[:, ::-1]
        axis = None if axis is None else (180.0 - axis) % 180.0
    h, w = alpha.shape
    premult = pixels.astype(np.float32) * (alpha[..., None] * gain)
    src = np.dstack([premult, alpha]).astype(np.float32)
    rot = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), float(angle_deg), float(scale))
    middle = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    corners = np.array(
        [[-0.5, -0.5, 1], [w - 0.5, -0.5, 1], [-0.5, h - 0.5, 1], [w - 0.5, h - 0.5, 1]]
    )
    shift = np.asarray(centre, np.float64) - middle  # the middle of the cut-out onto ``centre``
    placed = corners @ rot.T + shift
    x0 = math.floor(placed[:, 0].min()) - 1
    y0 = math.floor(placed[:, 1].min()) - 1
    x1 = math.ceil(placed[:, 0].max()) + 2
    y1 = math.ceil(placed[:, 1].max()) + 2
    warp = rot.copy()
    warp[:, 2] += shift - [x0, y0]
    out = cv2.warpAffine(src, warp, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR)
    a = np.clip(out[..., 3], 0.0, 1.0)
    turned_axis = None if axis is None else (axis + float(angle_deg)) % 180.0
    return Layer(x0, y0, np.ascontiguousarray(out[..., :3]), a, cutout.category, turned_axis)


def _window(layer: Layer, width: int, height: int) -> tuple[slice, slice, slice, slice] | None:
    """(image rows, image cols, layer rows, layer cols) where the layer meets the image."""
    h, w = layer.alpha.shape
    x0, y0 = max(layer.x0, 0), max(layer.y0, 0)
    x1, y1 = min(layer.x0 + w, width), min(layer.y0 + h, height)
    if x1 <= x0 or y1 <= y0:
        return None
    return (
        slice(y0, y1),
        slice(x0, x1),
        slice(y0 - layer.y0, y1 - layer.y0),
        slice(x0 - layer.x0, x1 - layer.x0),
    )


class Table:
    """The layers laid so far, with which one is on top at each pixel."""

    def __init__(self, width: int, height: int, min_visible: float) -> None:
        self.width, self.height = width, height
        self.min_visible = min_visible
        self.top = np.full((height, width), -1, np.int32)
        self.layers: list[Layer] = []
        self.full: list[int] = []  # mask pixels of each layer, in or out of the image
        self.inside: list[int] = []  # of them, in the image
        self.seen: list[int] = []  # of those, on top

    def try_lay(self, layer: Layer) -> bool:
        """Lay ``layer`` on top unless it would hide too much of a labelled part under it."""
        mask = layer.mask
        full = int(mask.sum())
        if full == 0:
            return False
        win = _window(layer, self.width, self.height)
        if win is None:
            return False
        rows, cols, lrows, lcols = win
        local = mask[lrows, lcols]
        under = self.top[rows, cols][local]
        hidden = np.bincount(under[under >= 0], minlength=len(self.layers))
        for index in np.flatnonzero(hidden):
            if self.layers[index].category < 0:
                continue  # clutter may be hidden entirely
            left = self.seen[index] - int(hidden[index])
            if self.unhidden_share(index) >= self.min_visible > left / self.inside[index]:
                return False
        for index in np.flatnonzero(hidden):
            self.seen[index] -= int(hidden[index])
        k = len(self.layers)
        self.top[rows, cols][local] = k  # a view of the window: assigns into ``top``
        self.layers.append(layer)
        self.full.append(full)
        self.inside.append(int(local.sum()))
        self.seen.append(int(local.sum()))
        return True

    def unhidden_share(self, index: int) -> float:
        """The share of a layer's pixels in the image that no later layer covers."""
        return self.seen[index] / max(self.inside[index], 1)

    def labelled(self, index: int) -> bool:
        return (
            self.layers[index].category >= 0
            and self.unhidden_share(index) >= self.min_visible
            and self.inside[index] >= MIN_IN_IMAGE * self.full[index]
        )

    def labels(self) -> list[PastedLabel]:
        """Every part at least ``min_visible`` unhidden and :data:`MIN_IN_IMAGE` in the image:
        its visible extent."""
        found: list[PastedLabel] = []
        for index, layer in enumerate(self.layers):
            if not self.labelled(index):
                continue
            share = self.seen[index] / self.full[index]
            ys, xs = np.nonzero(self.top == index)
            if len(xs) == 0:
                continue
            x0, y0 = float(xs.min()), float(ys.min())
            x1, y1 = float(xs.max() + 1), float(ys.max() + 1)
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            found.append(
                PastedLabel(layer.category, (x0, y0, x1 - x0, y1 - y0), layer.angle, share)
            )
        return found


def _shadow(image: np.ndarray, layer: Layer, offset: tuple[float, float], strength: float) -> None:
    """Darken the table under ``layer``'s soft shadow, cast by ``offset`` pixels (in place)."""
    h, w = layer.alpha.shape
    pad = math.ceil(max(abs(offset[0]), abs(offset[1]))) + 4
    shift = np.array([[1.0, 0.0, offset[0] + pad], [0.0, 1.0, offset[1] + pad]])
    cast = cv2.warpAffine(layer.alpha, shift, (w + 2 * pad, h + 2 * pad))
    cast = cv2.GaussianBlur(cast, (0, 0), 1.0 + 0.5 * max(abs(offset[0]), abs(offset[1])))
    shade = Layer(layer.x0 - pad, layer.y0 - pad, cast, cast, -1, None)
    win = _window(shade, image.shape[1], image.shape[0])
    if win is None:
        return
    rows, cols, lrows, lcols = win
    image[rows, cols] *= (1.0 - strength * shade.alpha[lrows, lcols])[..., None]


def _composite(image: np.ndarray, layer: Layer) -> None:
    win = _window(layer, image.shape[1], image.shape[0])
    if win is None:
        return
    rows, cols, lrows, lcols = win
    a = layer.alpha[lrows, lcols, None]
    image[rows, cols] = image[rows, cols] * (1.0 - a) + layer.colour[lrows, lcols]


def _position(
    rng: np.random.Generator, table: Table, radius: float, touching: float
) -> tuple[float, float]:
    if table.layers and rng.random() < touching:
        other = table.layers[int(rng.integers(len(table.layers)))]
        h, w = other.alpha.shape
        ys, xs = np.nonzero(other.mask)
        cx = other.x0 + (float(xs.mean()) if len(xs) else w / 2)
        cy = other.y0 + (float(ys.mean()) if len(ys) else h / 2)
        heading = float(rng.uniform(0, 2 * math.pi))
        gap = (other.radius + radius) * float(rng.uniform(0.7, 1.05))
        return cx + gap * math.cos(heading), cy + gap * math.sin(heading)
    return float(rng.uniform(0, table.width)), float(rng.uniform(0, table.height))


def paste_table(
    background: np.ndarray,
    parts: Sequence[Cutout],
    count: int,
    rng: np.random.Generator,
    options: PasteOptions = PasteOptions(),
    clutter: ClutterSource | None = None,
) -> tuple[np.ndarray, list[PastedLabel]]:
    """``count`` parts drawn from ``parts`` (and clutter from ``clutter``) laid on
    ``background``: the image (uint8 BGR, the background's size) and its labels."""
    if not parts:
        raise ValueError("paste_table: no cut-outs to paste")
    height, width = background.shape[:2]
    image = background.astype(np.float32)
    table = Table(width, height, options.min_visible)
    n_clutter = 0
    if clutter is not None:
        n_clutter = int(rng.integers(options.clutter_range[0], options.clutter_range[1] + 1))
    typical = float(np.median([p.long_side_px for p in parts]))
    slots = [True] * count + [False] * n_clutter  # True: a labelled part
    slots = [slots[int(i)] for i in rng.permutation(len(slots))]
    light = float(rng.uniform(0, 2 * math.pi))
    reach = float(rng.uniform(0.02, 0.07)) * typical
    offset = (reach * math.cos(light), reach * math.sin(light))
    strength = float(rng.uniform(0.1, 0.35))
    for is_part in slots:
        if is_part:
            cutout = parts[int(rng.integers(len(parts)))]
        else:
            assert clutter is not None
            cutout = clutter(rng, typical)
        scale = float(np.exp(rng.uniform(*np.log(options.scale_range)))) if is_part else 1.0
        angle = float(rng.uniform(0.0, 360.0))
        flip = options.flip and bool(rng.random() < 0.5)
        gain = float(rng.uniform(*options.part_gain))
        radius = math.sqrt(float(cutout.mask.sum()) / math.pi) * scale
        for _attempt in range(options.attempts):
            centre = _position(rng, table, radius, options.touching)
            layer = turned(cutout, angle, scale, centre, flip, gain)
            if table.try_lay(layer):
                if options.shadow:
                    _shadow(image, layer, offset, strength)
                _composite(image, layer)
                break
    return np.clip(image + 0.5, 0, 255).astype(np.uint8), table.labels()
