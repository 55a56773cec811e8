"""Drawing the hostile table's surface and light (:class:`sorter_gui.sim.hostile.TableLook`).

:func:`make_table_background` adds a printed sheet (a datasheet or a packing list left on the
table: lines of text, a ruled table, a logo) to the renderer's surfaces. :class:`FrameEffects`
changes each live frame as a real cell's light does: brightness and colour temperature drifting
over the job (its clock is the world's grasp count, so a job sees it drift whatever its speed),
the arm's soft shadow moving with the arm, exposure flicker per frame, specular glints on
metal that come and go as the light moves, and the bumped camera's image shift.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

from sorter_gui.sim.geometry import CameraGeometry
from sorter_gui.sim.render import make_background

if TYPE_CHECKING:
    from sorter_gui.domain.arm import Pose
    from sorter_gui.sim.hostile import TableLook
    from sorter_gui.sim.world import WorldSnapshot

_LIGHT_DIR_MM = np.array([28.0, 22.0])  # where the arm's shadow falls from the tool


def make_printed_sheet(
    width: int, height: int, rng: np.random.Generator, px_per_mm: float = 6.9
) -> np.ndarray:
    """A white printed sheet: paragraphs of dark text, a ruled table and a coloured logo."""
    img = make_background("paper", width, height, rng, px_per_mm=px_per_mm)
    k = px_per_mm
    line_h = max(3, round(3.4 * k))
    x_margin = round(rng.uniform(8, 20) * k)
    ink = (int(rng.integers(10, 50)),) * 3
    y = round(rng.uniform(6, 14) * k)
    while y < height - line_h:
        if rng.random() < 0.12:  # a ruled table
            rows, cols = int(rng.integers(3, 7)), int(rng.integers(3, 6))
            x1 = width - x_margin
            for r in range(rows + 1):
                yy = y + r * line_h
                cv2.line(img, (x_margin, yy), (x1, yy), ink, max(1, round(0.2 * k)))
            for c in range(cols + 1):
                xx = x_margin + (x1 - x_margin) * c // cols
                cv2.line(img, (xx, y), (xx, y + rows * line_h), ink, max(1, round(0.2 * k)))
            y += rows * line_h + line_h
            continue
        x = x_margin
        end = width - x_margin - int(rng.integers(0, width // 3))
        while x < end:  # words: short dark strokes of letter height
            word = int(rng.uniform(3, 12) * k * 0.9)
            cv2.rectangle(img, (x, y), (min(x + word, end), y + round(line_h * 0.28)), ink, -1)
            x += word + round(1.5 * k)
        y += line_h
    colour = tuple(int(v) for v in rng.integers(30, 220, 3))
    cx, cy = int(rng.integers(0, width)), int(rng.integers(0, height))
    cv2.circle(img, (cx, cy), round(rng.uniform(8, 18) * k), colour, -1, cv2.LINE_AA)
    return cv2.GaussianBlur(img, (0, 0), 0.6)


def make_table_background(
    kind: str, width: int, height: int, rng: np.random.Generator, px_per_mm: float = 6.9
) -> np.ndarray:
    """A table surface: one of the renderer's (``render.BACKGROUNDS``) or ``printed``."""
    if kind == "printed":
        return make_printed_sheet(width, height, rng, px_per_mm)
    return make_background(kind, width, height, rng, px_per_mm=px_per_mm)


class FrameEffects:
    """What the hostile table's light and camera do to each live frame."""

    def __init__(self, look: TableLook, geometry: CameraGeometry, seed: int = 0) -> None:
        self.look = look
        self.geometry = geometry
        self.seed = int(seed)
        self._shadow: tuple[tuple[float, float, float], tuple[int, int, np.ndarray]] | None = None

    def gains(self, clock: int, frame_index: int) -> tuple[float, float, float]:
        """(B, G, R) gains of the whole frame at the world's ``clock`` (grasps so far)."""
        look = self.look
        phase = 2 * math.pi * clock / max(look.drift_picks, 1e-6)
        level = 1.0 + look.light_drift * math.sin(phase)
        warm = look.colour_drift * math.sin(0.7 * phase)
        if look.flicker > 0:
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, int(frame_index), 7]))
            level *= 1.0 + look.flicker * float(np.clip(rng.standard_normal(), -3, 3))
        return level * (1.0 + warm), level, level * (1.0 - warm)

    def apply(self, image: np.ndarray, snap: WorldSnapshot, frame_index: int) -> np.ndarray:
        """The frame as the camera sees it under this light (``image`` may be changed)."""
        look = self.look
        if look.arm_shadow > 0:
            self._arm_shadow(image, snap.tool)
        if look.glints > 0:
            self._glints(image, snap, frame_index)
        b, g, r = self.gains(snap.clock, frame_index)
        if (b, g, r) != (1.0, 1.0, 1.0):
            image = cv2.transform(image, np.diag([b, g, r]).astype(np.float32))
        dx, dy = snap.shift_px
        if dx or dy:
            shift = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
            h, w = image.shape[:2]
            image = cv2.warpAffine(image, shift, (w, h), borderMode=cv2.BORDER_REPLICATE)
        return image

    # --- the arm's shadow -------------------------------------------------------------
    def _arm_shadow(self, image: np.ndarray, tool: Pose) -> None:
        key = (round(tool.x, 1), round(tool.y, 1), round(tool.z, 0))
        if self._shadow is None or self._shadow[0] != key:
            self._shadow = (key, self._shadow_patch(tool, image.shape[1], image.shape[0]))
        x0, y0, gain = self._shadow[1]
        if gain.size == 0:
            return
        gh, gw = gain.shape
        roi = image[y0 : y0 + gh, x0 : x0 + gw]
        roi[:] = cv2.multiply(roi, cv2.merge([gain, gain, gain]), dtype=cv2.CV_8U)

    def _shadow_patch(self, tool: Pose, w: int, h: int) -> tuple[int, int, np.ndarray]:
        tip = np.array([tool.x, tool.y])
        base = -tip / max(float(np.linalg.norm(tip)), 1e-6)
        side = np.array([-base[1], base[0]])
        lift = max(0.0, tool.z + 60.0) / 60.0  # higher arm, longer and softer shadow
        tip = tip + _LIGHT_DIR_MM * (0.6 + lift)
        link = np.array(
            [tip + side * 14, tip + base * 160 + side * 14, tip + base * 160 - side * 14,
             tip - side * 14]
        )  # fmt: skip
        px = self.geometry.table_to_ideal_pixel(link)
        blur = 6.0 * self.geometry.scale_px_per_mm * (0.6 + lift)
        pad = math.ceil(3 * blur)
        x0 = max(math.floor(px[:, 0].min()) - pad, 0)
        y0 = max(math.floor(px[:, 1].min()) - pad, 0)
        x1 = min(math.ceil(px[:, 0].max()) + pad, w)
        y1 = min(math.ceil(px[:, 1].max()) + pad, h)
        if x1 <= x0 or y1 <= y0:
            return 0, 0, np.zeros((0, 0), np.float32)
        # soft: drawn and blurred at 1/8 of the resolution, then scaled up
        f = 8
        small = np.zeros(((y1 - y0) // f + 1, (x1 - x0) // f + 1), np.float32)
        pts = np.round((px - [x0, y0]) / f * 16).astype(np.int32)
        cv2.fillConvexPoly(small, pts, 1.0, cv2.LINE_AA, 4)
        small = cv2.GaussianBlur(small, (0, 0), blur / f)
        mask = cv2.resize(small, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
        return x0, y0, (1.0 - self.look.arm_shadow * mask).astype(np.float32)

    # --- glints -----------------------------------------------------------------------
    def _glints(self, image: np.ndarray, snap: WorldSnapshot, frame_index: int) -> None:
        """Small saturated highlights on some metal ends (leads, screws, coins), each lit
        while the drifting light is at its angle."""
        phase = 2 * math.pi * snap.clock / max(self.look.drift_picks, 1e-6)
        k = self.geometry.scale_px_per_mm
        h, w = image.shape[:2]
        for part in snap.parts:
            facing = math.cos(phase + (part.style_seed % 628) / 100.0)
            if facing < 0.55:
                continue
            a = math.radians(part.angle_deg)
            end = 0.42 * part.length_mm * (1 if part.style_seed % 2 else -1)
            xy = np.array([part.x_mm + end * math.cos(a), part.y_mm + end * math.sin(a)])
            u, v = self.geometry.table_to_ideal_pixel(xy)[0]
            if not (2 <= u < w - 2 and 2 <= v < h - 2):
                continue
            strength = self.look.glints * (facing - 0.55) / 0.45
            r = max(1, round(0.35 * k))
            x0, y0 = max(int(u) - 3 * r, 0), max(int(v) - 3 * r, 0)
            roi = image[y0 : int(v) + 3 * r + 1, x0 : int(u) + 3 * r + 1]
            over = roi.copy()
            cv2.circle(over, (int(u) - x0, int(v) - y0), 2 * r, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.addWeighted(over, 0.5 * strength, roi, 1 - 0.5 * strength, 0.0, dst=roi)
            cv2.circle(roi, (int(u) - x0, int(v) - y0), r, (255, 255, 255), -1, cv2.LINE_AA)
