"""COCO JSON: the project's own, and as CVAT and Label Studio export it.

The source is a JSON file, a folder with ``annotations.json`` (ours), a folder whose subfolders
each hold one (a split each), or a folder with ``annotations/*.json`` (CVAT: one split per
``instances_<split>.json``). Images are looked for beside the JSON, in its parent, in
``images/`` under either, and in ``--images`` folders, by path and then by file name.
Category ids may be any integers (Label Studio starts at 0); they are renumbered 1..N in id
order. ``iscrowd`` regions are skipped.

Per annotation, in order of precedence:

- ``rbox`` / ``angle`` / ``direction`` (our own keys) are kept as they are;
- CVAT's ``attributes.rotation``: ``bbox`` is the box before rotation, turned by ``rotation``
  degrees clockwise on screen about its centre. CVAT writes ``rotation: 0.0`` on every box, so
  a file's boxes are oriented only when at least one of them is turned; otherwise they are
  axis-aligned;
- a ``segmentation`` polygon: oriented by its minimum-area rectangle (``bbox`` kept);
- a plain ``bbox``: axis-aligned, no direction (Label Studio's COCO export turns a rotated box
  into its axis-aligned extent and drops the angle: use its JSON export for angles).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sorter_gui.fileio import atomic_write_json, is_number
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset, ImageEntry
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
from sorter_gui.vision.formats.writing import export_images


def is_coco(data: Any) -> bool:
    return isinstance(data, dict) and isinstance(data.get("images"), list) and "annotations" in data


def coco_files(source: Path) -> dict[str | None, Path]:
    """The JSON file of each split under ``source``."""
    if source.is_file():
        return {None: source}
    if (source / ANNOTATIONS_FILE).is_file():
        return {None: source / ANNOTATIONS_FILE}
    subs = {
        p.name: p / ANNOTATIONS_FILE
        for p in sorted(source.iterdir())
        if p.is_dir() and (p / ANNOTATIONS_FILE).is_file()
    }
    if subs:
        return subs  # type: ignore[return-value]
    listed = sorted((source / "annotations").glob("*.json")) or sorted(source.glob("*.json"))
    if len(listed) == 1:
        return {None: listed[0]}
    return {p.stem.removeprefix("instances_"): p for p in listed}


def read_coco(source: Path, image_dirs: Sequence[Path] = ()) -> SourceSet:
    found = SourceSet("coco")
    files = coco_files(source)
    if not files:
        found.problems.append(f"{source}: no COCO JSON file found")
    for split, path in files.items():
        try:
            data = load_json(path)
        except LabelError as exc:
            found.problems.extend(exc.problems)
            continue
        folders = [path.parent, path.parent.parent]
        search = [*folders, *(f / "images" for f in folders), *image_dirs]
        found.splits[split] = _read_file(path, data, found, search)
    return found


def _read_file(path: Path, data: Any, found: SourceSet, search: list[Path]) -> list[SourceImage]:
    if not is_coco(data) or not isinstance(data.get("annotations"), list):
        found.problems.append(f"{path}:1: expected a COCO object with 'images' and 'annotations'")
        return []
    names = _categories(path, data.get("categories"), found)
    if names is None:
        return []
    if found.categories is None:
        found.categories = list(names.values())
    elif found.categories != list(names.values()):
        found.problems.append(
            f"{path}: categories {list(names.values())} differ from another split's"
            f" {found.categories}"
        )
        return []
    images: dict[Any, SourceImage] = {}
    declared = set()
    for raw in data["images"]:
        image = _image(path, raw, found, search)
        if image is not None:
            images[raw["id"]] = image
        if isinstance(raw, dict) and isinstance(raw.get("id"), int):
            declared.add(raw["id"])
    anns = data["annotations"]
    turned = any(
        isinstance(a, dict)
        and isinstance(a.get("attributes"), dict)
        and is_number(a["attributes"].get("rotation"))
        and a["attributes"]["rotation"] % 360 != 0
        for a in anns
    )
    crowds = 0
    for raw in anns:
        at = where(path, line_of(raw))
        if not isinstance(raw, dict):
            found.problems.append(f"{at}: an annotation must be an object")
            continue
        if raw.get("iscrowd"):
            crowds += 1
            continue
        if not all(isinstance(raw.get(k), int) for k in ("image_id", "category_id")):
            found.problems.append(f"{at}: 'image_id' and 'category_id' must be integers")
            continue
        image = images.get(raw["image_id"])
        if image is None:
            if raw.get("image_id") not in declared:
                found.problems.append(f"{at}: no image with id {raw.get('image_id')!r}")
            continue
        if raw.get("category_id") not in names:
            found.problems.append(
                f"{at}: unknown category_id {raw.get('category_id')!r} (the file's categories:"
                f" {', '.join(f'{k} {v}' for k, v in names.items())})"
            )
            continue
        label = _label(raw, names[raw["category_id"]], at, turned, found)
        if label is not None:
            image.labels.append(label)
    if crowds:
        found.notes.append(f"{path}: skipped {crowds} crowd regions (iscrowd 1)")
    return list(images.values())


def _categories(path: Path, raw: Any, found: SourceSet) -> dict[Any, str] | None:
    at = where(path, line_of(raw, 1))
    if not isinstance(raw, list) or not raw:
        found.problems.append(f"{at}: expected a non-empty list under 'categories'")
        return None
    names: dict[Any, str] = {}
    for item in raw:
        cid = item.get("id") if isinstance(item, dict) else None
        name = item.get("name") if isinstance(item, dict) else None
        if not isinstance(cid, int) or isinstance(cid, bool) or not isinstance(name, str):
            found.problems.append(
                f"{where(path, line_of(item, 1))}: a category needs an integer 'id' and a 'name'"
            )
            return None
        if cid in names or name in names.values():
            found.problems.append(f"{where(path, line_of(item))}: category {cid} {name!r} repeats")
            return None
        names[cid] = name
    return dict(sorted(names.items()))


def _image(path: Path, raw: Any, found: SourceSet, search: list[Path]) -> SourceImage | None:
    at = where(path, line_of(raw))
    if (
        not isinstance(raw, dict)
        or not isinstance(raw.get("file_name"), str)
        or not isinstance(raw.get("id"), int)
    ):
        found.problems.append(f"{at}: an image needs 'id', 'file_name', 'width' and 'height'")
        return None
    file = find_image(raw["file_name"], search)
    if file is None:
        found.problems.append(f"{at}: missing image {raw['file_name']}")
        return None
    size = image_size(file)
    if size is None:
        found.problems.append(f"{file}: cannot be read as an image")
        return None
    stated = (raw.get("width"), raw.get("height"))
    if stated != (None, None) and stated != size:
        found.problems.append(
            f"{at}: width x height {stated[0]}x{stated[1]} but {file} is {size[0]}x{size[1]}"
        )
        return None
    return SourceImage(file, size[0], size[1], [], str(path))


def _label(raw: dict, name: str, at: str, turned: bool, found: SourceSet) -> SourceLabel | None:
    bbox = raw.get("bbox")
    if not isinstance(bbox, list) or len(bbox) != 4 or not all(map(is_number, bbox)):
        found.problems.append(f"{at}: 'bbox' must be [x, y, w, h] (got {bbox!r})")
        return None
    x, y, w, h = (float(v) for v in bbox)
    ours = {k: raw.get(k) for k in ("rbox", "angle", "direction")}
    if any(v is not None for v in ours.values()):
        rbox = ours["rbox"]
        if rbox is not None and (
            not isinstance(rbox, list) or len(rbox) != 5 or not all(map(is_number, rbox))
        ):
            found.problems.append(f"{at}: 'rbox' must be [cx, cy, w, h, angle] (got {rbox!r})")
            return None
        angle, direction = ours["angle"], ours["direction"]
        if (angle is not None and not is_number(angle)) or (
            direction is not None and direction not in (0, 1, 2, 3)
        ):
            found.problems.append(f"{at}: 'angle' must be degrees and 'direction' 0..3")
            return None
        return SourceLabel(
            name,
            at,
            bbox=(x, y, w, h),
            rbox=None if rbox is None else RBox.make(*rbox),
            angle=angle,
            direction=direction,
            difficult=bool(raw.get("difficult", False)),
        )
    attributes = raw.get("attributes") if isinstance(raw.get("attributes"), dict) else {}
    rotation = attributes.get("rotation")
    if turned and is_number(rotation):
        # CVAT: clockwise on screen about the centre; ours is counter-clockwise
        return SourceLabel(name, at, rbox=RBox.make(x + w / 2, y + h / 2, w, h, -rotation))
    polygon = _polygon(raw.get("segmentation"))
    if polygon is not None:
        try:
            return SourceLabel(name, at, bbox=(x, y, w, h), rbox=RBox.from_points(polygon))
        except ValueError:
            pass  # a degenerate outline: keep the box
    return SourceLabel(name, at, bbox=(x, y, w, h))


def _polygon(segmentation: Any) -> np.ndarray | None:
    """All points of a polygon segmentation (a list of flat ``[x1, y1, x2, y2, ...]``)."""
    if not isinstance(segmentation, list) or not segmentation:
        return None
    flat = [v for part in segmentation if isinstance(part, list) for v in part]
    if len(flat) < 6 or len(flat) % 2 or not all(map(is_number, flat)):
        return None
    return np.asarray(flat, dtype=np.float64).reshape(-1, 2)


def write_coco(datasets: dict[str | None, CocoDataset], out: Path) -> list[str]:
    """Our own layout (``annotations.json`` + ``images/``; one folder per split), each
    oriented box also as a 4-corner ``segmentation`` polygon for tools that read those."""
    for split, dataset in datasets.items():
        folder = out / split if split else out
        names = export_images(dataset, folder / "images")
        copy = CocoDataset(
            images=[
                ImageEntry(e.id, f"images/{names[e.id].as_posix()}", e.width, e.height)
                for e in dataset.images
            ],
            annotations=list(dataset.annotations),
            info=dict(dataset.info),
            categories=dataset.categories,
        )
        document = copy.to_dict()
        for item, a in zip(document["annotations"], copy.annotations, strict=True):
            item["segmentation"] = (
                [[round(float(v), 3) for v in a.rbox.corners().reshape(-1)]] if a.rbox else []
            )
        atomic_write_json(folder / ANNOTATIONS_FILE, document)
    return []
