"""Rendering the shared world as the mounted camera sees it (parts, bins, the arm's tool).

The background (table surface, light, bins in view) is drawn once; part sprites are cached
per part and the composed table layer is kept until a part moves, so a live frame costs one
copy, the tool, the lens remap (when distortion is on) and the sensor noise.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from sorter_gui.domain.arm import GripperState, Pose
from sorter_gui.sim.geometry import CameraGeometry
from sorter_gui.sim.hostile import TableLook
from sorter_gui.sim.hostile_light import FrameEffects, make_table_background
from sorter_gui.sim.marks import MarkPatch, paste_patch, print_fiducials, saddle_patch
from sorter_gui.sim.render import (
    Lighting,
    NoiseBank,
    Shadow,
    Sprite,
    apply_lighting,
    composite,
    make_sprite,
    part_affine,
)
from sorter_gui.sim.scene import SimPart
from sorter_gui.sim.synth import PartAnnotation
from sorter_gui.sim.world import WorldSnapshot
from sorter_gui.vision.detection import direction_of_angle

TOOL_MARKER_RADIUS_MM = 5.5
_SHIFT = 4  # sub-pixel bits for cv2 drawing
_ONE = 1 << _SHIFT


class WorldRenderer:
    """Draws :class:`WorldSnapshot` s through one camera geometry."""

    def __init__(
        self,
        geometry: CameraGeometry,
        *,
        background: str = "mat",
        seed: int = 0,
        noise_sigma: float = 1.5,
        lighting: Lighting | None = None,
        shadows: bool = True,
        bins: dict[str, tuple[float, float, float]] | None = None,
        bin_radius_mm: float = 25.0,
        look: TableLook | None = None,
        fiducials_mm: tuple[tuple[float, float], ...] = (),
        fiducial_radius_mm: float = 3.0,
    ) -> None:
        """``look``: the hostile table's :class:`~sorter_gui.sim.hostile.TableLook` (its surface
        replaces ``background``; its light, glints and bump change every frame);
        ``fiducials_mm``: the marks printed on the table (its surface, under its light)."""
        self.geometry = geometry
        self.look = look
        if look is not None:
            background = look.background
        plain = look is None or look.plain
        self.effects = None if plain else FrameEffects(look, geometry, seed)
        w, h = geometry.width, geometry.height
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xCA3]))
        self.lighting = lighting or Lighting()
        bg = make_table_background(background, w, h, rng, px_per_mm=geometry.scale_px_per_mm)
        print_fiducials(bg, geometry, fiducials_mm, fiducial_radius_mm)
        if bins:
            self._draw_bins(bg, bins, bin_radius_mm)
        self.background = apply_lighting(bg, self.lighting)
        k = geometry.scale_px_per_mm
        self.shadow = Shadow(0.35 * k, 0.45 * k, 0.35, 0.3 * k) if shadows else None
        self.noise = NoiseBank(w, h, noise_sigma, seed=seed)
        self._sprites: dict[str, tuple[SimPart, Sprite]] = {}
        self._layer_key: tuple[SimPart, ...] | None = None
        self._layer: np.ndarray | None = None
        self._marker: tuple[tuple[float, float, float], MarkPatch] | None = None

    # --- parts ------------------------------------------------------------------------
    def part_axis(self, part: SimPart) -> np.ndarray:
        """2x2 map part-frame mm → image px at the part (camera Jacobian · part rotation)."""
        a = math.radians(part.angle_deg)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return self.geometry.local_affine(part.x_mm, part.y_mm) @ rot

    def sprite(self, part: SimPart) -> Sprite:
        cached = self._sprites.get(part.id)
        if cached is not None and cached[0] == part:
            return cached[1]
        centre = self.geometry.table_to_ideal_pixel(part.center)[0]
        sprite = make_sprite(part.look, part_affine(centre, self.part_axis(part)), self.shadow)
        self._sprites[part.id] = (part, sprite)
        return sprite

    def image_angle(self, part: SimPart) -> float:
        d = self.part_axis(part) @ np.array([1.0, 0.0])
        return math.degrees(math.atan2(-d[1], d[0])) % 180.0

    def table_layer(self, parts: tuple[SimPart, ...]) -> np.ndarray:
        if self._layer is None or self._layer_key != parts:
            layer = self.background.copy()
            w, h = self.geometry.width, self.geometry.height
            for part in parts:
                sprite = self.sprite(part)
                u, v = self.geometry.table_to_ideal_pixel(part.center)[0]
                composite(layer, sprite, self.lighting.at(u, v, w, h))
            live = {p.id for p in parts}
            for stale in set(self._sprites) - live:
                del self._sprites[stale]
            self._layer, self._layer_key = layer, parts
        return self._layer

    def annotations(self, parts: tuple[SimPart, ...]) -> list[PartAnnotation]:
        """Ground-truth labels (as synth_sample gives them) for parts in view."""
        w, h = self.geometry.width, self.geometry.height
        out: list[PartAnnotation] = []
        for part in parts:
            if part.kind:
                continue  # a stranger: drawn, never labelled
            sprite = self.sprite(part)
            if self.geometry.mount.has_distortion:
                pts = self.geometry.distort(sprite.outline_points())
                if len(pts) == 0:
                    continue
                box = (
                    pts[:, 0].min() - 0.5,
                    pts[:, 1].min() - 0.5,
                    pts[:, 0].max() + 0.5,
                    pts[:, 1].max() + 0.5,
                )
            else:
                box = sprite.bbox_xyxy()
                if box is None:
                    continue
            x0, y0 = max(float(box[0]), 0.0), max(float(box[1]), 0.0)
            x1, y1 = min(float(box[2]), float(w)), min(float(box[3]), float(h))
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            angle = self.image_angle(part)
            out.append(
                PartAnnotation(
                    part.category, (x0, y0, x1 - x0, y1 - y0), direction_of_angle(angle), angle
                )
            )
        return out

    # --- frames -----------------------------------------------------------------------
    def render(self, snap: WorldSnapshot, frame_index: int = 0) -> np.ndarray:
        image = self.table_layer(snap.parts).copy()
        self._draw_tool(image, snap)
        if self.effects is not None:
            image = self.effects.apply(image, snap, frame_index)
        image = self.geometry.apply_distortion(image)
        return self.noise.apply(image, frame_index)

    def _px(self, xy: np.ndarray) -> np.ndarray:
        return self.geometry.table_to_ideal_pixel(xy)

    def _draw_bins(self, image: np.ndarray, bins: dict[str, tuple[float, float, float]], r: float):
        k = self.geometry.scale_px_per_mm
        for name, (bx, by, _bz) in bins.items():
            u, v = self._px(np.array([bx, by]))[0]
            rad = r * k
            if not (-rad < u < image.shape[1] + rad and -rad < v < image.shape[0] + rad):
                continue
            c = (round(u * _ONE), round(v * _ONE))
            cv2.circle(image, c, round(rad * _ONE), (40, 40, 45), -1, cv2.LINE_AA, _SHIFT)
            cv2.circle(image, c, round(rad * 0.85 * _ONE), (90, 90, 95), -1, cv2.LINE_AA, _SHIFT)
            cv2.putText(
                image,
                name,
                (int(u - rad * 0.8), int(v)),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.4 * k / 7,
                (230, 230, 230),
                1,
                cv2.LINE_AA,
            )

    def _draw_tool(self, image: np.ndarray, snap: WorldSnapshot) -> None:
        tool = snap.tool
        h, w = image.shape[:2]
        k = self.geometry.scale_px_per_mm
        u, v = self._px(np.array([tool.x, tool.y]))[0]
        reach = 100 * k
        if not (-reach < u < w + reach and -reach < v < h + reach):
            return
        if snap.held is not None:
            sprite = self.sprite(snap.held)
            composite(image, sprite, 1.05)
        e1 = np.array([math.cos(math.radians(tool.r)), math.sin(math.radians(tool.r))])
        e2 = np.array([-e1[1], e1[0]])  # the jaws close along r + 90
        tip = np.array([tool.x, tool.y])
        base = -tip / max(np.linalg.norm(tip), 1e-6)
        side = np.array([-base[1], base[0]])
        link = [
            tip + base * 10 + side * 11,
            tip + base * 95 + side * 11,
            tip + base * 95 - side * 11,
            tip + base * 10 - side * 11,
        ]
        _fill(image, self._px(np.array(link)), (150, 152, 158), 0.9)
        housing = [
            tip + sa * 8 * e1 + sb * 12 * e2 for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
        _fill(image, self._px(np.array(housing)), (58, 58, 64), 0.7)
        if snap.gripper == GripperState.CLOSED:
            gap = snap.held.width_mm if snap.held is not None else 1.2
        else:
            gap = 11.0
        for sgn in (-1, 1):
            c = tip + sgn * (gap / 2 + 1.25) * e2
            finger = [
                c + sa * 3.5 * e1 + sb * 1.25 * e2
                for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
            _fill(image, self._px(np.array(finger)), (205, 205, 210), 1.0)
        if snap.tool_marker_visible:
            key = (u, v, tool.r)
            if self._marker is None or self._marker[0] != key:
                self._marker = (key, _marker_patch((u, v), self.geometry, tool))
            paste_patch(image, self._marker[1])


def _fill(image: np.ndarray, pts: np.ndarray, colour: tuple[int, int, int], opacity: float) -> None:
    h, w = image.shape[:2]
    x0 = max(math.floor(pts[:, 0].min()) - 1, 0)
    y0 = max(math.floor(pts[:, 1].min()) - 1, 0)
    x1 = min(math.ceil(pts[:, 0].max()) + 2, w)
    y1 = min(math.ceil(pts[:, 1].max()) + 2, h)
    if x1 <= x0 or y1 <= y0:
        return
    roi = image[y0:y1, x0:x1]
    if opacity >= 1.0:
        local = np.round((pts - [x0, y0]) * _ONE).astype(np.int32)
        cv2.fillConvexPoly(roi, local, colour, cv2.LINE_AA, _SHIFT)
        return
    over = roi.copy()
    local = np.round((pts - [x0, y0]) * _ONE).astype(np.int32)
    cv2.fillConvexPoly(over, local, colour, cv2.LINE_AA, _SHIFT)
    cv2.addWeighted(over, opacity, roi, 1.0 - opacity, 0.0, dst=roi)


def _marker_patch(uv: tuple[float, float], geometry: CameraGeometry, tool: Pose) -> MarkPatch:
    """The tool marker: a saddle mark whose centre is the tool tip, turned with the tool."""
    d = geometry.local_affine(tool.x, tool.y) @ np.array(
        [math.cos(math.radians(tool.r)), math.sin(math.radians(tool.r))]
    )
    return saddle_patch(uv, d, TOOL_MARKER_RADIUS_MM * geometry.scale_px_per_mm)
