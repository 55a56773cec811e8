"""The simulator's strangers (screws, nuts, cable ties, tape, wire, coins) as clutter for
copy-paste synthesis (:mod:`sorter_gui.vision.copy_paste`): rendered cut-outs, never labelled.

The photos give no millimetres, so a stranger is sized against the parts pasted with it: a
typical part's long side (pixels) is taken as :data:`TYPICAL_PART_MM` millimetres, jittered.
Leave out the kinds that look like a part of the catalogue (``screw`` beside bolts, ``nut``
beside nuts): unlabelled, they would teach the detector to miss that part.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sorter_gui.sim.looks import draw_canonical
from sorter_gui.sim.stranger_looks import STRANGER_KINDS, check_kind, stranger_look
from sorter_gui.vision.cutouts import Cutout

TYPICAL_PART_MM = 15.0
SCALE_JITTER = (0.7, 1.4)
SUPERSAMPLE = 2


def clutter_kinds(wanted: Sequence[str] | None, parts: Sequence[str]) -> tuple[str, ...]:
    """The stranger kinds to draw: ``wanted`` (checked), else every kind not named like one of
    ``parts``."""
    if wanted is not None:
        kinds = tuple(check_kind(k) for k in wanted)
    else:
        kinds = tuple(k for k in STRANGER_KINDS if k not in set(parts))
    if not kinds:
        raise ValueError("no stranger kinds left to draw as clutter")
    return kinds


@dataclass(frozen=True)
class StrangerClutter:
    """A :data:`sorter_gui.vision.copy_paste.ClutterSource` drawing ``kinds``."""

    kinds: tuple[str, ...] = STRANGER_KINDS

    def __post_init__(self) -> None:
        for kind in self.kinds:
            check_kind(kind)
        if not self.kinds:
            raise ValueError("StrangerClutter: no kinds")

    def __call__(self, rng: np.random.Generator, typical_px: float) -> Cutout:
        kind = self.kinds[int(rng.integers(len(self.kinds)))]
        look = stranger_look(kind, rng)
        px_per_mm = typical_px / TYPICAL_PART_MM * float(rng.uniform(*SCALE_JITTER))
        colour, alpha, _origin = draw_canonical(look, px_per_mm * SUPERSAMPLE)
        size = (
            max(1, round(alpha.shape[1] / SUPERSAMPLE)),
            max(1, round(alpha.shape[0] / SUPERSAMPLE)),
        )
        colour = cv2.resize(colour, size, interpolation=cv2.INTER_AREA)
        alpha = np.clip(cv2.resize(alpha, size, interpolation=cv2.INTER_AREA), 0.0, 1.0)
        # the canvas is premultiplied; a cut-out holds plain colour
        pixels = np.where(alpha[..., None] > 1e-3, colour / np.maximum(alpha[..., None], 1e-3), 0)
        pixels = np.clip(pixels + 0.5, 0, 255).astype(np.uint8)
        return Cutout(-1, pixels, alpha.astype(np.float32), 0.0, "rendered", f"stranger {kind}")


def stranger_clutter(kinds: Sequence[str] | None, parts: Sequence[str]) -> StrangerClutter:
    """The clutter ``sorter-dataset paste`` draws (installed as the dataset renderer
    ``strangers``): ``kinds``, else every stranger not named like one of ``parts``."""
    return StrangerClutter(clutter_kinds(kinds, parts))
