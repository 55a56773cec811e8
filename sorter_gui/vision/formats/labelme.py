"""labelme JSON, one file per image (also what X-AnyLabeling writes).

``imagePath`` is relative to the JSON's folder; ``imageWidth`` / ``imageHeight`` must match the
image. Where the image file is missing, an embedded ``imageData`` (base64) is used. Shapes:

- ``rectangle``: two opposite corners (or four), axis-aligned, no direction;
- ``polygon`` (labelme's default type): the part's outline, oriented by its minimum-area
  rectangle (``bbox`` is the polygon's own extent);
- ``rotation`` (X-AnyLabeling's rotated rectangle): its four corners.

Other shape types (points, lines, circles, masks) are skipped, and counted in a note.
"""

from __future__ import annotations

import base64
import binascii
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sorter_gui.fileio import is_number
from sorter_gui.vision.formats.jsonfile import line_of, load_json
from sorter_gui.vision.formats.labels import (
    LabelError,
    SourceImage,
    SourceLabel,
    SourceSet,
    find_image,
    image_size,
    where,
)
from sorter_gui.vision.formats.rbox import RBox


def is_labelme(data: Any) -> bool:
    return isinstance(data, dict) and isinstance(data.get("shapes"), list)


def read_labelme(source: Path, image_dirs: Sequence[Path] = ()) -> SourceSet:
    found = SourceSet("labelme")
    files = [source] if source.is_file() else sorted(source.rglob("*.json"))
    skipped: Counter[str] = Counter()
    images = []
    for path in files:
        try:
            data = load_json(path)
        except LabelError as exc:
            found.problems.extend(exc.problems)
            continue
        if not is_labelme(data):
            if source.is_file():
                found.problems.append(f"{path}:1: not a labelme file (no 'shapes' list)")
            continue
        image = _read_file(path, data, found, skipped, [path.parent, *image_dirs])
        if image is not None:
            images.append(image)
    found.splits[None] = images
    if skipped:
        kinds = ", ".join(f"{n} {kind}" for kind, n in sorted(skipped.items()))
        found.notes.append(f"skipped shapes that are not boxes or outlines: {kinds}")
    return found


def _read_file(
    path: Path, data: dict, found: SourceSet, skipped: Counter[str], search: list[Path]
) -> SourceImage | None:
    image_path = data.get("imagePath")
    if not isinstance(image_path, str) or not image_path:
        found.problems.append(f"{where(path, line_of(data))}: 'imagePath' must name the image")
        return None
    file = find_image(image_path, search)
    embedded = None
    if file is None and isinstance(data.get("imageData"), str):
        try:
            embedded = base64.b64decode(data["imageData"], validate=True)
        except (binascii.Error, ValueError):
            found.problems.append(f"{path}: 'imageData' is not valid base64")
            return None
    if file is None and embedded is None:
        found.problems.append(
            f"{where(path, line_of(data))}: missing image {image_path} (looked in"
            f" {', '.join(map(str, search))})"
        )
        return None
    if file is not None:
        size = image_size(file)
    else:
        decoded = cv2.imdecode(np.frombuffer(embedded, np.uint8), cv2.IMREAD_COLOR)  # type: ignore[arg-type]
        size = None if decoded is None else (decoded.shape[1], decoded.shape[0])
    if size is None:
        found.problems.append(f"{file or path}: cannot be read as an image")
        return None
    stated = (data.get("imageWidth"), data.get("imageHeight"))
    if stated != (None, None) and stated != size:
        found.problems.append(
            f"{where(path, line_of(data))}: imageWidth x imageHeight {stated[0]}x{stated[1]}"
            f" but the image is {size[0]}x{size[1]}"
        )
        return None
    labels = []
    for index, shape in enumerate(data["shapes"]):
        label = _shape(shape, where(path, line_of(shape, line_of(data))), index, found, skipped)
        if label is not None:
            labels.append(label)
    target = file if file is not None else path.parent / Path(image_path.replace("\\", "/")).name
    return SourceImage(target, size[0], size[1], labels, str(path), data=embedded)


def _shape(
    shape: Any, at: str, index: int, found: SourceSet, skipped: Counter[str]
) -> SourceLabel | None:
    if not isinstance(shape, dict):
        found.problems.append(f"{at}: shapes[{index}] must be an object")
        return None
    kind = shape.get("shape_type") or "polygon"
    name, points = shape.get("label"), shape.get("points")
    if kind not in ("rectangle", "polygon", "rotation"):
        skipped[str(kind)] += 1
        return None
    if not isinstance(name, str) or not name.strip():
        found.problems.append(f"{at}: shapes[{index}] has no 'label' (the part's name)")
        return None
    if (
        not isinstance(points, list)
        or not all(isinstance(p, list) and len(p) == 2 and all(map(is_number, p)) for p in points)
        or len(points) < {"rectangle": 2, "polygon": 3, "rotation": 4}[kind]
        or (kind == "rotation" and len(points) != 4)
    ):
        found.problems.append(
            f"{at}: shapes[{index}] ({kind}) needs 'points' [[x, y], ...]: 2 or 4 for a"
            f" rectangle, 3 or more for a polygon, 4 for a rotation (got {points!r})"
        )
        return None
    pts = np.asarray(points, dtype=np.float64)
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    extent = (float(x0), float(y0), float(x1 - x0), float(y1 - y0))
    difficult = bool(shape.get("difficult", False))
    if kind == "rectangle":
        return SourceLabel(name.strip(), at, bbox=extent, difficult=difficult)
    try:
        rbox = RBox.from_points(pts)
    except ValueError:
        found.problems.append(f"{at}: shapes[{index}] ({kind}): the points lie on one line")
        return None
    bbox = extent if kind == "polygon" else None
    return SourceLabel(name.strip(), at, bbox=bbox, rbox=rbox, difficult=difficult)
