"""The project's dataset format: COCO JSON with a direction (and optional angle) per annotation.

A dataset is a folder holding ``annotations.json`` and the images it names (``file_name`` is
relative to the folder). Per annotation: ``category_id`` (1-based COCO ids: 1 stabilivolt,
2 drcode, 3 inductance), ``bbox`` ``[x, y, w, h]`` in pixels (axis-aligned, as in the paper),
``direction`` 0..3 and ``angle`` in degrees, counter-clockwise on screen, when known.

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

from sorter_gui.fileio import atomic_write_bytes, atomic_write_json
from sorter_gui.vision.detection import CATEGORIES, NUM_DIRECTIONS, direction_of_angle

log = logging.getLogger(__name__)

ANNOTATIONS_FILE = "annotations.json"
#: COCO category id (1-based) for each entry of ``CATEGORIES``.
CATEGORY_IDS: tuple[int, ...] = tuple(range(1, len(CATEGORIES) + 1))
#: How far (px) a box may stick out of its image before it counts as outside (rounding slack).
BOX_SLACK_PX = 0.5
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


class DatasetError(ValueError):
    """A dataset that cannot be used. ``problems`` lists every problem found (the message shows
    the first few)."""

    def __init__(self, problems: Sequence[str] | str) -> None:
        self.problems: list[str] = [problems] if isinstance(problems, str) else list(problems)
        shown = self.problems[:5]
        more = len(self.problems) - len(shown)
        text = "\n".join(shown) + (f"\n(and {more} more problems)" if more > 0 else "")
        super().__init__(text)


def coco_categories() -> list[dict[str, Any]]:
    return [
        {"id": cid, "name": name, "supercategory": "component"}
        for cid, name in zip(CATEGORY_IDS, CATEGORIES, strict=True)
    ]


@dataclass(frozen=True)
class ImageEntry:
    id: int
    file_name: str
    width: int
    height: int


@dataclass(frozen=True)
class Annotation:
    """One labelled part. ``bbox`` is COCO ``(x, y, w, h)`` in pixels."""

    id: int
    image_id: int
    category_id: int
    bbox: tuple[float, float, float, float]
    direction: int
    angle: float | None = None

    @property
    def category(self) -> int:
        """0-based index into ``CATEGORIES`` (as in ``Detection.category``)."""
        return self.category_id - 1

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
    int64 0..3; ``angles`` (N,) float32 degrees CCW on screen, NaN where unknown.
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
        directions: Sequence[int] | np.ndarray,
        angles: Sequence[float | None] | np.ndarray | None = None,
    ) -> Sample:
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
            directions=np.asarray(directions, dtype=np.int64).reshape(-1),
            angles=angle_arr,
        )

    def __len__(self) -> int:
        return len(self.boxes_xyxy)


@dataclass
class CocoDataset:
    """Images + annotations. ``root`` is the folder the image file names are relative to."""

    images: list[ImageEntry] = field(default_factory=list)
    annotations: list[Annotation] = field(default_factory=list)
    root: Path | None = None
    info: dict[str, Any] = field(default_factory=dict)

    # ----------------------------------------------------------------- files
    @classmethod
    def load(
        cls, directory: str | Path, *, validate: bool = True, check_files: bool = True
    ) -> CocoDataset:
        """Read ``directory/annotations.json`` (or a path to the JSON file itself)."""
        path = Path(directory)
        json_path = path if path.suffix.lower() == ".json" else path / ANNOTATIONS_FILE
        if not json_path.is_file():
            raise DatasetError(f"{json_path}: annotation file not found")
        try:
            data = json.loads(json_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise DatasetError(
                f"{json_path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
            ) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise DatasetError(f"{json_path}: cannot read: {exc}") from None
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
                "direction": a.direction,
            }
            if a.angle is not None:
                item["angle"] = round(float(a.angle), 3)
            anns.append(item)
        return {
            "info": dict(self.info),
            "images": [
                {"id": e.id, "file_name": e.file_name, "width": e.width, "height": e.height}
                for e in self.images
            ],
            "annotations": anns,
            "categories": coco_categories(),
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
        problems.extend(_check_categories(data.get("categories"), source))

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
            bbox, angle = raw.get("bbox"), raw.get("angle")
            if not _is_int(ann_id):
                bad.append("'id' must be an integer")
            if not _is_int(image_id):
                bad.append("'image_id' must be an integer")
            if not _is_int(category_id):
                bad.append(f"'category_id' must be an integer 1..{len(CATEGORIES)}")
            if "direction" not in raw:
                bad.append("'direction' is missing (expected 0..3)")
            elif not _is_int(direction):
                bad.append(f"'direction' must be an integer 0..3 (got {direction!r})")
            if (
                not isinstance(bbox, list | tuple)
                or len(bbox) != 4
                or not all(_is_number(v) for v in bbox)
            ):
                bad.append(f"'bbox' must be [x, y, w, h], four finite numbers (got {bbox!r})")
            if angle is not None and not _is_number(angle):
                bad.append(f"'angle' must be a finite number of degrees (got {angle!r})")
            if bad:
                problems.append(f"{where}: " + "; ".join(bad))
                continue
            annotations.append(
                Annotation(
                    id=int(ann_id),  # type: ignore[arg-type]
                    image_id=int(image_id),  # type: ignore[arg-type]
                    category_id=int(category_id),  # type: ignore[arg-type]
                    bbox=tuple(float(v) for v in bbox),  # type: ignore[arg-type, union-attr]
                    direction=int(direction),  # type: ignore[arg-type]
                    angle=None if angle is None else float(angle),
                )
            )
        if problems:
            raise DatasetError(problems)
        info = data.get("info") if isinstance(data.get("info"), dict) else {}
        return cls(images, annotations, Path(root) if root is not None else None, dict(info))

    # ------------------------------------------------------------ validation
    def problems(self, *, check_files: bool = True, source: str | None = None) -> list[str]:
        """Every content problem (duplicate ids, dangling image ids, unknown category, bad
        direction, box outside its image, angle disagreeing with direction, missing files)."""
        src = source or (str(Path(self.root) / ANNOTATIONS_FILE) if self.root else "dataset")
        found: list[str] = []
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
            if a.category_id not in CATEGORY_IDS:
                known = ", ".join(f"{i} {n}" for i, n in zip(CATEGORY_IDS, CATEGORIES, strict=True))
                found.append(f"{where}: unknown category_id {a.category_id} (expected {known})")
            if not 0 <= a.direction < NUM_DIRECTIONS:
                found.append(f"{where}: bad direction {a.direction} (expected 0, 1, 2 or 3)")
            elif a.angle is not None and direction_of_angle(a.angle) != a.direction:
                found.append(
                    f"{where}: angle {a.angle:g}° means direction {direction_of_angle(a.angle)}"
                    f" but direction is {a.direction}"
                )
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
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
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
        ``bbox`` xywh, ``direction`` and optional ``angle``); ids are assigned in order."""
        image_id = max((e.id for e in self.images), default=0) + 1
        entry = ImageEntry(image_id, file_name, int(width), int(height))
        self.images.append(entry)
        next_id = max((a.id for a in self.annotations), default=0) + 1
        for offset, label in enumerate(labels):
            category_id = (
                int(label["category_id"]) if "category_id" in label else int(label["category"]) + 1
            )
            angle = label.get("angle")
            self.annotations.append(
                Annotation(
                    id=next_id + offset,
                    image_id=image_id,
                    category_id=category_id,
                    bbox=tuple(float(v) for v in label["bbox"]),  # type: ignore[arg-type]
                    direction=int(label["direction"]),
                    angle=None if angle is None else float(angle),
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


def _check_categories(categories: Any, source: str) -> list[str]:
    """A ``categories`` list, when present, must agree with the project's ids and names."""
    if categories is None:
        return []
    if not isinstance(categories, list):
        return [f"{source}: expected a list under 'categories'"]
    expected = dict(zip(CATEGORY_IDS, CATEGORIES, strict=True))
    found = []
    for index, item in enumerate(categories):
        if not isinstance(item, dict):
            found.append(f"{source}: categories[{index}]: expected an object")
            continue
        cid, name = item.get("id"), item.get("name")
        if cid not in expected or expected[cid] != name:
            known = ", ".join(f"{i} {n}" for i, n in expected.items())
            found.append(
                f"{source}: categories[{index}]: unknown category {cid!r} {name!r}"
                f" (expected {known})"
            )
    return found


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
