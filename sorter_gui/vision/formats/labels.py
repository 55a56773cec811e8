"""The neutral form every reader produces, and the checks every format shares.

A reader turns its files into a :class:`SourceSet`: images (their file, size and labels, each
label naming the file and line it came from), the part names the source declares, and every
problem it found. :func:`finish_label` then applies one rule to all formats: an axis-aligned
box must lie inside its image (0.5 px slack); an oriented box or polygon may reach past the
edge (a part cut by the edge) as long as its centre is inside, and its ``bbox`` is its extent
clipped to the image (the visible extent).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2

from sorter_gui.fileio import is_image_file
from sorter_gui.vision.dataset import BOX_SLACK_PX, DatasetError
from sorter_gui.vision.formats.rbox import RBox

#: Image files the readers pick up (what OpenCV decodes).


class LabelError(DatasetError):
    """Label files that cannot be imported; ``problems`` holds one line per problem, each
    starting with ``file:line:`` (or ``file:`` where no line applies)."""


@dataclass(frozen=True)
class SourceLabel:
    """One labelled part as a source file gives it (pixels)."""

    category: str
    where: str  # "file:line" for messages
    bbox: tuple[float, float, float, float] | None = None  # axis-aligned x, y, w, h
    rbox: RBox | None = None
    angle: float | None = None  # an angle without an oriented box (our own COCO)
    direction: int | None = None
    difficult: bool = False
    hint: str = ""  # added to a problem's message (e.g. the format's coordinate convention)


@dataclass
class SourceImage:
    """An image and its labels. ``data`` holds the encoded image where the source embeds it
    (labelme's ``imageData``) and the file is absent."""

    path: Path
    width: int
    height: int
    labels: list[SourceLabel]
    where: str
    data: bytes | None = None


@dataclass
class SourceSet:
    """What a reader found. ``splits`` maps a split name (``None`` for a single dataset) to
    its images; ``categories`` is the catalogue the source declares (``None`` where labels
    name their parts and the catalogue is whatever they use)."""

    format: str
    splits: dict[str | None, list[SourceImage]] = field(default_factory=dict)
    categories: list[str] | None = None
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def images(self) -> Iterable[SourceImage]:
        for images in self.splits.values():
            yield from images


def where(path: Path | str, line: int | None = None) -> str:
    return f"{path}:{line}" if line is not None else str(path)


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) as ``CocoDataset.read_image`` will see it (EXIF orientation applied),
    or ``None`` when the file cannot be decoded."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        return None
    return int(image.shape[1]), int(image.shape[0])


def find_image(name: str, search: Sequence[Path]) -> Path | None:
    """The file ``name`` (a path from a label file, maybe with Windows separators) under the
    first folder of ``search`` that has it, by its path and then by its bare file name."""
    clean = name.replace("\\", "/")
    candidate = Path(clean)
    if candidate.is_absolute() and candidate.is_file():
        return candidate
    for folder in search:
        for option in (folder / clean, folder / candidate.name):
            if option.is_file():
                return option
    return None


def images_in(folder: Path, *, recursive: bool = True) -> list[Path]:
    pattern = "**/*" if recursive else "*"
    return sorted(p for p in folder.glob(pattern) if p.is_file() and is_image_file(p))


def number(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def finish_label(label: SourceLabel, width: int, height: int) -> tuple[dict[str, Any] | None, str]:
    """The label as ``CocoDataset.add_image`` takes it (``category`` still a name), or
    ``None`` and the problem."""
    done, problem = _finish(label, width, height)
    return done, (problem + label.hint if problem else "")


def _finish(label: SourceLabel, width: int, height: int) -> tuple[dict[str, Any] | None, str]:
    size = f"{width}x{height}"
    if label.rbox is not None:
        r = label.rbox
        if r.w <= 0 or r.h <= 0:
            return None, f"{label.where}: the oriented box has no area ({r.w:g} x {r.h:g} px)"
        if not (0 <= r.cx <= width and 0 <= r.cy <= height):
            return None, (
                f"{label.where}: label outside the {size} image (oriented box centred at"
                f" {r.cx:.1f}, {r.cy:.1f})"
            )
        x0, y0, x1, y1 = r.extent_xyxy()
        if label.bbox is not None:  # a polygon's own extent, inside the rectangle's
            x0, y0 = label.bbox[0], label.bbox[1]
            x1, y1 = x0 + label.bbox[2], y0 + label.bbox[3]
        x0, y0 = max(x0, 0.0), max(y0, 0.0)
        x1, y1 = min(x1, float(width)), min(y1, float(height))
    elif label.bbox is not None:
        x0, y0, w, h = label.bbox
        x1, y1 = x0 + w, y0 + h
        if w <= 0 or h <= 0:
            return None, f"{label.where}: the box has no area ({w:g} x {h:g} px)"
        s = BOX_SLACK_PX
        if x0 < -s or y0 < -s or x1 > width + s or y1 > height + s:
            return None, (
                f"{label.where}: label outside the {size} image (box x {x0:.1f}..{x1:.1f},"
                f" y {y0:.1f}..{y1:.1f})"
            )
        x0, y0 = max(x0, 0.0), max(y0, 0.0)
        x1, y1 = min(x1, float(width)), min(y1, float(height))
    else:
        return None, f"{label.where}: the label has no box"
    if x1 - x0 <= 0 or y1 - y0 <= 0:
        return None, f"{label.where}: label outside the {size} image"
    out: dict[str, Any] = {
        "category": label.category,
        "bbox": (x0, y0, x1 - x0, y1 - y0),
        "rbox": label.rbox,
        "angle": label.angle,
        "direction": label.direction,
        "difficult": label.difficult,
    }
    return out, ""


def resolve_categories(found: SourceSet, names: Sequence[str] | None) -> list[str]:
    """The catalogue: ``names`` where given, else what the source declares, else the names
    its labels use, sorted. Labels naming another part are problems of ``found``."""
    if names:
        catalogue = list(names)
    elif found.categories is not None:
        catalogue = list(found.categories)
    else:
        catalogue = sorted({lab.category for img in found.images() for lab in img.labels})
    known = set(catalogue)
    expected = ", ".join(catalogue) if len(catalogue) <= 12 else f"{len(catalogue)} names"
    for image in found.images():
        for lab in image.labels:
            if lab.category not in known:
                found.problems.append(
                    f"{lab.where}: unknown part {lab.category!r} (expected one of {expected})"
                )
    return catalogue


def split_names(values: Sequence[str] | None) -> list[str] | None:
    """``--names a b`` and ``--names a,b`` alike."""
    if not values:
        return None
    return [n.strip() for v in values for n in v.split(",") if n.strip()]
