"""Label Studio's JSON export (full or JSON-MIN), the one that keeps a box's rotation.

Each task names its image (``data.image`` in the full export, ``image`` in JSON-MIN: an upload
URL such as ``/data/upload/3/1a2b3c4d-photo.jpg`` or ``/data/local-files/?d=photos/a.jpg``);
the image is looked for beside the JSON, in ``images/`` there and in ``--images`` folders, by
its path, its file name, and its file name without Label Studio's 8-hex-digit upload prefix.
The first annotation of a task that was not cancelled is used.

Regions: ``value.x``, ``value.y``, ``value.width``, ``value.height`` are percent of
``original_width`` / ``original_height``; ``(x, y)`` is the box's top-left corner before
rotation, and ``value.rotation`` turns the box that many degrees clockwise on screen about that
corner (not the centre). As with CVAT, every rectangle carries a rotation (0 when untouched), so
a file's rectangles are oriented only when at least one is turned. ``polygonlabels`` outlines
(``value.points`` in percent) are oriented by their minimum-area rectangle.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from sorter_gui.fileio import is_number
from sorter_gui.vision.formats.jsonfile import LineDict, line_of, load_json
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

_UPLOAD_PREFIX = re.compile(r"^[0-9a-f]{8}-(.+)$")


def read_label_studio(source: Path, image_dirs: Sequence[Path] = ()) -> SourceSet:
    found = SourceSet("label-studio")
    try:
        data = load_json(source)
    except LabelError as exc:
        found.problems.extend(exc.problems)
        return found
    if not isinstance(data, list):
        found.problems.append(f"{source}:1: expected a list of Label Studio tasks")
        return found
    search = [source.parent, source.parent / "images", *image_dirs]
    tasks = [(task, _regions(task, source, found)) for task in data]
    turned = any(
        is_number(r.get("rotation")) and r["rotation"] % 360 != 0
        for _, regions in tasks
        for r in regions
        if "x" in r
    )
    images = []
    for task, regions in tasks:
        image = _task_image(task, source, found, search)
        if image is None:
            continue
        for region in regions:
            label = _region(region, image, turned, found)
            if label is not None:
                image.labels.append(label)
        images.append(image)
    found.splits[None] = images
    return found


def _regions(task: Any, source: Path, found: SourceSet) -> list[dict]:
    """The task's regions as flat dicts (``value`` merged with its result's sizes)."""
    if not isinstance(task, dict):
        found.problems.append(f"{where(source, line_of(task))}: a task must be an object")
        return []
    if "annotations" in task:  # full export
        listed = task["annotations"] if isinstance(task["annotations"], list) else []
        done = [a for a in listed if isinstance(a, dict) and not a.get("was_cancelled")]
        if len(done) > 1:
            found.notes.append(
                f"{where(source, line_of(task))}: task {task.get('id')} has {len(done)}"
                " annotations; the first is used"
            )
        results = done[0].get("result") if done else []
        if not isinstance(results, list):
            results = []
        flat = []
        for r in results:
            if isinstance(r, dict) and isinstance(r.get("value"), dict):
                item = LineDict(r["value"])
                item.line = line_of(r, 0) or 0
                for key in ("original_width", "original_height"):
                    item.setdefault(key, r.get(key))
                flat.append(item)
        return flat
    return [
        region
        for value in task.values()
        if isinstance(value, list)
        for region in value
        if isinstance(region, dict) and "original_width" in region
    ]


def _task_image(
    task: Any, source: Path, found: SourceSet, search: list[Path]
) -> SourceImage | None:
    if not isinstance(task, dict):
        return None
    at = where(source, line_of(task))
    holder = task.get("data") if isinstance(task.get("data"), dict) else task
    url = holder.get("image")
    if not isinstance(url, str):
        found.problems.append(f"{at}: task {task.get('id')} names no image ('image')")
        return None
    name = unquote(url.split("?d=", 1)[1] if "?d=" in url else url.split("?", 1)[0])
    name = name.removeprefix("/data/")
    file = find_image(name, search)
    bare = _UPLOAD_PREFIX.match(Path(name).name)
    if file is None and bare is not None:
        file = find_image(bare.group(1), search)
    if file is None:
        found.problems.append(
            f"{at}: missing image {url} (looked in {', '.join(map(str, search))})"
        )
        return None
    size = image_size(file)
    if size is None:
        found.problems.append(f"{file}: cannot be read as an image")
        return None
    return SourceImage(file, size[0], size[1], [], str(source))


def _region(region: dict, image: SourceImage, turned: bool, found: SourceSet) -> SourceLabel | None:
    at = where(image.where, line_of(region))
    names = next(
        (region[k] for k in ("rectanglelabels", "polygonlabels", "labels") if k in region), None
    )
    if not isinstance(names, list) or not names or not isinstance(names[0], str):
        return None  # a region of another kind (text, choices, keypoints...)
    size = (region.get("original_width"), region.get("original_height"))
    if size != (image.width, image.height):
        found.problems.append(
            f"{at}: original_width x original_height {size[0]}x{size[1]} but {image.path} is"
            f" {image.width}x{image.height}"
        )
        return None
    sx, sy = image.width / 100.0, image.height / 100.0
    if "points" in region:
        points = region["points"]
        if not isinstance(points, list) or len(points) < 3:
            found.problems.append(f"{at}: a polygon needs 3 or more points (got {points!r})")
            return None
        try:
            pts = np.asarray(points, dtype=np.float64).reshape(-1, 2) * [sx, sy]
            rbox = RBox.from_points(pts)
        except ValueError:
            found.problems.append(f"{at}: the polygon's points must be [x, y] pairs, not on a line")
            return None
        x0, y0 = pts.min(axis=0)
        x1, y1 = pts.max(axis=0)
        bbox = (float(x0), float(y0), float(x1 - x0), float(y1 - y0))
        return SourceLabel(names[0], at, bbox=bbox, rbox=rbox)
    values = [region.get(k) for k in ("x", "y", "width", "height")]
    rotation = region.get("rotation", 0.0)
    if not all(map(is_number, values)) or not is_number(rotation):
        found.problems.append(f"{at}: a rectangle needs numbers x, y, width, height, rotation")
        return None
    x, y, w, h = values[0] * sx, values[1] * sy, values[2] * sx, values[3] * sy
    if not turned:
        return SourceLabel(names[0], at, bbox=(x, y, w, h))
    # clockwise on screen about the top-left corner (image v points down)
    b = math.radians(rotation)
    cx = x + w / 2 * math.cos(b) - h / 2 * math.sin(b)
    cy = y + w / 2 * math.sin(b) + h / 2 * math.cos(b)
    return SourceLabel(names[0], at, rbox=RBox.make(cx, cy, w, h, -rotation))
