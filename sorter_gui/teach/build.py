"""From labelled captures to the project's dataset format, and to and from other tools' formats.

Only images marked complete ("every part labelled") go into a dataset: an image with an
unlabelled part would teach the detector that the part is background. The complete images are
split three ways: a test split training never sees (each image's place there fixed by a seeded
hash of its name, so it stays a test image as more photos are added), then a validation split
that chooses the checkpoint and its operating point, and the rest to train on.

Images are hard-linked into the dataset folders where the file system allows (else copied), so a
dataset is a plain folder ``sorter-dataset check`` and ``sorter-train`` accept.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from sorter_gui.domain.angles import DIRECTION_DEGREES
from sorter_gui.teach.captures import CapturedFrame, CaptureFolder
from sorter_gui.teach.labels import ImageLabels, LabelBox, LabelStore
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.formats.convert import export_labels, import_labels
from sorter_gui.vision.formats.rbox import RBox, rbox_for_bbox


class BuildError(ValueError):
    """Labels that cannot make a dataset; the message says what to do."""


#: the share of the complete images kept as the test split (scored, never trained or selected on)
TEST_FRACTION = 0.2


@dataclass(frozen=True)
class BuiltData:
    train: Path
    val: Path
    train_images: int
    val_images: int
    boxes: int
    parts: tuple[str, ...]
    test: Path | None = None
    test_images: int = 0


def complete_frames(
    folder: CaptureFolder, store: LabelStore
) -> list[tuple[CapturedFrame, ImageLabels]]:
    out = []
    for frame in folder.frames():
        labels = store.load(frame.image, frame.width, frame.height)
        if labels.complete:
            out.append((frame, labels))
    return out


def _label(box: LabelBox, parts: Sequence[str], width: int, height: int) -> dict:
    x0, y0, x1, y1 = box.rbox.extent_xyxy()
    x0, y0 = max(0.0, x0), max(0.0, y0)
    x1, y1 = min(float(width), x1), min(float(height), y1)
    label: dict = {"category": parts.index(box.part), "bbox": (x0, y0, x1 - x0, y1 - y0)}
    if box.oriented:
        label["rbox"] = box.rbox
    return label


def to_dataset(
    items: Sequence[tuple[CapturedFrame, ImageLabels]], parts: Sequence[str], root: Path
) -> CocoDataset:
    """One dataset (``root``: the captures folder) of these labelled frames."""
    problems = []
    for frame, labels in items:
        for b in labels.boxes:
            if b.part not in parts:
                problems.append(
                    f"{frame.image}: box {b.id} is a {b.part!r}, which is not in the catalogue"
                    f" [{', '.join(parts)}]"
                )
            elif not (0 <= b.rbox.cx <= frame.width and 0 <= b.rbox.cy <= frame.height):
                problems.append(f"{frame.image}: box {b.id}'s centre lies outside the image")
    if problems:
        raise BuildError("; ".join(problems[:3]) + (" ..." if len(problems) > 3 else ""))
    dataset = CocoDataset(root=root, categories=tuple(parts), info={"made_by": "teach"})
    for frame, labels in items:
        dataset.add_image(
            frame.image,
            frame.width,
            frame.height,
            [_label(b, parts, frame.width, frame.height) for b in labels.boxes],
        )
    dataset.validate(check_files=True)
    return dataset


def split(
    items: Sequence[tuple[CapturedFrame, ImageLabels]], val_fraction: float = 0.2
) -> tuple[list, list]:
    """Every k-th image (in capture order) held out, at least one each side."""
    if len(items) < 2:
        raise BuildError(
            f"{len(items)} image(s) marked complete: at least 2 are needed (one to train on,"
            " one held out to validate); label more and mark them complete"
        )
    n_val = min(len(items) - 1, max(1, round(len(items) * val_fraction)))
    step = len(items) / n_val
    val_index = {min(len(items) - 1, int(step * (i + 0.5))) for i in range(n_val)}
    train = [it for i, it in enumerate(items) if i not in val_index]
    val = [it for i, it in enumerate(items) if i in val_index]
    return train, val


def _test_key(name: str, seed: int) -> float:
    """A name's place in [0, 1): the same for the same name and seed, whatever else is there."""
    digest = hashlib.sha256(f"{seed}:{name}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2**64


def split_test(
    items: Sequence[tuple[CapturedFrame, ImageLabels]],
    fraction: float = TEST_FRACTION,
    seed: int = 0,
) -> tuple[list, list]:
    """(test, rest): the images whose seeded name hash falls below ``fraction`` (at least one,
    and at least two left for training and validation)."""
    if len(items) < 3:
        raise BuildError(
            f"{len(items)} image(s) marked complete: at least 3 are needed (one to train on, one"
            " to choose the checkpoint, one kept apart to test); label more and mark them"
            " complete"
        )
    keys = [_test_key(frame.image, seed) for frame, _ in items]
    order = sorted(range(len(items)), key=keys.__getitem__)
    wanted = sum(k < fraction for k in keys)
    chosen = set(order[: min(len(items) - 2, max(1, wanted))])
    test = [it for i, it in enumerate(items) if i in chosen]
    rest = [it for i, it in enumerate(items) if i not in chosen]
    return test, rest


def write_dataset(dataset: CocoDataset, out: Path) -> Path:
    """Link (or copy) the images into ``out`` and write its ``annotations.json``."""
    source = Path(dataset.root)  # type: ignore[arg-type]
    for entry in dataset.images:
        target = out / entry.file_name
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.exists():
            continue
        try:
            os.link(source / entry.file_name, target)
        except OSError:
            shutil.copy2(source / entry.file_name, target)
    dataset.root = out
    return dataset.save(out)


def build_datasets(
    folder: CaptureFolder,
    store: LabelStore,
    parts: Sequence[str],
    out: Path,
    val_fraction: float = 0.2,
    test_fraction: float = TEST_FRACTION,
    seed: int = 0,
) -> BuiltData:
    """``out/test`` (kept apart: training never sees it), ``out/val`` and ``out/train`` from
    the complete images."""
    items = complete_frames(folder, store)
    if not parts:
        raise BuildError("the catalogue has no parts: add the parts to teach first")
    test_items, rest = split_test(items, test_fraction, seed)
    train_items, val_items = split(rest, val_fraction)
    root = folder.project.captures
    train = to_dataset(train_items, parts, root)
    val = to_dataset(val_items, parts, root)
    test = to_dataset(test_items, parts, root)
    write_dataset(train, out / "train")
    write_dataset(val, out / "val")
    write_dataset(test, out / "test")
    return BuiltData(
        out / "train",
        out / "val",
        len(train.images),
        len(val.images),
        len(train.annotations) + len(val.annotations) + len(test.annotations),
        tuple(parts),
        out / "test",
        len(test.images),
    )


# --- other tools' formats --------------------------------------------------------------------


def export_project(
    folder: CaptureFolder, store: LabelStore, parts: Sequence[str], fmt: str, out: Path
) -> list[str]:
    """The complete images in another tool's format (``sorter-dataset export``'s formats)."""
    items = complete_frames(folder, store)
    if not items:
        raise BuildError("no image is marked complete: nothing to export")
    dataset = to_dataset(items, parts, folder.project.captures)
    with tempfile.TemporaryDirectory(prefix=".export-", dir=folder.project.root) as tmp:
        write_dataset(dataset, Path(tmp) / "data")
        return export_labels(Path(tmp) / "data", fmt, out)


@dataclass(frozen=True)
class Imported:
    images: int
    boxes: int
    parts: tuple[str, ...]  # every part the imported labels use, in the source's order


def import_into_project(
    source: Path, fmt: str, folder: CaptureFolder, store: LabelStore
) -> Imported:
    """Read labels from another tool (``sorter-dataset import``'s formats) and add their
    images to the captures, each marked complete, every box as the tool drew it."""
    folder.project.root.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".import-", dir=folder.project.root) as tmp:
        report = import_labels(source, Path(tmp) / "data", fmt=fmt)
        images = boxes = 0
        parts: list[str] = []
        seen: set[str] = set()  # a format may list one image in two splits (YOLO's val: train)
        for split_name, dataset in report.datasets.items():
            for name in dataset.categories:
                if name not in parts:
                    parts.append(name)
            for entry in dataset.images:
                digest = hashlib.sha256(dataset.image_path(entry).read_bytes()).hexdigest()
                if digest in seen:
                    continue
                seen.add(digest)
                frame = folder.add_file(
                    dataset.image_path(entry),
                    {"imported_from": str(source), "format": report.format, "split": split_name},
                )
                found = []
                for i, a in enumerate(dataset.annotations_for(entry.id)):
                    found.append(_imported_box(i + 1, dataset.categories[a.category], a))
                store.save(
                    ImageLabels(frame.image, frame.width, frame.height, tuple(found), True),
                    durable=True,
                )
                images += 1
                boxes += len(found)
    return Imported(images, boxes, tuple(parts))


def _imported_box(box_id: int, part: str, a) -> LabelBox:  # a: vision.dataset.Annotation
    if a.rbox is not None:
        return LabelBox(box_id, part, a.rbox)
    x, y, w, h = a.bbox
    if a.angle is not None or a.direction is not None:
        angle = a.angle if a.angle is not None else DIRECTION_DEGREES[a.direction]
        return LabelBox(box_id, part, rbox_for_bbox(a.bbox, angle))
    return LabelBox(box_id, part, RBox.make(x + w / 2, y + h / 2, w, h, 0.0), oriented=False)
