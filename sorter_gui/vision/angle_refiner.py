"""A second look at each part's angle, from the frame's own pixels.

The detector's angle comes from a 7x7 RoI of a downscaled frame, good to a few degrees. The
refiner cuts a small square out of the full-resolution frame around each detection, rotated by
the detector's angle so the part lies roughly along +u, and a small CNN reads the residual
angle off it as a (cos 2δ, sin 2δ) vector (its length is the refiner's confidence). Two passes:
the second crop is rotated by the first pass's answer. It knows nothing about the part list,
so one refiner serves any catalogue.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import cv2
import numpy as np
import torch
from pydantic import Field
from torch import nn

from sorter_gui.config import StrictModel

FORMAT = "sorter_gui.angle_refiner"  # what a refiner's stored payload says it is
PIXEL_MEAN = 128.0
PIXEL_STD = 64.0


class RefinerConfig(StrictModel):
    crop: int = Field(48, ge=16, le=256, description="side of the square crop, pixels")
    context: float = Field(1.25, gt=0.5, le=4.0, description="crop side / box diagonal")
    widths: tuple[int, int, int, int] = (24, 48, 64, 96)
    hidden: int = Field(128, ge=8, le=4096)
    passes: int = Field(2, ge=1, le=5)


def crop_transform(
    centre: tuple[float, float], diagonal: float, angle_deg: float, cfg: RefinerConfig
) -> np.ndarray:
    """The 2x3 affine taking frame pixels to crop pixels: the crop is centred on ``centre``,
    ``cfg.context * diagonal`` frame pixels wide, and turned so that ``angle_deg`` (CCW on
    screen) points along the crop's +u axis."""
    scale = cfg.crop / max(cfg.context * diagonal, 1.0)
    # OpenCV: a positive angle turns the image counter-clockwise on screen; the part at
    # angle_deg comes to 0 when the image turns clockwise by angle_deg
    m = cv2.getRotationMatrix2D((float(centre[0]), float(centre[1])), -float(angle_deg), scale)
    m[:, 2] += np.array([cfg.crop / 2.0 - centre[0], cfg.crop / 2.0 - centre[1]])
    return m


def crop_parts(
    image: np.ndarray,
    boxes_xyxy: np.ndarray,
    angles_deg: Sequence[float] | np.ndarray,
    cfg: RefinerConfig,
    fill: tuple[float, ...] | None = None,
) -> np.ndarray:
    """(N, crop, crop, 3) uint8 crops, one per box, turned by its angle; outside the frame
    ``fill`` (default :func:`crop_fill`)."""
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    out = np.empty((len(boxes), cfg.crop, cfg.crop, 3), np.uint8)
    fill = crop_fill(image) if fill is None else fill
    for i, (box, angle) in enumerate(zip(boxes, angles_deg, strict=True)):
        centre = ((box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0)
        diagonal = math.hypot(box[2] - box[0], box[3] - box[1])
        m = crop_transform(centre, diagonal, float(angle), cfg)
        out[i] = cv2.warpAffine(
            image,
            m,
            (cfg.crop, cfg.crop),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=fill,
        )
    return out


def crop_fill(image: np.ndarray) -> tuple[float, ...]:
    """The colour a crop reaching outside the frame is filled with: the frame's median."""
    return tuple(float(v) for v in np.median(image[::8, ::8].reshape(-1, 3), axis=0))


def _block(cin: int, cout: int, kernel: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, stride, kernel // 2, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class AngleRefiner(nn.Module):
    """Crops (N, 3, S, S) float BGR 0..255 → residual angle vectors (N, 2)."""

    def __init__(self, cfg: RefinerConfig) -> None:
        super().__init__()
        self.cfg = cfg
        w = cfg.widths
        self.features = nn.Sequential(
            _block(3, w[0], 5, 2),
            _block(w[0], w[1], 3, 2),
            _block(w[1], w[1], 3, 1),
            _block(w[1], w[2], 3, 2),
            _block(w[2], w[3], 3, 2),
        )
        side = cfg.crop // 16
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(w[3] * side * side, cfg.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(cfg.hidden, 2),
        )

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        return self.head(self.features((crops - PIXEL_MEAN) / PIXEL_STD))


def crops_to_tensor(crops: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(crops)).permute(0, 3, 1, 2).float()


def residual_from_vectors(vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) → residual angles in [-90, 90) degrees and the vectors' lengths."""
    v = np.asarray(vectors, dtype=np.float64)
    delta = np.degrees(np.arctan2(v[:, 1], v[:, 0])) / 2.0
    return delta, np.linalg.norm(v, axis=1)


#: the refiner's network as the detector runs it: uint8 BGR crops (N, S, S, 3) → vectors (N, 2)
ReadCrops = Callable[[np.ndarray], np.ndarray]


@torch.no_grad()
def refine_angles(
    refiner: AngleRefiner,
    image: np.ndarray,
    boxes_xyxy: np.ndarray,
    angles_deg: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Refined angles in [0, 180) and the last pass's confidence (vector length), per box."""
    was_training = refiner.training
    refiner.eval()
    device = next(refiner.parameters()).device

    def read(crops: np.ndarray) -> np.ndarray:
        return refiner(crops_to_tensor(crops).to(device)).float().cpu().numpy()

    try:
        return refine_with(read, refiner.cfg, image, boxes_xyxy, angles_deg)
    finally:
        refiner.train(was_training)


def refine_with(
    read: ReadCrops,
    cfg: RefinerConfig,
    image: np.ndarray,
    boxes_xyxy: np.ndarray,
    angles_deg: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`refine_angles` with the refiner's network given as ``read`` (eager or exported):
    each pass cuts every box's crop and reads them all in one batch."""
    angles = np.asarray(angles_deg, dtype=np.float64).copy()
    confidence = np.ones(len(angles))
    if len(angles) == 0:
        return angles, confidence
    fill = crop_fill(image)
    for _ in range(cfg.passes):
        delta, confidence = residual_from_vectors(
            read(crop_parts(image, boxes_xyxy, angles, cfg, fill))
        )
        angles = (angles + delta) % 180.0
    return angles, confidence
