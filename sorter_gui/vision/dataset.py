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
import shutil
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sorter_gui.fileio import IMAGE_SUFFIXES, atomic_write_bytes, atomic_write_json, read_text
from sorter_gui.vision.dataset_checks import content_problems, parse_categories, parse_coco
from sorter_gui.vision.dataset_records import (
    ANGLE_SLACK_DEG,
    ANNOTATIONS_FILE,
    BOX_SLACK_PX,
    CATEGORY_IDS,
    Annotation,
    DatasetError,
    ImageEntry,
    Sample,
    coco_categories,
    make_annotation,
)
from sorter_gui.vision.detection import CATEGORIES
from sorter_gui.vision.formats.rbox import RBox

__all__ = [
    "ANGLE_SLACK_DEG",
    "ANNOTATIONS_FILE",
    "BOX_SLACK_PX",
    "CATEGORY_IDS",
    "Annotation",
    "CocoDataset",
    "DatasetError",
    "ImageEntry",
    "Sample",
    "coco_categories",
    "make_annotation",
    "parse_categories",
    "validate",
    "write_image",
]

log = logging.getLogger(__name__)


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
        images, annotations, categories, info = parse_coco(data, source)
        return cls(images, annotations, Path(root) if root is not None else None, info, categories)

    # ------------------------------------------------------------ validation
    def problems(self, *, check_files: bool = True, source: str | None = None) -> list[str]:
        """Every content problem (no or duplicate categories, duplicate ids, dangling image ids,
        unknown category, bad direction, box outside its image, angle disagreeing with direction
        or oriented box, missing files)."""
        return content_problems(self, check_files=check_files, source=source)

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


IMAGE_FORMATS = ("png", "jpg")  # the image files a dataset writer can write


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
