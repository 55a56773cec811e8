"""The product-facing detector: any BGR frame in, ``Detection`` list out."""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from sorter_gui.vision.angle_refiner import AngleRefiner, ReadCrops, refine_with
from sorter_gui.vision.detection import (
    DIRECTION_DEGREES,
    Detection,
    Detector,
    direction_of_angle,
)
from sorter_gui.vision.diffddet.checkpoint import (
    CheckpointError,
    load_model,
    load_refiner,
    operating_point_of,
)
from sorter_gui.vision.diffddet.head import StageOutput
from sorter_gui.vision.diffddet.model import PIXEL_MEAN_BGR, DiffDDet, Prediction
from sorter_gui.vision.diffddet.runtime import OrtNetwork, TorchNetwork, choose_network
from sorter_gui.vision.letterbox import Letterbox, letterbox_for
from sorter_gui.vision.operating_point import DEFAULT_THRESHOLD, OperatingPoint

log = logging.getLogger(__name__)


def letterboxed(image: np.ndarray, width: int, height: int) -> tuple[np.ndarray, Letterbox]:
    """BGR uint8 (H, W, 3) → uint8 (height, width, 3), letterboxed (one scale for both axes,
    so angles survive; the rest the mean pixel), and the letterbox that maps boxes back to the
    frame. The network converts it to float itself."""
    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3:
        shape = getattr(image, "shape", None)
        raise ValueError(f"detect: expected a BGR image of shape (H, W, 3), got shape {shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"detect: expected a uint8 image, got dtype {image.dtype}")
    box = letterbox_for(image, width, height)
    return np.ascontiguousarray(box.apply(image, PIXEL_MEAN_BGR)), box


#: the stages of ``detect_batch`` timed in ``DiffDDetDetector.last_timings`` (seconds)
STAGES = ("letterbox", "backbone", "head", "boxes", "refiner crops", "refiner net")


class DiffDDetDetector(Detector):
    """DiffDDet behind the ``Detector`` interface.

    ``steps`` DDIM steps (1 is the usual choice; more ensemble and NMS); ``seed`` fixes the
    random starting boxes so the same frame gives the same detections. With a ``refiner``,
    each detection's angle is read again from the frame's own pixels. ``part_names`` (and
    ``catalogue``) are the model's parts, which ``Detection.category`` indexes. ``network``
    runs the backbone, head and refiner (``runtime.TorchNetwork``, the default, or
    ``runtime.OrtNetwork`` on the exported graphs); ``runtime`` names it. ``last_timings``
    holds the last call's seconds per stage (:data:`STAGES`). ``operating_point``: the one the
    model records (None: none); ``score_threshold`` is the threshold in use.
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
        network: TorchNetwork | OrtNetwork | None = None,
        operating_point: OperatingPoint | None = None,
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
        self.operating_point = operating_point
        self.seed = seed
        self.refiner = None if refiner is None else refiner.to(self.device).eval()
        if direction_from not in ("angle", "head"):
            raise ValueError(f"direction_from must be 'angle' or 'head', got {direction_from!r}")
        self.direction_from = direction_from
        self.network = TorchNetwork(self.model, self.refiner) if network is None else network
        self.last_timings: dict[str, float] = dict.fromkeys(STAGES, 0.0)

    @property
    def runtime(self) -> str:
        """Where the network runs: ``"torch"`` (eager) or ``"onnxruntime"``."""
        return self.network.runtime

    def threshold_source(self) -> str:
        """Where the threshold in use comes from, in words."""
        point = self.operating_point
        if point is not None and self.score_threshold == point.threshold:
            return f"the model's operating point: {point.describe()}"
        if point is not None:
            return (
                f"set in the configuration (the model's operating point is {point.threshold:.3f})"
            )
        if self.score_threshold == DEFAULT_THRESHOLD:
            return "the default (the model records no operating point)"
        return "set in the configuration (the model records no operating point)"

    def detect(self, image: np.ndarray) -> list[Detection]:
        return self.detect_batch([image])[0]

    @torch.no_grad()
    def detect_batch(self, images: Sequence[np.ndarray]) -> list[list[Detection]]:
        cfg = self.model.cfg
        timings = dict.fromkeys(STAGES, 0.0)
        clock = time.perf_counter()
        fitted, boxes = [], []
        for image in images:
            f, box = letterboxed(image, cfg.input_width, cfg.input_height)
            fitted.append(f)
            boxes.append(box)
        if not fitted:
            return []
        batch = fitted[0][None] if len(fitted) == 1 else np.stack(fitted)
        now = time.perf_counter()
        timings["letterbox"], clock = now - clock, now
        feats = self.network.features(batch)
        now = time.perf_counter()
        timings["backbone"], clock = now - clock, now
        generator = torch.Generator().manual_seed(self.seed)
        size = torch.tensor(
            [cfg.input_width, cfg.input_height] * 2, dtype=torch.float32, device=self.device
        )

        def head(f: list[torch.Tensor], proposals: torch.Tensor, t: torch.Tensor) -> StageOutput:
            start = time.perf_counter()
            out = self.network.head(f, proposals, t)
            timings["head"] += time.perf_counter() - start
            return out

        def read(crops: np.ndarray) -> np.ndarray:
            start = time.perf_counter()
            out = self.network.refine(crops)
            timings["refiner net"] += time.perf_counter() - start
            return out

        out = []
        for i, (image, box) in enumerate(zip(images, boxes, strict=True)):
            pred = self.model.sample(
                [f[i : i + 1] for f in feats], size, self.steps, 0.5, 0.5, generator, head
            )
            out.append(self._detections(image, box, pred, read, timings))
        now = time.perf_counter()
        timings["boxes"] = now - clock - timings["head"] - timings["refiner crops"]
        timings["boxes"] -= timings["refiner net"]
        self.last_timings = timings
        return out

    def _detections(
        self,
        image: np.ndarray,
        box: Letterbox,
        pred: Prediction,
        read: ReadCrops,
        timings: dict[str, float],
    ) -> list[Detection]:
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
            start = time.perf_counter()
            net = timings["refiner net"]
            angles, refined = refine_with(read, self.refiner.cfg, image, frame_boxes, angles)
            timings["refiner crops"] += time.perf_counter() - start - (timings["refiner net"] - net)
            confidence = np.minimum(confidence, refined) if kept.angles is not None else refined
        if kept.angles is not None or self.refiner is not None:
            dirs, confidence = settle_directions(dirs, angles, confidence, self.direction_from)
        order = np.argsort(-scores, kind="stable")
        return [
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
    score_threshold: float | None = None,
    direction_from: str = "angle",
    runtime: str = "auto",
) -> DiffDDetDetector:
    """Load a DiffDDet checkpoint as a ``Detector``; bad files raise ``CheckpointError``.
    ``direction_from``: see :func:`settle_directions`. ``runtime``: "auto" runs the exported
    graphs beside the checkpoint on ONNX Runtime when both are there (else eager PyTorch),
    "torch" always eager, "onnxruntime" the export or a ValueError
    (:func:`runtime.choose_network`). ``score_threshold`` None: the model's operating point
    (:data:`DEFAULT_THRESHOLD` for a model that records none); a number overrides it.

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
    network = choose_network(path, model, refiner, runtime)
    point = operating_point_of(payload, path)
    if score_threshold is None:
        score_threshold = DEFAULT_THRESHOLD if point is None else point.threshold
    detector = DiffDDetDetector(
        model,
        torch_device,
        steps,
        score_threshold,
        refiner=refiner,
        direction_from=direction_from,
        network=network,
        operating_point=point,
    )
    log.info(
        "loaded DiffDDet %s (%s; parts %s)%s on %s; score threshold %.3f, %s",
        path,
        payload.get("meta", {}).get("description", ""),
        ", ".join(model.cfg.catalogue),
        " with its angle refiner" if refiner is not None else "",
        network.runtime,
        score_threshold,
        detector.threshold_source(),
    )
    return detector


__all__ = ["CheckpointError", "DiffDDetDetector", "load_detector"]
