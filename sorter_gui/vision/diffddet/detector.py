"""The product-facing detector: any BGR frame in, ``Detection`` list out."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

from sorter_gui.vision.detection import Detection, Detector
from sorter_gui.vision.diffddet.checkpoint import CheckpointError, load_model
from sorter_gui.vision.diffddet.model import DiffDDet

log = logging.getLogger(__name__)


def image_to_tensor(
    image: np.ndarray, width: int, height: int
) -> tuple[torch.Tensor, float, float]:
    """BGR uint8 (H, W, 3) → (3, height, width) float tensor and the (sx, sy) to scale back."""
    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3:
        shape = getattr(image, "shape", None)
        raise ValueError(f"detect: expected a BGR image of shape (H, W, 3), got shape {shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"detect: expected a uint8 image, got dtype {image.dtype}")
    h, w = image.shape[:2]
    if (w, h) != (width, height):
        interp = cv2.INTER_AREA if w > width else cv2.INTER_LINEAR
        image = cv2.resize(image, (width, height), interpolation=interp)
    tensor = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float()
    return tensor, w / width, h / height


class DiffDDetDetector(Detector):
    """DiffDDet behind the ``Detector`` interface.

    ``steps`` DDIM steps (1 is the usual choice; more ensemble and NMS); ``seed`` fixes the
    random starting boxes so the same frame gives the same detections.
    """

    name = "diffddet"

    def __init__(
        self,
        model: DiffDDet,
        device: str | torch.device = "cpu",
        steps: int = 1,
        score_threshold: float = 0.5,
        seed: int = 0,
    ) -> None:
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        if not 0.0 <= score_threshold <= 1.0:
            raise ValueError(f"score_threshold must be in [0, 1], got {score_threshold}")
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.steps = steps
        self.score_threshold = score_threshold
        self.seed = seed

    def detect(self, image: np.ndarray) -> list[Detection]:
        return self.detect_batch([image])[0]

    def detect_batch(self, images: Sequence[np.ndarray]) -> list[list[Detection]]:
        cfg = self.model.cfg
        tensors, scales = [], []
        for image in images:
            t, sx, sy = image_to_tensor(image, cfg.input_width, cfg.input_height)
            tensors.append(t)
            scales.append((sx, sy))
        if not tensors:
            return []
        generator = torch.Generator().manual_seed(self.seed)
        batch = torch.stack(tensors).to(self.device)
        preds = self.model.predict(batch, steps=self.steps, generator=generator)
        out = []
        for pred, (sx, sy) in zip(preds, scales, strict=True):
            keep = pred.scores >= self.score_threshold
            boxes = pred.boxes[keep].cpu().numpy() * np.array([sx, sy, sx, sy])
            scores = pred.scores[keep].cpu().numpy()
            cats = pred.categories[keep].cpu().numpy()
            dirs = pred.directions[keep].cpu().numpy()
            order = np.argsort(-scores, kind="stable")
            out.append(
                [
                    Detection(
                        box_xyxy=tuple(float(v) for v in boxes[i]),  # type: ignore[arg-type]
                        category=int(cats[i]),
                        direction=int(dirs[i]),
                        score=float(scores[i]),
                        angle_deg=None,
                    )
                    for i in order
                ]
            )
        return out


def load_detector(
    path: str | Path,
    device: str = "cpu",
    steps: int = 1,
    score_threshold: float = 0.5,
) -> DiffDDetDetector:
    """Load a DiffDDet checkpoint as a ``Detector``; bad files raise ``CheckpointError``."""
    try:
        torch_device = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"device {device!r} is not a torch device: {exc}") from None
    if torch_device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} requested but CUDA is not available")
    model, payload = load_model(path, torch_device)
    log.info("loaded DiffDDet %s (%s)", path, payload.get("meta", {}).get("description", ""))
    return DiffDDetDetector(model, torch_device, steps, score_threshold)


__all__ = ["CheckpointError", "DiffDDetDetector", "load_detector"]
