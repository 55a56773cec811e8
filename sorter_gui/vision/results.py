"""Detector output as COCO results: ``{"image_id", "category_id", "bbox", "score",
"direction", "angle"?}`` per detection, in a JSON list (what ``sorter-detect`` writes and
``sorter-eval`` reads)."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from sorter_gui.fileio import atomic_write_json, is_int, is_number, read_text
from sorter_gui.vision.detection import CATEGORIES, NUM_DIRECTIONS, Detection


class PredictionsError(ValueError):
    """A predictions file or list that cannot be evaluated."""


def detection_to_result(image_id: int, detection: Detection) -> dict[str, Any]:
    x0, y0, x1, y1 = detection.box_xyxy
    result: dict[str, Any] = {
        "image_id": int(image_id),
        "category_id": int(detection.category) + 1,
        "bbox": [
            round(float(x0), 2),
            round(float(y0), 2),
            round(float(x1 - x0), 2),
            round(float(y1 - y0), 2),
        ],
        "score": round(float(detection.score), 5),
        "direction": int(detection.direction),
        "angle": round(float(detection.angle_deg), 2),
        "angle_confidence": round(float(detection.angle_confidence), 3),
    }
    return result


def detections_to_results(
    detections_by_image: Mapping[int, Iterable[Detection]],
) -> list[dict[str, Any]]:
    return [
        detection_to_result(image_id, d)
        for image_id, detections in detections_by_image.items()
        for d in detections
    ]


def check_results(
    results: Any,
    *,
    image_ids: Iterable[int] | None = None,
    source: str = "predictions",
    categories: int = len(CATEGORIES),
) -> list[dict[str, Any]]:
    """Validate a COCO results list (``category_id`` 1..``categories``); returns it as a list
    of plain dicts.

    Raises :class:`PredictionsError` naming the entry and what was expected.
    """
    if not isinstance(results, list):
        raise PredictionsError(f"{source}: expected a JSON list of COCO results")
    known = set(image_ids) if image_ids is not None else None
    checked: list[dict[str, Any]] = []
    for index, raw in enumerate(results):
        where = f"{source}: result [{index}]"
        if not isinstance(raw, dict):
            raise PredictionsError(f"{where}: expected an object")
        for key in ("image_id", "category_id", "bbox", "score", "direction"):
            if key not in raw:
                raise PredictionsError(f"{where}: '{key}' is missing")
        image_id, category_id, direction = raw["image_id"], raw["category_id"], raw["direction"]
        if not is_int(image_id):
            raise PredictionsError(f"{where}: 'image_id' must be an integer (got {image_id!r})")
        if known is not None and image_id not in known:
            raise PredictionsError(f"{where}: image_id {image_id} is not in the dataset")
        if not is_int(category_id) or not 1 <= category_id <= categories:
            raise PredictionsError(
                f"{where}: 'category_id' must be 1..{categories} (got {category_id!r})"
            )
        if not is_int(direction) or not 0 <= direction < NUM_DIRECTIONS:
            raise PredictionsError(f"{where}: 'direction' must be 0..3 (got {direction!r})")
        bbox = raw["bbox"]
        if (
            not isinstance(bbox, list | tuple)
            or len(bbox) != 4
            or not all(is_number(v) for v in bbox)
            or bbox[2] < 0
            or bbox[3] < 0
        ):
            raise PredictionsError(f"{where}: 'bbox' must be [x, y, w >= 0, h >= 0] (got {bbox!r})")
        if not is_number(raw["score"]):
            raise PredictionsError(f"{where}: 'score' must be a finite number")
        angle = raw.get("angle")
        if angle is not None and not is_number(angle):
            raise PredictionsError(f"{where}: 'angle' must be a finite number (got {angle!r})")
        checked.append(dict(raw))
    return checked


def load_results(
    path: str | Path, *, image_ids: Iterable[int] | None = None, categories: int = len(CATEGORIES)
) -> list[dict[str, Any]]:
    p = Path(path)
    text = read_text(p, "predictions file", PredictionsError)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PredictionsError(
            f"{p}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    return check_results(data, image_ids=image_ids, source=str(p), categories=categories)


def save_results(path: str | Path, results: Sequence[Mapping[str, Any]]) -> Path:
    return atomic_write_json(path, [dict(r) for r in results], indent=None)
