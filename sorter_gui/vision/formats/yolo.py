"""Ultralytics YOLO (detect) and YOLO-OBB label folders.

One ``.txt`` per image, found by replacing the last ``/images/`` of the image's path with
``/labels/`` (so a flat folder keeps them beside the images); no file or an empty one is an
image without parts. A line is ``class cx cy w h`` (detect; an axis-aligned box, no direction),
``class x1 y1 x2 y2 x3 y3 x4 y4`` (OBB; corners in any order, the long side gives the angle), or,
for detect, a segment polygon ``class x1 y1 ... xn yn`` (oriented by its minimum-area
rectangle). Coordinates are fractions of the image's width (x) and height (y).

``data.yaml``: ``path`` (the root; relative to the YAML's folder, or absent for that folder),
``train`` / ``val`` / ``test`` (a folder of images, a ``.txt`` list of images, or a list of
either; a missing ``../x`` is also tried as ``x``, as Ultralytics does), ``names`` (a list, or a
mapping ``index: name``). A flat folder of images and labels takes its names from ``--names``
or a ``classes.txt``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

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

SPLITS = ("train", "val", "test")
YAML_NAMES = ("data.yaml", "dataset.yaml", "data.yml", "dataset.yml")


def find_yaml(folder: Path) -> Path | None:
    for name in YAML_NAMES:
        if (folder / name).is_file():
            return folder / name
    found = sorted(folder.glob("*.yaml")) + sorted(folder.glob("*.yml"))
    return found[0] if len(found) == 1 else None


def label_path(image: Path) -> Path:
    parts = list(image.parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "images":
            parts[i] = "labels"
            break
    return Path(*parts).with_suffix(".txt")


def read_yolo(source: Path, *, obb: bool, names: Sequence[str] | None) -> SourceSet:
    """``source``: a data.yaml, a folder holding one, or a flat folder of images + labels."""
    found = SourceSet("yolo-obb" if obb else "yolo")
    config = source if source.is_file() else find_yaml(source)
    if config is None:
        catalogue = list(names) if names else _classes_txt(source, found)
        if catalogue is not None:
            found.categories = catalogue
            found.splits[None] = _read_images(images_in(source), found, obb, catalogue)
        return found
    catalogue, splits = _read_config(config, found, names)
    if catalogue is None:
        return found
    found.categories = catalogue
    for split, images in splits.items():
        found.splits[split] = _read_images(images, found, obb, catalogue)
    return found


def _classes_txt(folder: Path, found: SourceSet) -> list[str] | None:
    for candidate in (folder / "classes.txt", folder / "labels" / "classes.txt"):
        if candidate.is_file():
            names = [ln.strip() for ln in candidate.read_text(encoding="utf-8").splitlines()]
            return [n for n in names if n]
    found.problems.append(
        f"{folder}: no data.yaml and no classes.txt: pass the part names with --names"
    )
    return None


def _key_lines(text: str) -> dict[str, int]:
    """Line (1-based) of each top-level key of a YAML mapping."""
    try:
        node = yaml.compose(text)
    except yaml.YAMLError:
        return {}
    if not isinstance(node, yaml.MappingNode):
        return {}
    return {str(k.value): k.start_mark.line + 1 for k, _ in node.value}


def _read_config(
    config: Path, found: SourceSet, names_arg: Sequence[str] | None
) -> tuple[list[str] | None, dict[str, list[Path]]]:
    try:
        text = read_text(config, "dataset config", LabelError)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        found.problems.append(f"{config}{line}: not valid YAML ({getattr(exc, 'problem', exc)})")
        return None, {}
    except LabelError as exc:
        found.problems.append(str(exc))
        return None, {}
    if not isinstance(data, dict):
        found.problems.append(f"{config}:1: expected a mapping with train, val and names")
        return None, {}
    lines = _key_lines(text)
    names = _names(data.get("names"), where(config, lines.get("names", 1)), found)
    if names is not None and names_arg and list(names_arg) != names:
        found.problems.append(
            f"{where(config, lines.get('names'))}: names {names} differ from --names"
            f" {list(names_arg)} (give one of them)"
        )
        return None, {}
    names = names if names is not None else (list(names_arg) if names_arg else None)
    if names is None:
        if "names" not in data:
            found.problems.append(
                f"{config}: no 'names' (the part names in class-index order): add them or pass"
                " --names"
            )
        return None, {}
    nc = data.get("nc")
    if nc is not None and nc != len(names):
        found.problems.append(
            f"{where(config, lines.get('nc'))}: nc is {nc!r} but names has {len(names)} entries"
        )
    root_text = data.get("path")
    root = config.parent
    if root_text is not None:
        root = Path(str(root_text))
        if not root.is_absolute():
            root = config.parent / root if (config.parent / root).exists() else Path.cwd() / root
        if not root.is_dir():
            found.problems.append(f"{where(config, lines.get('path'))}: path {root} not found")
            return None, {}
    splits: dict[str, list[Path]] = {}
    for split in SPLITS:
        entry = data.get(split)
        if entry is None:
            continue
        images = _split_images(entry, root, where(config, lines.get(split)), found)
        if images is not None:
            splits[split] = images
    if not splits and not found.problems:
        found.problems.append(f"{config}: no train, val or test images named")
    return names, splits


def _names(raw: Any, at: str, found: SourceSet) -> list[str] | None:
    if raw is None:
        return None
    if isinstance(raw, list) and raw and all(isinstance(n, str | int) for n in raw):
        return [str(n) for n in raw]
    if isinstance(raw, dict) and raw:
        try:
            indexed = {int(k): str(v) for k, v in raw.items()}
        except (TypeError, ValueError):
            indexed = {}
        if sorted(indexed) == list(range(len(raw))):
            return [indexed[i] for i in range(len(raw))]
    found.problems.append(
        f"{at}: names must be a list of part names or a mapping 0: name, 1: name, ... (got {raw!r})"
    )
    return None


def _split_images(entry: Any, root: Path, at: str, found: SourceSet) -> list[Path] | None:
    entries = entry if isinstance(entry, list) else [entry]
    images: list[Path] = []
    for item in entries:
        if not isinstance(item, str):
            found.problems.append(f"{at}: expected a folder or a .txt list (got {item!r})")
            return None
        path = Path(item) if Path(item).is_absolute() else root / item
        if not path.exists() and item.startswith("../"):
            path = root / item[3:]
        if path.is_dir():
            images += images_in(path)
            _orphan_labels(path, found)
        elif path.is_file() and path.suffix.lower() == ".txt":
            images += _list_file(path, root, found)
        else:
            found.problems.append(f"{at}: {path} not found")
            return None
    return list(dict.fromkeys(images))  # an image listed twice is imported once


def _list_file(path: Path, root: Path, found: SourceSet) -> list[Path]:
    images = []
    for number_, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        name = line.strip()
        if not name:
            continue
        candidates = [Path(name)] if Path(name).is_absolute() else [path.parent / name, root / name]
        hit = next((c for c in candidates if c.is_file()), None)
        if hit is None:
            found.problems.append(f"{path}:{number_}: missing image {name}")
        else:
            images.append(hit)
    return images


def _orphan_labels(image_dir: Path, found: SourceSet) -> None:
    labels = label_path(image_dir / "x.png").parent
    if labels == image_dir or not labels.is_dir():
        return
    stems = {label_path(p).with_suffix("") for p in images_in(image_dir)}
    for txt in sorted(labels.rglob("*.txt")):
        if txt.with_suffix("") not in stems and txt.name != "classes.txt":
            found.problems.append(f"{txt}: missing image (no image {txt.stem}.* in {image_dir})")


def _read_images(
    paths: list[Path], found: SourceSet, obb: bool, names: list[str]
) -> list[SourceImage]:
    images = []
    for path in paths:
        size = image_size(path)
        if size is None:
            found.problems.append(f"{path}: cannot be read as an image")
            continue
        txt = label_path(path)
        labels = _read_labels(txt, size, found, obb, names) if txt.is_file() else []
        images.append(SourceImage(path, size[0], size[1], labels, str(txt)))
    return images


def _read_labels(
    txt: Path, size: tuple[int, int], found: SourceSet, obb: bool, names: list[str]
) -> list[SourceLabel]:
    try:
        lines = read_text(txt, "label file", LabelError).splitlines()
    except LabelError as exc:
        found.problems.append(str(exc))
        return []
    w, h = size
    labels = []
    for line_no, line in enumerate(lines, start=1):
        tokens = line.split()
        if not tokens:
            continue
        at = where(txt, line_no)
        values = [number(t) for t in tokens]
        if any(v is None for v in values):
            found.problems.append(f"{at}: malformed line {line.strip()!r} (expected numbers)")
            continue
        cls = values[0]
        n = len(values) - 1
        if obb and n != 8:
            found.problems.append(
                f"{at}: expected 'class x1 y1 x2 y2 x3 y3 x4 y4' (9 values), got {n + 1}"
            )
            continue
        if not obb and n != 4 and (n < 6 or n % 2):
            found.problems.append(
                f"{at}: expected 'class cx cy w h' (5 values) or a polygon 'class x1 y1 x2 y2"
                f" ...', got {n + 1} values"
            )
            continue
        if cls != int(cls) or not 0 <= cls < len(names):  # type: ignore[operator]
            found.problems.append(
                f"{at}: unknown class index {tokens[0]} (names 0..{len(names) - 1}:"
                f" {', '.join(names)})"
            )
            continue
        coords = np.array(values[1:], dtype=np.float64)
        hint = (
            " (YOLO coordinates are fractions 0..1 of the image size)" if coords.max() > 2 else ""
        )
        name = names[int(cls)]  # type: ignore[arg-type]
        if n == 4:
            cx, cy, bw, bh = coords * [w, h, w, h]
            if bw <= 0 or bh <= 0:
                found.problems.append(f"{at}: box width and height must be positive")
                continue
            labels.append(SourceLabel(name, at, bbox=(cx - bw / 2, cy - bh / 2, bw, bh), hint=hint))
            continue
        pts = coords.reshape(-1, 2) * [w, h]
        try:
            rbox = RBox.from_points(pts)
        except ValueError:
            found.problems.append(f"{at}: the corners lie on one line")
            continue
        x0, y0 = pts.min(axis=0)
        x1, y1 = pts.max(axis=0)
        bbox = None if n == 8 else (float(x0), float(y0), float(x1 - x0), float(y1 - y0))
        labels.append(SourceLabel(name, at, bbox=bbox, rbox=rbox, hint=hint))
    return labels


# ------------------------------------------------------------------------- writing
def write_yolo(datasets: dict[str, CocoDataset], out: Path, *, obb: bool) -> list[str]:
    """Ultralytics layout under ``out``: images/<split>/, labels/<split>/, data.yaml."""
    notes: list[str] = []
    unoriented = clipped = 0
    names = next(iter(datasets.values())).categories
    for split, dataset in datasets.items():
        written = export_images(dataset, out / "images" / split)
        by_image = dataset.annotations_by_image()
        for entry in dataset.images:
            width, height = entry.width, entry.height
            lines = []
            for a in by_image.get(entry.id, []):
                if not obb:
                    x, y, bw, bh = a.bbox
                    values = [(x + bw / 2) / width, (y + bh / 2) / height, bw / width, bh / height]
                else:
                    corners, oriented = label_corners(a)
                    unoriented += not oriented
                    norm = corners / [width, height]
                    if (norm < 0).any() or (norm > 1).any():
                        clipped += 1
                    values = list(norm.clip(0.0, 1.0).reshape(-1))
                lines.append(f"{a.category} " + " ".join(f"{v:.6f}" for v in values))
            txt = out / "labels" / split / written[entry.id].with_suffix(".txt").name
            txt.parent.mkdir(parents=True, exist_ok=True)
            txt.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    config: dict[str, Any] = {}
    for split in datasets:
        config[split] = f"images/{split}"
    if "val" not in config:
        config["val"] = config.get("train", next(iter(config.values())))
        notes.append(f"data.yaml: val points at {config['val']} (there was no val split)")
    config["names"] = dict(enumerate(names))
    text = "# written by sorter-dataset export; the root is this file's folder\n"
    (out / "data.yaml").write_text(
        text + yaml.safe_dump(config, sort_keys=False, allow_unicode=True), encoding="utf-8"
    )
    if unoriented:
        notes.append(
            f"{unoriented} labels carry no direction; YOLO-OBB cannot say so, they are written"
            " as axis-aligned rectangles"
        )
    if clipped:
        notes.append(
            f"{clipped} oriented boxes reach past the image edge; their corners are clipped to"
            " 0..1 (Ultralytics refuses coordinates outside)"
        )
    return notes
