"""DOTA text labels.

One ``.txt`` per image in ``labelTxt/`` (or ``labelTxt-v1.5`` ...) beside ``images/``, or beside
the images themselves; a folder whose subfolders each hold that layout gives one split per
subfolder. A line is ``x1 y1 x2 y2 x3 y3 x4 y4 category difficult`` in pixels (``difficult``
0 or 1, optional); ``imagesource:...`` and ``gsd:...`` header lines are skipped. The category
is a name, so the catalogue is ``--names`` or the names the labels use, sorted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sorter_gui.fileio import read_text
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.formats.labels import (
    LabelError,
    SourceImage,
    SourceLabel,
    SourceSet,
    image_size,
    images_in,
    number,
    where,
)
from sorter_gui.vision.formats.rbox import RBox
from sorter_gui.vision.formats.writing import export_images, label_corners


def label_folder(folder: Path) -> Path | None:
    found = sorted(p for p in folder.glob("labelTxt*") if p.is_dir())
    return found[0] if found else None


def read_dota(source: Path) -> SourceSet:
    found = SourceSet("dota")
    if label_folder(source) is None and not list(source.glob("*.txt")):
        for sub in sorted(p for p in source.iterdir() if p.is_dir()):
            if label_folder(sub) is not None:
                found.splits[sub.name] = _read_folder(sub, found)
        if found.splits:
            return found
    found.splits[None] = _read_folder(source, found)
    return found


def _read_folder(folder: Path, found: SourceSet) -> list[SourceImage]:
    labels_dir = label_folder(folder) or folder
    image_dir = folder / "images" if (folder / "images").is_dir() else folder
    images = {p.stem: p for p in images_in(image_dir, recursive=False)}
    out = []
    for txt in sorted(labels_dir.glob("*.txt")):
        image = images.pop(txt.stem, None)
        if image is None:
            found.problems.append(f"{txt}: missing image (no image {txt.stem}.* in {image_dir})")
            continue
        out.append(_image(image, txt, found))
    for stem in sorted(images):
        out.append(_image(images[stem], None, found))
    return [image for image in out if image is not None]


def _image(path: Path, txt: Path | None, found: SourceSet) -> SourceImage | None:
    size = image_size(path)
    if size is None:
        found.problems.append(f"{path}: cannot be read as an image")
        return None
    labels = _read_labels(txt, found) if txt is not None else []
    return SourceImage(path, size[0], size[1], labels, str(txt or path))


def _read_labels(txt: Path, found: SourceSet) -> list[SourceLabel]:
    try:
        lines = read_text(txt, "label file", LabelError).splitlines()
    except LabelError as exc:
        found.problems.append(str(exc))
        return []
    labels = []
    for line_no, line in enumerate(lines, start=1):
        tokens = line.split()
        if not tokens or (len(tokens) == 1 and ":" in tokens[0]):
            continue  # blank, or a header line such as imagesource:GoogleEarth / gsd:0.15
        at = where(txt, line_no)
        coords = [number(t) for t in tokens[:8]]
        if len(tokens) not in (9, 10) or any(c is None for c in coords):
            found.problems.append(
                f"{at}: malformed line {line.strip()!r} (expected 'x1 y1 x2 y2 x3 y3 x4 y4"
                " category difficult', 8 pixel coordinates, a name and 0 or 1)"
            )
            continue
        if len(tokens) == 10 and tokens[9] not in ("0", "1"):
            found.problems.append(f"{at}: difficult must be 0 or 1 (got {tokens[9]!r})")
            continue
        try:
            rbox = RBox.from_points(np.array(coords, dtype=np.float64).reshape(4, 2))
        except ValueError:
            found.problems.append(f"{at}: the corners lie on one line")
            continue
        labels.append(
            SourceLabel(tokens[8], at, rbox=rbox, difficult=len(tokens) == 10 and tokens[9] == "1")
        )
    return labels


def write_dota(datasets: dict[str | None, CocoDataset], out: Path) -> list[str]:
    unoriented = 0
    for split, dataset in datasets.items():
        folder = out / split if split else out
        names = export_images(dataset, folder / "images")
        by_image = dataset.annotations_by_image()
        (folder / "labelTxt").mkdir(parents=True, exist_ok=True)
        for entry in dataset.images:
            lines = []
            for a in by_image.get(entry.id, []):
                corners, oriented = label_corners(a)
                unoriented += not oriented
                xy = " ".join(f"{v:.3f}" for v in corners.reshape(-1))
                name = dataset.categories[a.category].replace(" ", "-")
                lines.append(f"{xy} {name} {int(a.difficult)}\n")
            txt = folder / "labelTxt" / names[entry.id].with_suffix(".txt").name
            txt.write_text("".join(lines), encoding="utf-8")
    notes = []
    if unoriented:
        notes.append(
            f"{unoriented} labels carry no direction; DOTA cannot say so, they are written as"
            " axis-aligned rectangles"
        )
    spaced = [n for n in next(iter(datasets.values())).categories if " " in n]
    if spaced:
        notes.append(f"DOTA names have no spaces: {', '.join(spaced)} written with '-' for ' '")
    return notes
