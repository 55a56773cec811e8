"""The project's dataset format: COCO JSON with a direction, angle and oriented box per
annotation where they are known.

A dataset is a folder holding ``annotations.json`` and the images it names (``file_name`` is
relative to the folder). The dataset carries its own parts: ``categories`` lists ``{"id",
"name"}`` with ids 1..N (names in id order are :attr:`CocoDataset.categories`; without the list,
the paper's three, 1 stabilivolt, 2 drcode, 3 inductance). Per annotation:

- ``category_id`` 1..N; ``bbox`` ``[x, y, w, h]`` in pixels, axis-aligned: the box the detector
  trains on (for an oriented label, the visible extent of its oriented box);
- ``angle`` (optional): the part's long axis in degrees, counter-clockwise on screen (image v
  points down), undirected, in [0, 180);
- ``direction`` (optional): 0..3, the nearest of 0/45/90/135° (derived from ``angle`` when only
  the angle is given); absent for axis-aligned labels, whose direction nobody knows;
- ``rbox`` (optional): the oriented box ``[cx, cy, w, h, angle]`` (``w`` the long side, along
  ``angle``; see :mod:`sorter_gui.vision.formats.rbox`), kept so that oriented label formats
  round-trip; it gives ``angle`` when that is absent;
- ``difficult`` (optional, DOTA's flag): ``true`` for a part the labeller marked hard to see.

Loading validates; every problem names the file, the image or annotation and what was expected.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sorter_gui.domain.angles import axial_difference
from sorter_gui.fileio import atomic_write_bytes, atomic_write_json, read_text
from sorter_gui.vision.detection import CATEGORIES, NUM_DIRECTIONS, direction_of_angle
from sorter_gui.vision.formats.rbox import RBox

log = logging.getLogger(__name__)

ANNOTATIONS_FILE = "annotations.json"
#: COCO category id (1-based) for each entry of ``CATEGORIES`` (the default catalogue).
CATEGORY_IDS: tuple[int, ...] = tuple(range(1, len(CATEGORIES) + 1))
#: How far (px) a box may stick out of its image before it counts as outside (rounding slack).
BOX_SLACK_PX = 0.5
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
#: How far (degrees) an annotation's ``angle`` may differ from its ``rbox`` angle (rounding).
ANGLE_SLACK_DEG = 0.01


class DatasetError(ValueError):
    """A dataset that cannot be used. ``problems`` lists every problem found (the message shows
    the first few)."""

    def __init__(self, problems: Sequence[str] | str) -> None:
        self.problems: list[str] = [problems] if isinstance(problems, str) else list(problems)
        shown = self.problems[:5]
        more = len(self.problems) - len(shown)
        text = "\n".join(shown) + (f"\n(and {more} more problems)" if more > 0 else "")
        super().__init__(text)


def coco_categories(names: Sequence[str] = CATEGORIES) -> list[dict[str, Any]]:
    return [
        {"id": index + 1, "name": name, "supercategory": "component"}
        for index, name in enumerate(names)
    ]


@dataclass(frozen=True)
class ImageEntry:
    id: int
    file_name: str
    width: int
    height: int


@dataclass(frozen=True)
class Annotation:
    """One labelled part. ``bbox`` is COCO ``(x, y, w, h)`` in pixels; ``direction``, ``angle``
    and ``rbox`` are ``None`` where the label does not say (an axis-aligned label)."""

    id: int
    image_id: int
    category_id: int
    bbox: tuple[float, float, float, float]
    direction: int | None = None
    angle: float | None = None
    rbox: RBox | None = None
    difficult: bool = False

    @property
    def category(self) -> int:
        """0-based index into the dataset's ``categories`` (as in ``Detection.category``)."""
        return self.category_id - 1

    @property
    def oriented(self) -> bool:
        """The label says which way the part lies."""
        return self.direction is not None

    @property
    def box_xyxy(self) -> tuple[float, float, float, float]:
        x, y, w, h = self.bbox
        return (x, y, x + w, y + h)

    @property
    def area(self) -> float:
        return self.bbox[2] * self.bbox[3]


@dataclass(frozen=True)
class Sample:
    """One image and its labels as numpy arrays, what a training loop consumes.

    ``boxes_xyxy`` (N, 4) float32 px; ``categories`` (N,) int64, 0-based; ``directions`` (N,)
    int64 0..3, -1 where unknown; ``angles`` (N,) float32 degrees CCW on screen, NaN where
    unknown.
    """

    image_id: int
    image: np.ndarray
    boxes_xyxy: np.ndarray
    categories: np.ndarray
    directions: np.ndarray
    angles: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.boxes_xyxy)
        if self.boxes_xyxy.shape != (n, 4) or not (
            len(self.categories) == len(self.directions) == len(self.angles) == n
        ):
            raise ValueError("Sample: boxes (N, 4), categories, directions, angles must agree")

    @classmethod
    def from_labels(
        cls,
        image_id: int,
        image: np.ndarray,
        boxes_xyxy: Sequence[Sequence[float]] | np.ndarray,
        categories: Sequence[int] | np.ndarray,
        directions: Sequence[int | None] | np.ndarray,
        angles: Sequence[float | None] | np.ndarray | None = None,
    ) -> Sample:
        """``None`` in ``directions`` becomes -1 and in ``angles`` NaN (unknown)."""
        boxes = np.asarray(boxes_xyxy, dtype=np.float32).reshape(-1, 4)
        if angles is None:
            angle_arr = np.full(len(boxes), np.nan, dtype=np.float32)
        else:
            angle_arr = np.array(
                [np.nan if a is None else a for a in angles], dtype=np.float32
            ).reshape(-1)
        return cls(
            image_id=image_id,
            image=image,
            boxes_xyxy=boxes,
            categories=np.asarray(categories, dtype=np.int64).reshape(-1),
            directions=np.array(
                [-1 if d is None else d for d in directions], dtype=np.int64
            ).reshape(-1),
            angles=angle_arr,
        )

    def __len__(self) -> int:
        return len(self.boxes_xyxy)


@dataclass
class CocoDataset:
    """Images + annotations. ``root`` is the folder the image file names are relative to;
    ``categories`` the part names, in id order (``category_id`` ``i`` is
    ``categories[i - 1]``)."""

    images: list[ImageEntry] = field(default_factory=list)
    annotations: list[Annotation] = field(default_factory=list)
    root: Path | None = None
    info: dict[str, Any] = field(default_factory=dict)
    categories: tuple[str, ...] = CATEGORIES

    # ----------------------------------------------------------------- files
    @classmethod
    def load(
        cls, directory: str | Path, *, validate: bool = True, check_files: bool = True
    ) -> CocoDataset:
        """Read ``directory/annotations.json`` (or a path to the JSON file itself)."""
        path = Path(directory)
        json_path = path if path.suffix.lower() == ".json" else path / ANNOTATIONS_FILE
        text = read_text(json_path, "annotation file", DatasetError)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DatasetError(
                f"{json_path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
            ) from None
        dataset = cls.from_dict(data, source=str(json_path), root=json_path.parent)
        if validate:
            dataset.validate(check_files=check_files, source=str(json_path))
        return dataset

    def save(self, directory: str | Path | None = None) -> Path:
        """Write ``annotations.json`` atomically into ``directory`` (default: ``root``).

        Images that live under another root are copied next to it, so the folder is complete.
        """
        if directory is None and self.root is None:
            raise ValueError("CocoDataset.save: no directory given and the dataset has no root")
        target = Path(directory) if directory is not None else Path(self.root)  # type: ignore[arg-type]
        target.mkdir(parents=True, exist_ok=True)
        if self.root is not None and Path(self.root).resolve() != target.resolve():
            for entry in self.images:
                src = Path(self.root) / entry.file_name
                dst = target / entry.file_name
                if src.is_file() and not dst.exists():
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(src, dst)
        path = atomic_write_json(target / ANNOTATIONS_FILE, self.to_dict())
        self.root = target
        return path

    def to_dict(self) -> dict[str, Any]:
        anns = []
        for a in self.annotations:
            item: dict[str, Any] = {
                "id": a.id,
                "image_id": a.image_id,
                "category_id": a.category_id,
                "bbox": [round(float(v), 3) for v in a.bbox],
                "area": round(a.area, 3),
                "iscrowd": 0,
            }
            if a.direction is not None:
                item["direction"] = a.direction
            if a.angle is not None:
                item["angle"] = round(float(a.angle), 3)
            if a.rbox is not None:
                item["rbox"] = a.rbox.to_list()
            if a.difficult:
                item["difficult"] = True
            anns.append(item)
        return {
            "info": dict(self.info),
            "images": [
                {"id": e.id, "file_name": e.file_name, "width": e.width, "height": e.height}
                for e in self.images
            ],
            "annotations": anns,
            "categories": coco_categories(self.categories),
        }

    @classmethod
    def from_dict(
        cls, data: Any, *, source: str = ANNOTATIONS_FILE, root: str | Path | None = None
    ) -> CocoDataset:
        """Parse COCO JSON data; structural problems raise :class:`DatasetError`."""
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
            if not _is_int(image_id):
                bad.append("'id' must be an integer")
            if not isinstance(file_name, str) or not file_name:
                bad.append("'file_name' must be a non-empty string")
            for key, value in (("width", width), ("height", height)):
                if not _is_int(value) or value <= 0:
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
            if not _is_int(ann_id):
                bad.append("'id' must be an integer")
            if not _is_int(image_id):
                bad.append("'image_id' must be an integer")
            if not _is_int(category_id):
                bad.append(f"'category_id' must be an integer 1..{len(categories)}")
            if direction is not None and not _is_int(direction):
                bad.append(f"'direction' must be an integer 0..3 or absent (got {direction!r})")
            if (
                not isinstance(bbox, list | tuple)
                or len(bbox) != 4
                or not all(_is_number(v) for v in bbox)
            ):
                bad.append(f"'bbox' must be [x, y, w, h], four finite numbers (got {bbox!r})")
            if angle is not None and not _is_number(angle):
                bad.append(f"'angle' must be a finite number of degrees (got {angle!r})")
            if rbox is not None and (
                not isinstance(rbox, list | tuple)
                or len(rbox) != 5
                or not all(_is_number(v) for v in rbox)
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
        return cls(
            images, annotations, Path(root) if root is not None else None, dict(info), categories
        )

    # ------------------------------------------------------------ validation
    def problems(self, *, check_files: bool = True, source: str | None = None) -> list[str]:
        """Every content problem (no or duplicate categories, duplicate ids, dangling image ids,
        unknown category, bad direction, box outside its image, angle disagreeing with direction
        or oriented box, missing files)."""
        src = source or (str(Path(self.root) / ANNOTATIONS_FILE) if self.root else "dataset")
        found: list[str] = []
        if not self.categories:
            found.append(f"{src}: the dataset has no categories (expected 1 or more part names)")
        elif len(set(self.categories)) != len(self.categories):
            found.append(f"{src}: categories {list(self.categories)} repeat a name")
        known = ", ".join(f"{i + 1} {n}" for i, n in enumerate(self.categories))
        by_id: dict[int, ImageEntry] = {}
        names: set[str] = set()
        for entry in self.images:
            where = f"{src}: image id {entry.id} ({entry.file_name})"
            if entry.id in by_id:
                found.append(f"{where}: duplicate image id")
            by_id[entry.id] = entry
            if entry.file_name in names:
                found.append(f"{where}: file name used by another image")
            names.add(entry.file_name)
            if check_files:
                if self.root is None:
                    found.append(f"{where}: the dataset has no folder to find images in")
                elif not (Path(self.root) / entry.file_name).is_file():
                    found.append(
                        f"{where}: image file {Path(self.root) / entry.file_name} is missing"
                    )
        ann_ids: set[int] = set()
        for a in self.annotations:
            where = f"{src}: annotation id {a.id} (image id {a.image_id})"
            if a.id in ann_ids:
                found.append(f"{where}: duplicate annotation id")
            ann_ids.add(a.id)
            if not 1 <= a.category_id <= len(self.categories):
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

    def validate(self, *, check_files: bool = True, source: str | None = None) -> None:
        found = self.problems(check_files=check_files, source=source)
        if found:
            raise DatasetError(found)

    def check_image_files(self) -> list[str]:
        """Decode every image and compare its size with the entry (slow; for ``check``)."""
        found = []
        for entry in self.images:
            path = self.image_path(entry)
            # IMREAD_COLOR turns the image by its EXIF orientation, as read_image does
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                found.append(f"{path}: cannot be read as an image")
            elif image.shape[:2] != (entry.height, entry.width):
                found.append(
                    f"{path}: image is {image.shape[1]}x{image.shape[0]} but annotations say"
                    f" {entry.width}x{entry.height}"
                )
        return found

    # --------------------------------------------------------------- access
    def __len__(self) -> int:
        return len(self.images)

    def __getitem__(self, index: int) -> Sample:
        return self.sample(self.images[index])

    def __iter__(self) -> Iterator[Sample]:
        for entry in self.images:
            yield self.sample(entry)

    def _index(self) -> tuple[dict[int, ImageEntry], dict[int, list[Annotation]]]:
        """Look-up tables, rebuilt when the image or annotation lists have changed."""
        key = (id(self.images), len(self.images), id(self.annotations), len(self.annotations))
        cached = self.__dict__.get("_cached_index")
        if cached is None or cached[0] != key:
            by_image: dict[int, list[Annotation]] = {}
            for a in self.annotations:
                by_image.setdefault(a.image_id, []).append(a)
            cached = (key, {e.id: e for e in self.images}, by_image)
            self.__dict__["_cached_index"] = cached
        return cached[1], cached[2]

    def select(self, images: Sequence[ImageEntry]) -> CocoDataset:
        """These images and their annotations, same root, info and categories."""
        ids = {e.id for e in images}
        return CocoDataset(
            images=list(images),
            annotations=[a for a in self.annotations if a.image_id in ids],
            root=self.root,
            info=dict(self.info),
            categories=self.categories,
        )

    def image_by_id(self, image_id: int) -> ImageEntry:
        entry = self._index()[0].get(image_id)
        if entry is None:
            raise KeyError(f"no image with id {image_id}")
        return entry

    def annotations_for(self, image_id: int) -> list[Annotation]:
        return list(self._index()[1].get(image_id, ()))

    def annotations_by_image(self) -> dict[int, list[Annotation]]:
        grouped: dict[int, list[Annotation]] = {e.id: [] for e in self.images}
        for a in self.annotations:
            grouped.setdefault(a.image_id, []).append(a)
        return grouped

    def image_path(self, entry: ImageEntry | int) -> Path:
        if self.root is None:
            raise ValueError("the dataset has no root folder")
        if not isinstance(entry, ImageEntry):
            entry = self.image_by_id(entry)
        return Path(self.root) / entry.file_name

    def read_image(self, entry: ImageEntry | int) -> np.ndarray:
        """The image as (H, W, 3) BGR uint8."""
        path = self.image_path(entry)
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise DatasetError(f"{path}: cannot be read as an image")
        return image

    def sample(
        self, entry: ImageEntry | int, annotations: Sequence[Annotation] | None = None
    ) -> Sample:
        if not isinstance(entry, ImageEntry):
            entry = self.image_by_id(entry)
        anns = self.annotations_for(entry.id) if annotations is None else annotations
        return Sample.from_labels(
            entry.id,
            self.read_image(entry),
            [a.box_xyxy for a in anns],
            [a.category for a in anns],
            [a.direction for a in anns],
            [a.angle for a in anns],
        )

    def add_image(
        self,
        file_name: str,
        width: int,
        height: int,
        labels: Sequence[Mapping[str, Any]] = (),
    ) -> ImageEntry:
        """Append an image and its labels (each with ``category`` 0-based or ``category_id``,
        ``bbox`` xywh, and optional ``direction``, ``angle``, ``rbox`` (an :class:`RBox` or
        ``[cx, cy, w, h, angle]``) and ``difficult``); ids are assigned in order."""
        image_id = max((e.id for e in self.images), default=0) + 1
        entry = ImageEntry(image_id, file_name, int(width), int(height))
        self.images.append(entry)
        next_id = max((a.id for a in self.annotations), default=0) + 1
        for offset, label in enumerate(labels):
            category_id = (
                int(label["category_id"]) if "category_id" in label else int(label["category"]) + 1
            )
            rbox = label.get("rbox")
            if rbox is not None and not isinstance(rbox, RBox):
                rbox = RBox.make(*rbox)
            self.annotations.append(
                make_annotation(
                    next_id + offset,
                    image_id,
                    category_id,
                    label["bbox"],
                    direction=label.get("direction"),
                    angle=label.get("angle"),
                    rbox=rbox,
                    difficult=bool(label.get("difficult", False)),
                )
            )
        return entry


def validate(dataset: CocoDataset, *, check_files: bool = True) -> None:
    """Raise :class:`DatasetError` listing every problem of ``dataset``."""
    dataset.validate(check_files=check_files)


def write_image(path: str | Path, image: np.ndarray, *, jpeg_quality: int = 95) -> Path:
    """Encode ``image`` by the file's suffix and write it atomically."""
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise ValueError(f"{target}: unsupported image type (expected one of {IMAGE_SUFFIXES})")
    params: list[int] = []
    if suffix in (".jpg", ".jpeg"):
        params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]
    elif suffix == ".png":
        params = [cv2.IMWRITE_PNG_COMPRESSION, 1]
    ok, encoded = cv2.imencode(suffix, image, params)
    if not ok:
        raise ValueError(f"{target}: OpenCV could not encode the image")
    return atomic_write_bytes(target, encoded.tobytes())


def make_annotation(
    ann_id: int,
    image_id: int,
    category_id: int,
    bbox: Sequence[float],
    *,
    direction: int | None = None,
    angle: float | None = None,
    rbox: RBox | None = None,
    difficult: bool = False,
) -> Annotation:
    """An annotation with what its labels imply filled in: the angle from the oriented box,
    the direction from the angle."""
    if angle is None and rbox is not None:
        angle = rbox.angle
    if direction is None and angle is not None:
        direction = direction_of_angle(float(angle))
    return Annotation(
        id=int(ann_id),
        image_id=int(image_id),
        category_id=int(category_id),
        bbox=tuple(float(v) for v in bbox),  # type: ignore[arg-type]
        direction=None if direction is None else int(direction),
        angle=None if angle is None else float(angle),
        rbox=rbox,
        difficult=bool(difficult),
    )


def _orientation_problems(a: Annotation, where: str) -> list[str]:
    if a.direction is None:
        return []
    if not 0 <= a.direction < NUM_DIRECTIONS:
        return [f"{where}: bad direction {a.direction} (expected 0, 1, 2 or 3, or none)"]
    if a.angle is None:
        return []
    if direction_of_angle(a.angle) != a.direction:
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
        if not _is_int(cid) or not isinstance(name, str) or not name.strip():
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


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
