"""Copy-paste synthesis: more training tables from a few labelled photos.

Each labelled part of the source dataset is cut out (its box and estimated foreground mask,
:mod:`sorter_gui.vision.cutouts`) and pasted at any angle, with scale jitter, touching and
overlapping other parts, on the engineer's backgrounds: captured empty-table frames when a
folder of them is given, else the source photos with their parts inpainted away. Clutter that
is no part (the simulator's strangers, passed in as a :data:`ClutterSource`) is laid among them
unlabelled, and each finished image gets camera-like variation
(:mod:`sorter_gui.vision.photometric`). The result is a dataset folder in the project's format
(the source's parts, in its order), so ``sorter-train`` takes it as one more ``--data``.

Image ``i`` of a set written with seed ``S`` depends only on (source, backgrounds, options, S,
i): the same call writes the same files.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sorter_gui.fileio import IMAGE_SUFFIXES
from sorter_gui.vision.cutouts import Cutout, cut_dataset, remove_parts
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset, DatasetError, write_image
from sorter_gui.vision.paste_scene import ClutterSource, PasteOptions, paste_table
from sorter_gui.vision.photometric import CameraLook, Photometric

log = logging.getLogger(__name__)

__all__ = ["ClutterSource", "CopyPasteOptions", "load_backgrounds", "write_paste_dataset"]

#: Photos whose parts cover more than this share are not used as backgrounds (inpainting
#: a crowded table leaves a smear), unless no photo is clearer.
MAX_REMOVED_SHARE = 0.3
PART_GAIN = (0.85, 1.15)  # each pasted part's own brightness, with photometric variation


@dataclass(frozen=True)
class CopyPasteOptions:
    paste: PasteOptions = field(default_factory=PasteOptions)
    photometric: Photometric | None = field(default_factory=Photometric)


def _read_image(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(f"{path}: cannot be read as an image")
    return image


def load_backgrounds(folder: str | Path) -> list[np.ndarray]:
    """The empty-table frames in ``folder`` (every image file, in name order)."""
    path = Path(folder)
    if not path.is_dir():
        raise DatasetError(f"--backgrounds {path}: not a folder (expected empty-table photos)")
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise DatasetError(
            f"--backgrounds {path}: holds no image files (expected {', '.join(IMAGE_SUFFIXES)})"
        )
    return [_read_image(p) for p in files]


def backgrounds_without_parts(
    dataset: CocoDataset, part_masks: dict[int, np.ndarray]
) -> list[np.ndarray]:
    """The photos of ``dataset`` with their parts inpainted away (the clearer ones)."""
    shares = {e.id: float(part_masks[e.id].mean()) for e in dataset.images}
    chosen = [e for e in dataset.images if shares[e.id] <= MAX_REMOVED_SHARE]
    if not chosen:
        ranked = sorted(dataset.images, key=lambda e: shares[e.id])
        chosen = ranked[: max(1, len(ranked) // 4)]
    return [remove_parts(dataset.read_image(e), part_masks[e.id]) for e in chosen]


def _part_counts(dataset: CocoDataset) -> list[int]:
    counts = [len(v) for v in dataset.annotations_by_image().values()]
    return [c for c in counts if c > 0] or [1]


def _background(rng: np.random.Generator, backgrounds: list[np.ndarray]) -> np.ndarray:
    """A background, turned a random quarter and mirrored at random (a table has no up)."""
    image = backgrounds[int(rng.integers(len(backgrounds)))]
    image = np.rot90(image, int(rng.integers(4)))
    if rng.random() < 0.5:
        image = image[:, ::-1]
    return np.ascontiguousarray(image)


def paste_image(
    index: int,
    seed: int,
    parts: list[Cutout],
    backgrounds: list[np.ndarray],
    counts: list[int],
    options: CopyPasteOptions,
    clutter: ClutterSource | None,
) -> tuple[np.ndarray, list[dict[str, Any]], int | None]:
    """Image ``index`` of the set: pixels, labels (``add_image`` form) and its JPEG quality
    (None: stored losslessly)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(index), 0xC0B7]))
    background = _background(rng, backgrounds)
    factor = float(rng.uniform(*options.paste.parts_factor))
    count = round(counts[int(rng.integers(len(counts)))] * factor)
    count = int(np.clip(count, 1, options.paste.max_parts))
    paste = options.paste
    if options.photometric is not None:
        paste = PasteOptions(**{**asdict(paste), "part_gain": PART_GAIN})
    image, labels = paste_table(background, parts, count, rng, paste, clutter)
    quality = None
    if options.photometric is not None:
        camera = CameraLook.draw(rng, options.photometric)
        image = camera.apply(image, rng)
        quality = camera.jpeg_quality
    written = []
    for label in labels:
        item: dict[str, Any] = {"category": label.category, "bbox": label.bbox}
        if label.angle is not None:
            item["angle"] = label.angle
        written.append(item)
    return image, written, quality


def write_paste_dataset(
    source: str | Path | CocoDataset,
    out_dir: str | Path,
    images: int,
    seed: int = 0,
    *,
    backgrounds: str | Path | None = None,
    options: CopyPasteOptions = CopyPasteOptions(),
    clutter: ClutterSource | None = None,
    clutter_name: str = "",
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> CocoDataset:
    """Write ``images`` pasted tables made from ``source``'s labelled photos into
    ``out_dir`` (``annotations.json`` last, so a folder without it is no dataset)."""
    if images < 1:
        raise ValueError(f"images must be at least 1 (got {images})")
    dataset = source if isinstance(source, CocoDataset) else CocoDataset.load(source)
    out = Path(out_dir)
    if dataset.root is not None and out.resolve() == Path(dataset.root).resolve():
        raise ValueError(f"--out {out}: is the source dataset's folder; give another")
    if (out / ANNOTATIONS_FILE).exists() and not force:
        raise ValueError(f"{out} already holds a dataset (pass --force to replace it)")
    if not dataset.annotations:
        raise DatasetError(f"{dataset.root}: the dataset has no labelled parts to cut out")
    started = time.perf_counter()
    report = cut_dataset(dataset)
    if not report.cutouts:
        raise DatasetError(
            f"{dataset.root}: none of its {len(dataset.annotations)} labelled parts could be cut"
            " out (each touches the image's edge, is under 6 pixels or lies on a blank patch)"
        )
    if backgrounds is not None:
        tables = load_backgrounds(backgrounds)
        background_kind = f"folder {backgrounds}"
    else:
        tables = backgrounds_without_parts(dataset, report.part_masks)
        background_kind = "source photos, parts removed"
    counts = _part_counts(dataset)
    out.mkdir(parents=True, exist_ok=True)
    methods = {m: sum(c.method == m for c in report.cutouts) for m in ("grabcut", "colour", "box")}
    result = CocoDataset(
        root=out,
        categories=dataset.categories,
        info={
            "generator": "sorter_gui.vision.copy_paste",
            "source": str(dataset.root),
            "seed": int(seed),
            "images": int(images),
            "backgrounds": background_kind,
            "background_count": len(tables),
            "cutouts": len(report.cutouts),
            "cutout_masks": methods,
            "parts_left_out": report.skipped,
            "clutter": clutter_name or ("none" if clutter is None else "given"),
            "photometric": options.photometric is not None,
            "paste": asdict(options.paste),
        },
    )
    for index in range(images):
        image, labels, quality = paste_image(
            index, seed, report.cutouts, tables, counts, options, clutter
        )
        name = f"paste_{index:05d}.{'png' if quality is None else 'jpg'}"
        write_image(out / name, image, jpeg_quality=quality or 95)
        result.add_image(name, image.shape[1], image.shape[0], labels)
        if progress is not None:
            progress(index + 1, images)
    result.save(out)
    log.info(
        "wrote %d pasted images (%d parts) to %s in %.1f s",
        images,
        len(result.annotations),
        out,
        time.perf_counter() - started,
    )
    return result
