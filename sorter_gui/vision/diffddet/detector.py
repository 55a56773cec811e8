"""The product-facing detector: any BGR frame in, ``Detection`` list out."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from sorter_gui.vision.angle_refiner import AngleRefiner, refine_angles
from sorter_gui.vision.detection import (
    DIRECTION_DEGREES,
    Detection,
    Detector,
    direction_of_angle,
)
from sorter_gui.vision.diffddet.checkpoint import CheckpointError, load_model, load_refiner
from sorter_gui.vision.diffddet.model import PIXEL_MEAN_BGR, DiffDDet
from sorter_gui.vision.letterbox import Letterbox, letterbox_for

log = logging.getLogger(__name__)


def image_to_tensor(image: np.ndarray, width: int, height: int) -> tuple[torch.Tensor, Letterbox]:
    """BGR uint8 (H, W, 3) → (3, height, width) float tensor (letterboxed: one scale for both
    axes, so angles survive) and the letterbox that maps boxes back to the frame."""
    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3:
        shape = getattr(image, "shape", None)
        raise ValueError(f"detect: expected a BGR image of shape (H, W, 3), got shape {shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"detect: expected a uint8 image, got dtype {image.dtype}")
    box = letterbox_for(image, width, height)
    fitted = box.apply(image, PIXEL_MEAN_BGR)
    tensor = torch.from_numpy(np.ascontiguousarray(fitted)).permute(2, 0, 1).float()
    return tensor, box


class DiffDDetDetector(Detector):
    """DiffDDet behind the ``Detector`` interface.

    ``steps`` DDIM steps (1 is the usual choice; more ensemble and NMS); ``seed`` fixes the
    random starting boxes so the same frame gives the same detections. With a ``refiner``,
    each detection's angle is read again from the frame's own pixels. ``part_names`` (and
    ``catalogue``) are the model's parts, which ``Detection.category`` indexes.
    """

    name = "diffddet"

    def __init__(
        self,
        model: DiffDDet,
        device: str | torch.device = "cpu",
        steps: int = 1,
        score_threshold: float = 0.5,
        seed: int = 0,
        refiner: AngleRefiner | None = None,
        direction_from: str = "angle",
    ) -> None:
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        if not 0.0 <= score_threshold <= 1.0:
            raise ValueError(f"score_threshold must be in [0, 1], got {score_threshold}")
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.part_names = model.cfg.catalogue
        self.steps = steps
        self.score_threshold = score_threshold
        self.seed = seed
        self.refiner = None if refiner is None else refiner.to(self.device).eval()
        if direction_from not in ("angle", "head"):
            raise ValueError(f"direction_from must be 'angle' or 'head', got {direction_from!r}")
        self.direction_from = direction_from

    def detect(self, image: np.ndarray) -> list[Detection]:
        return self.detect_batch([image])[0]

    def detect_batch(self, images: Sequence[np.ndarray]) -> list[list[Detection]]:
        cfg = self.model.cfg
        tensors, boxes = [], []
        for image in images:
            t, box = image_to_tensor(image, cfg.input_width, cfg.input_height)
            tensors.append(t)
            boxes.append(box)
        if not tensors:
            return []
        generator = torch.Generator().manual_seed(self.seed)
        batch = torch.stack(tensors).to(self.device)
        preds = self.model.predict(batch, steps=self.steps, generator=generator)
        out = []
        for image, pred, box in zip(images, preds, boxes, strict=True):
            kept = pred.select(pred.scores >= self.score_threshold)
            frame_boxes = box.boxes_to_frame(kept.boxes.cpu().numpy())
            scores = kept.scores.cpu().numpy()
            cats = kept.categories.cpu().numpy()
            dirs = kept.directions.cpu().numpy()
            if kept.angles is not None and kept.angle_confidence is not None:
                angles = kept.angles.cpu().numpy().astype(float)
                confidence = kept.angle_confidence.cpu().numpy().astype(float)
            else:
                angles = np.array([float(DIRECTION_DEGREES[d]) for d in dirs])
                confidence = np.zeros(len(dirs))
            if self.refiner is not None and len(angles):
                angles, refined = refine_angles(self.refiner, image, frame_boxes, angles)
                confidence = np.minimum(confidence, refined) if kept.angles is not None else refined
            if kept.angles is not None or self.refiner is not None:
                dirs, confidence = settle_directions(dirs, angles, confidence, self.direction_from)
            order = np.argsort(-scores, kind="stable")
            out.append(
                [
                    Detection(
                        box_xyxy=tuple(float(v) for v in frame_boxes[i]),  # type: ignore[arg-type]
                        category=int(cats[i]),
                        direction=int(dirs[i]),
                        score=float(scores[i]),
                        angle_deg=float(angles[i]),
                        angle_confidence=float(confidence[i]),
                    )
                    for i in order
                ]
            )
        return out


#: a head class this far (degrees) from the measured angle disagrees with it (22.5° is the
#: edge of the class's sector; the rest is slack for parts lying near a sector's edge)
DISAGREE_DEG = 30.0
#: the angle confidence of a detection whose head class and angle disagree
DISAGREE_CONFIDENCE = 0.25


def settle_directions(
    head: np.ndarray, angles: np.ndarray, confidence: np.ndarray, direction_from: str
) -> tuple[np.ndarray, np.ndarray]:
    """Each detection's direction class, from its continuous angle (``direction_from="angle"``)
    or its direction head (``"head"``, the paper's output); either way a head class that
    disagrees with the angle makes the angle uncertain, so the job looks again."""
    nominal = np.array([float(DIRECTION_DEGREES[int(d)]) for d in head])
    off = np.abs((angles - nominal + 90.0) % 180.0 - 90.0)
    confidence = np.where(
        off > DISAGREE_DEG, np.minimum(confidence, DISAGREE_CONFIDENCE), confidence
    )
    if direction_from == "head":
        return head, confidence
    return np.array([direction_of_angle(a) for a in angles], dtype=np.int64), confidence


def load_detector(
    path: str | Path,
    device: str = "cpu",
    steps: int = 1,
    score_threshold: float = 0.5,
    direction_from: str = "angle",
) -> DiffDDetDetector:
    """Load a DiffDDet checkpoint as a ``Detector``; bad files raise ``CheckpointError``.
    ``direction_from``: see :func:`settle_directions`.

    ``detector.part_names`` / ``detector.catalogue`` are the parts the checkpoint records (the
    paper's three for a version-1 file); compare them with the cell's using
    :func:`sorter_gui.domain.catalogue.check_catalogue`."""
    try:
        torch_device = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"device {device!r} is not a torch device: {exc}") from None
    if torch_device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} requested but CUDA is not available")
    model, payload = load_model(path, torch_device)
    refiner = load_refiner(payload, path, torch_device)
    log.info(
        "loaded DiffDDet %s (%s; parts %s)%s",
        path,
        payload.get("meta", {}).get("description", ""),
        ", ".join(model.cfg.catalogue),
        " with its angle refiner" if refiner is not None else "",
    )
    return DiffDDetDetector(
        model, torch_device, steps, score_threshold, refiner=refiner, direction_from=direction_from
    )


__all__ = ["CheckpointError", "DiffDDetDetector", "load_detector"]
