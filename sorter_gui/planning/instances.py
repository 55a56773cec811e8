"""Generated instances on a DOBOT Magician-sized table (base frame, mm).

Parts lie in a band in front of the arm (x 170..290, y -120..120, all inside the reach annulus
135..320 mm). Three layouts of where they go:

- ``bins``: each part to the bin of its category (three bins, left, right and back-left);
- ``slots``: each part to its own slot of a tray beside the table (slot given, not chosen);
- ``scatter``: drop places spread over the same band as the picks (rearranging parts).
"""

from __future__ import annotations

import math

import numpy as np

from sorter_gui.planning.problem import PlanItem, PlanProblem

LAYOUTS = ("bins", "slots", "scatter")
HOME = (230.0, 0.0)
PICK_X = (170.0, 290.0)
PICK_Y = (-120.0, 120.0)
BINS = {
    "stabilivolt": (20.0, 250.0),
    "drcode": (20.0, -250.0),
    "inductance": (-110.0, 220.0),
}
TRAY_X = (-80.0, 80.0)
TRAY_Y = (195.0, 290.0)


def _tray_slots(count: int) -> np.ndarray:
    width, height = TRAY_X[1] - TRAY_X[0], TRAY_Y[1] - TRAY_Y[0]
    cols = max(1, math.ceil(math.sqrt(count * width / height)))
    rows = max(1, math.ceil(count / cols))
    xs = TRAY_X[0] + (np.arange(cols) + 0.5) * width / cols
    ys = TRAY_Y[0] + (np.arange(rows) + 0.5) * height / rows
    grid = np.array([(x, y) for y in ys for x in xs])
    return grid[:count]


def generate_instance(n: int, seed: int = 0, layout: str = "bins") -> PlanProblem:
    """``n`` parts at random places; where each goes depends on ``layout``."""
    if layout not in LAYOUTS:
        raise ValueError(f"layout: expected one of {', '.join(LAYOUTS)}, got {layout!r}")
    if n < 1:
        raise ValueError(f"n: expected at least 1 item, got {n}")
    rng = np.random.default_rng(seed)
    picks = np.column_stack([rng.uniform(*PICK_X, n), rng.uniform(*PICK_Y, n)])
    if layout == "bins":
        names = list(BINS)
        cats = rng.integers(0, len(names), n)
        drops = np.array([BINS[names[c]] for c in cats])
    elif layout == "slots":
        drops = _tray_slots(n)[rng.permutation(n)]
    else:
        drops = np.column_stack([rng.uniform(*PICK_X, n), rng.uniform(*PICK_Y, n)])
    picks, drops = np.round(picks, 1), np.round(drops, 1)
    items = tuple(
        PlanItem(f"p{k:03d}", (float(px), float(py)), (float(dx), float(dy)))
        for k, ((px, py), (dx, dy)) in enumerate(zip(picks, drops, strict=True))
    )
    return PlanProblem(start=HOME, items=items, end=None)
