"""Reading and checking a COCO dataset: the JSON's structure (:func:`parse_coco`) and the
content's consistency (:func:`content_problems`). Every problem names the file, the image or
annotation and what was expected.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from sorter_gui.domain.angles import axial_difference
from sorter_gui.fileio import is_int, is_number
from sorter_gui.vision.dataset_records import (
    ANGLE_SLACK_DEG,
    ANNOTATIONS_FILE,
    BOX_SLACK_PX,
    Annotation,
    DatasetError,
    ImageEntry,
    make_annotation,
)
from sorter_gui.vision.detection import CATEGORIES, NUM_DIRECTIONS, direction_of_angle
from sorter_gui.vision.formats.rbox import RBox

if TYPE_CHECKING:
    from sorter_gui.vision.dataset import CocoDataset


def parse_coco(
    data: Any, source: str
) -> tuple[list[ImageEntry], list[Annotation], tuple[str, ...], dict[str, Any]]:
    """(images, annotations, categories, info) of COCO JSON data; structural problems raise
    :class:`DatasetError`."""
    if not isinstance(data, dict):
        raise DatasetError(f"{source}: expected a JSON object at the top level")
    problems: list[str] = []
    for key in ("images", "annotations"):
        if not isinstance(data.get(key), list):
            problems.append(f"{source}: expected a list under '{key}'")
    if problems:
        raise DatasetError(problems)
    categories, found = parse_categories(data.get("categories"), source)
    problems.extend(found)

    images: list[ImageEntry] = []
    for index, raw in enumerate(data["images"]):
        where = f"{source}: images[{index}]"
        if not isinstance(raw, dict):
            problems.append(f"{where}: expected an object")
            continue
        image_id, file_name = raw.get("id"), raw.get("file_name")
        width, height = raw.get("width"), raw.get("height")
        bad = []
        if not is_int(image_id):
            bad.append("'id' must be an integer")
        if not isinstance(file_name, str) or not file_name:
            bad.append("'file_name' must be a non-empty string")
        for key, value in (("width", width), ("height", height)):
            if not is_int(value) or value <= 0:
                bad.append(f"'{key}' must be a positive integer (got {value!r})")
        if bad:
            problems.append(f"{where}: " + "; ".join(bad))
            continue
        images.append(ImageEntry(int(image_id), file_name, int(width), int(height)))  # type: ignore[arg-type]

    annotations: list[Annotation] = []
    for index, raw in enumerate(data["annotations"]):
        where = f"{source}: annotations[{index}]"
        if not isinstance(raw, dict):
            problems.append(f"{where}: expected an object")
            continue
        where = f"{source}: annotation id {raw.get('id')!r} (annotations[{index}])"
        bad = []
        ann_id, image_id = raw.get("id"), raw.get("image_id")
        category_id, direction = raw.get("category_id"), raw.get("direction")
        bbox, angle, rbox = raw.get("bbox"), raw.get("angle"), raw.get("rbox")
        if not is_int(ann_id):
            bad.append("'id' must be an integer")
        if not is_int(image_id):
            bad.append("'image_id' must be an integer")
        if not is_int(category_id):
            bad.append(f"'category_id' must be an integer 1..{len(categories)}")
        if direction is not None and not is_int(direction):
            bad.append(f"'direction' must be an integer 0..3 or absent (got {direction!r})")
        if (
            not isinstance(bbox, list | tuple)
            or len(bbox) != 4
            or not all(is_number(v) for v in bbox)
        ):
            bad.append(f"'bbox' must be [x, y, w, h], four finite numbers (got {bbox!r})")
        if angle is not None and not is_number(angle):
            bad.append(f"'angle' must be a finite number of degrees (got {angle!r})")
        if rbox is not None and (
            not isinstance(rbox, list | tuple)
            or len(rbox) != 5
            or not all(is_number(v) for v in rbox)
            or rbox[2] <= 0
            or rbox[3] <= 0
        ):
            bad.append(
                f"'rbox' must be [cx, cy, w, h, angle], five finite numbers with w, h > 0"
                f" (got {rbox!r})"
            )
        if not isinstance(raw.get("difficult", False), bool):
            bad.append(f"'difficult' must be true or false (got {raw.get('difficult')!r})")
        if bad:
            problems.append(f"{where}: " + "; ".join(bad))
            continue
        annotations.append(
            make_annotation(
                int(ann_id),  # type: ignore[arg-type]
                int(image_id),  # type: ignore[arg-type]
                int(category_id),  # type: ignore[arg-type]
                bbox,  # type: ignore[arg-type]
                direction=direction,  # type: ignore[arg-type]
                angle=angle,  # type: ignore[arg-type]
                rbox=None if rbox is None else RBox.make(*rbox),  # type: ignore[misc]
                difficult=bool(raw.get("difficult", False)),
            )
        )
    if problems:
        raise DatasetError(problems)
    info = data.get("info") if isinstance(data.get("info"), dict) else {}
    return images, annotations, categories, dict(info)


def content_problems(
    dataset: CocoDataset, *, check_files: bool = True, source: str | None = None
) -> list[str]:
    """Every content problem of ``dataset`` (see :meth:`CocoDataset.problems`)."""
    src = source or (str(Path(dataset.root) / ANNOTATIONS_FILE) if dataset.root else "dataset")
    found: list[str] = []
    if not dataset.categories:
        found.append(f"{src}: the dataset has no categories (expected 1 or more part names)")
    elif len(set(dataset.categories)) != len(dataset.categories):
        found.append(f"{src}: categories {list(dataset.categories)} repeat a name")
    known = ", ".join(f"{i + 1} {n}" for i, n in enumerate(dataset.categories))
    by_id: dict[int, ImageEntry] = {}
    names: set[str] = set()
    for entry in dataset.images:
        where = f"{src}: image id {entry.id} ({entry.file_name})"
        if entry.id in by_id:
            found.append(f"{where}: duplicate image id")
        by_id[entry.id] = entry
        if entry.file_name in names:
            found.append(f"{where}: file name used by another image")
        names.add(entry.file_name)
        if check_files:
            if dataset.root is None:
                found.append(f"{where}: the dataset has no folder to find images in")
            elif not (Path(dataset.root) / entry.file_name).is_file():
                found.append(
                    f"{where}: image file {Path(dataset.root) / entry.file_name} is missing"
                )
    ann_ids: set[int] = set()
    for a in dataset.annotations:
        where = f"{src}: annotation id {a.id} (image id {a.image_id})"
        if a.id in ann_ids:
            found.append(f"{where}: duplicate annotation id")
        ann_ids.add(a.id)
        if not 1 <= a.category_id <= len(dataset.categories):
            found.append(f"{where}: unknown category_id {a.category_id} (expected {known})")
        found.extend(_orientation_problems(a, where))
        entry = by_id.get(a.image_id)
        if entry is None:
            found.append(f"{where}: no image with id {a.image_id}")
            continue
        x, y, w, h = a.bbox
        if w <= 0 or h <= 0:
            found.append(f"{where}: bbox {list(a.bbox)} has non-positive width or height")
        elif (
            x < -BOX_SLACK_PX
            or y < -BOX_SLACK_PX
            or x + w > entry.width + BOX_SLACK_PX
            or y + h > entry.height + BOX_SLACK_PX
        ):
            found.append(
                f"{where}: bbox {list(a.bbox)} lies outside the {entry.width}x{entry.height}"
                f" image {entry.file_name}"
            )
        if a.rbox is not None and not (
            0 <= a.rbox.cx <= entry.width and 0 <= a.rbox.cy <= entry.height
        ):
            found.append(
                f"{where}: rbox centre ({a.rbox.cx:g}, {a.rbox.cy:g}) lies outside the"
                f" {entry.width}x{entry.height} image {entry.file_name}"
            )
    return found


def _direction_agrees(angle: float, direction: int) -> bool:
    # files keep angles to 0.001°: one rounded onto a class boundary may be either neighbour's
    return any(direction_of_angle(angle + d) == direction for d in (-1e-3, 0.0, 1e-3))


def _orientation_problems(a: Annotation, where: str) -> list[str]:
    if a.direction is None:
        return []
    if not 0 <= a.direction < NUM_DIRECTIONS:
        return [f"{where}: bad direction {a.direction} (expected 0, 1, 2 or 3, or none)"]
    if a.angle is None:
        return []
    if not _direction_agrees(a.angle, a.direction):
        return [
            f"{where}: angle {a.angle:g}° means direction {direction_of_angle(a.angle)}"
            f" but direction is {a.direction}"
        ]
    if (
        a.rbox is not None
        and a.rbox.w > a.rbox.h
        and axial_difference(a.angle, a.rbox.angle) > ANGLE_SLACK_DEG
    ):
        return [f"{where}: angle {a.angle:g}° but the rbox lies at {a.rbox.angle:g}°"]
    return []


def parse_categories(raw: Any, source: str) -> tuple[tuple[str, ...], list[str]]:
    """The part names of a ``categories`` list (ids 1..N, in id order) and its problems.
    Without the list, the paper's three parts."""
    if raw is None:
        return CATEGORIES, []
    if not isinstance(raw, list) or not raw:
        return CATEGORIES, [f"{source}: expected a non-empty list under 'categories'"]
    found: list[str] = []
    by_id: dict[int, str] = {}
    for index, item in enumerate(raw):
        cid = item.get("id") if isinstance(item, dict) else None
        name = item.get("name") if isinstance(item, dict) else None
        if not is_int(cid) or not isinstance(name, str) or not name.strip():
            found.append(
                f"{source}: categories[{index}]: expected {{'id': integer, 'name': non-empty"
                f" string}} (got {item!r})"
            )
        elif cid in by_id:
            found.append(f"{source}: categories[{index}]: id {cid} used twice")
        else:
            by_id[cid] = name
    if found:
        return CATEGORIES, found
    ids = sorted(by_id)
    if ids != list(range(1, len(ids) + 1)):
        found.append(
            f"{source}: category ids must be 1..{len(ids)} (got {ids}; `sorter-dataset import"
            " --format coco` renumbers them)"
        )
    names = tuple(by_id[i] for i in ids)
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        found.append(f"{source}: category name(s) {', '.join(map(repr, repeated))} used twice")
    return names, found
