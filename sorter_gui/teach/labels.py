"""Labels of captured frames: oriented boxes per image, one small JSON file per image.

Each edit in the label editor rewrites its image's file at once (the whole file, through a
temporary file and a rename), so a crash or a kill at any moment leaves either the file before
the edit or the file after it, never a torn one, and loses nothing the editor showed as done.
``PROJECT/captures/labels/<image stem>.json``::

    {"version": 1, "image": "images/cap_...png", "width": 2448, "height": 2050,
     "complete": false,                       # "every part in this image is labelled"
     "prelabel": {"detector": "classic"},     # the model that pre-labelled it, if any
     "boxes": [{"id": 1, "part": "drcode", "rbox": [cx, cy, w, h, angle],
                "oriented": true, "source": "manual", "accepted": true}, ...]}

``rbox`` follows :mod:`sorter_gui.vision.formats.rbox` (w the long side along ``angle``,
degrees CCW on screen, [0, 180)); the direction follows the angle. ``oriented`` is false for a
box imported without an angle (its direction is unknown until someone turns it).
``source`` is ``manual`` or ``model`` (a pre-label); a pre-label is ``accepted`` once the
engineer accepts or fixes it.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from sorter_gui.domain.angles import direction_of_angle
from sorter_gui.fileio import read_text_if_exists
from sorter_gui.vision.formats.rbox import RBox

VERSION = 1


class LabelFileError(ValueError):
    """A label file that cannot be read; the message names the file and what was expected."""


@dataclass(frozen=True)
class LabelBox:
    id: int
    part: str
    rbox: RBox
    oriented: bool = True
    source: str = "manual"
    accepted: bool = True
    score: float | None = None

    @property
    def direction(self) -> int | None:
        return direction_of_angle(self.rbox.angle) if self.oriented else None

    @property
    def pending(self) -> bool:
        """A pre-label nobody has accepted or fixed yet."""
        return self.source == "model" and not self.accepted

    def to_json(self) -> dict[str, Any]:
        # a box is written with every edit of its image; it is immutable, so once is enough
        cached = self.__dict__.get("_json")
        if cached is None:
            cached = self._make_json()
            object.__setattr__(self, "_json", cached)
        return cached

    def _make_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "id": self.id,
            "part": self.part,
            "rbox": self.rbox.to_list(3),
            "oriented": self.oriented,
            "source": self.source,
            "accepted": self.accepted,
        }
        if self.score is not None:
            out["score"] = round(float(self.score), 4)
        return out


@dataclass(frozen=True)
class ImageLabels:
    image: str  # file name relative to the captures folder
    width: int
    height: int
    boxes: tuple[LabelBox, ...] = ()
    complete: bool = False
    prelabel: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def box(self, box_id: int) -> LabelBox | None:
        return next((b for b in self.boxes if b.id == box_id), None)

    @property
    def next_id(self) -> int:
        return max((b.id for b in self.boxes), default=0) + 1

    @property
    def pending(self) -> int:
        return sum(b.pending for b in self.boxes)

    def changed(self, changes: Mapping[int, LabelBox | None]) -> ImageLabels:
        """Boxes replaced, added (a new id) or removed (``None``), order kept."""
        kept = []
        for b in self.boxes:
            if b.id in changes:
                if changes[b.id] is not None:
                    kept.append(changes[b.id])
            else:
                kept.append(b)
        known = {b.id for b in self.boxes}
        kept += [b for i, b in changes.items() if i not in known and b is not None]
        return replace(self, boxes=tuple(kept))  # type: ignore[arg-type]

    def to_json(self) -> dict[str, Any]:
        return {
            "version": VERSION,
            "image": self.image,
            "width": self.width,
            "height": self.height,
            "complete": self.complete,
            "prelabel": self.prelabel,
            "boxes": [b.to_json() for b in self.boxes],
            **self.extra,
        }


def parse_labels(data: Any, source: str) -> ImageLabels:
    if not isinstance(data, dict) or data.get("version") != VERSION:
        raise LabelFileError(f"{source}: expected a label file of version {VERSION}")
    try:
        boxes = []
        for i, raw in enumerate(data["boxes"]):
            cx, cy, w, h, angle = (float(v) for v in raw["rbox"])
            if not (w > 0 and h > 0):
                raise ValueError(f"boxes[{i}]: rbox sides must be positive")
            boxes.append(
                LabelBox(
                    id=int(raw["id"]),
                    part=str(raw["part"]),
                    rbox=RBox.make(cx, cy, w, h, angle),
                    oriented=bool(raw.get("oriented", True)),
                    source=str(raw.get("source", "manual")),
                    accepted=bool(raw.get("accepted", True)),
                    score=None if raw.get("score") is None else float(raw["score"]),
                )
            )
        known = {"version", "image", "width", "height", "complete", "prelabel", "boxes"}
        return ImageLabels(
            image=str(data["image"]),
            width=int(data["width"]),
            height=int(data["height"]),
            boxes=tuple(boxes),
            complete=bool(data.get("complete", False)),
            prelabel=data.get("prelabel"),
            extra={k: v for k, v in data.items() if k not in known},
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise LabelFileError(f"{source}: not a usable label file ({exc})") from None


class LabelStore:
    """The label files of one captures folder."""

    def __init__(self, captures: Path) -> None:
        self.captures = captures
        self.folder = captures / "labels"

    def path_for(self, image: str) -> Path:
        return self.folder / (Path(image).stem + ".json")

    def load(self, image: str, width: int, height: int) -> ImageLabels:
        """The image's labels; none yet is an empty, incomplete set."""
        path = self.path_for(image)
        text = read_text_if_exists(path, "label file", LabelFileError)
        if text is None:
            return ImageLabels(image, width, height)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise LabelFileError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
        return parse_labels(data, str(path))

    def save(self, labels: ImageLabels, durable: bool = False) -> Path:
        """Write the whole file through a temporary file and a rename (``durable``: fsync
        too, which survives a power cut as well as a crash; a crash of the program alone
        cannot tear a renamed file either way)."""
        return write_atomic(self.path_for(labels.image), labels.to_json(), durable)

    def labelled(self) -> list[str]:
        """Image stems that have a label file."""
        if not self.folder.is_dir():
            return []
        return sorted(p.stem for p in self.folder.glob("*.json") if not p.name.startswith("."))

    def rename_part(self, old: str, new: str, images: Iterable[str]) -> int:
        """Rename a part in every label file; returns the number of boxes renamed."""
        return self._rewrite(images, lambda b: replace(b, part=new) if b.part == old else b)

    def remove_part(self, name: str, images: Iterable[str]) -> int:
        """Delete a part's boxes from every label file; returns how many were deleted."""
        return self._rewrite(images, lambda b: None if b.part == name else b)

    def count_part(self, name: str, images: Iterable[str]) -> int:
        return sum(b.part == name for image in images for b in self._load_existing(image).boxes)

    def _load_existing(self, image: str) -> ImageLabels:
        return self.load(image, 1, 1)

    def _rewrite(self, images: Iterable[str], edit: Any) -> int:
        touched = 0
        for image in images:
            if not self.path_for(image).is_file():
                continue
            labels = self._load_existing(image)
            boxes = []
            for b in labels.boxes:
                new = edit(b)
                touched += new is not b
                if new is not None:
                    boxes.append(new)
            if len(boxes) != len(labels.boxes) or any(
                a is not b for a, b in zip(boxes, labels.boxes, strict=False)
            ):
                self.save(replace(labels, boxes=tuple(boxes)), durable=True)
        return touched


def write_atomic(path: Path, obj: Any, durable: bool = False) -> Path:
    if not path.parent.is_dir():
        path.parent.mkdir(parents=True, exist_ok=True)
    data = (json.dumps(obj, separators=(",", ":")) + "\n").encode("utf-8")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            if durable:
                handle.flush()
                os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
