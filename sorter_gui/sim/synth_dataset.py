"""Synthetic datasets: images from the simulated cell's renderer with exact labels.

Image ``i`` of a dataset generated with seed ``S`` is ``synth_sample(sample_seed(S, i), w, h)``,
so the same (seed, count) always gives the same images, at any resolution the renderer
supports, and the work splits across processes without changing the result. The dataset's
categories are the renderer's ``catalogue`` option (the paper's three parts by default).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from sorter_gui.cli_common import default_workers
from sorter_gui.sim.synth import check_options, synth_sample
from sorter_gui.vision.dataset import IMAGE_FORMATS, CocoDataset, write_image

log = logging.getLogger(__name__)

__all__ = ["IMAGE_FORMATS", "default_workers", "sample_seed", "write_synth_dataset"]


def sample_seed(seed: int, index: int) -> int:
    """The renderer seed of image ``index`` of a dataset generated with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def _render(job: tuple[int, int, int, int, str, str, dict[str, Any]]) -> tuple[str, list[dict]]:
    """Render and write one image (runs in a worker process)."""
    index, seed, width, height, out_dir, fmt, options = job
    image, parts = synth_sample(sample_seed(seed, index), width, height, **options)
    if image.shape != (height, width, 3):
        raise ValueError(
            f"synth_sample returned an image of shape {image.shape},"
            f" expected ({height}, {width}, 3)"
        )
    name = f"synth_{index:05d}.{fmt}"
    write_image(Path(out_dir) / name, image)
    labels = []
    for part in parts:
        x, y, w, h = (float(v) for v in part.bbox_xywh)
        # clip to the image: a part at the edge is labelled by its visible extent
        x0, y0 = max(0.0, x), max(0.0, y)
        x1, y1 = min(float(width), x + w), min(float(height), y + h)
        if x1 - x0 < 1.0 or y1 - y0 < 1.0:
            continue
        labels.append(
            {
                "category": int(part.category),
                "bbox": (x0, y0, x1 - x0, y1 - y0),
                "direction": int(part.direction),
                "angle": float(part.angle_deg) % 180.0,
            }
        )
    return name, labels


def write_synth_dataset(
    out_dir: str | Path,
    images: int,
    seed: int = 0,
    width: int = 1280,
    height: int = 1024,
    *,
    image_format: str = "png",
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    **options: Any,
) -> CocoDataset:
    """Render ``images`` synthetic images into ``out_dir`` with ``annotations.json``.

    ``options`` pass through to ``sorter_gui.sim.synth.synth_sample``; ``progress(done, total)``
    is called after each image.
    """
    if images < 1:
        raise ValueError(f"images must be at least 1 (got {images})")
    if width < 32 or height < 32:
        raise ValueError(f"image size must be at least 32x32 (got {width}x{height})")
    if image_format not in IMAGE_FORMATS:
        raise ValueError(f"image_format must be one of {IMAGE_FORMATS} (got {image_format!r})")
    names = check_options(options).names  # bad options are refused before any file is written
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(i, seed, width, height, str(out), image_format, options) for i in range(images)]
    n_workers = min(workers or default_workers(), images)
    started = time.perf_counter()
    dataset = CocoDataset(
        root=out,
        info={
            "generator": "sorter_gui.sim.synth",
            "seed": int(seed),
            "images": int(images),
            "width": int(width),
            "height": int(height),
            "options": {
                k: list(v) if isinstance(v, tuple | list) else v
                for k, v in options.items()
                if isinstance(v, int | float | str | tuple | list)
            },
        },
        categories=names,
    )
    for done, (name, labels) in enumerate(_run(jobs, n_workers), start=1):
        dataset.add_image(name, width, height, labels)
        if progress is not None:
            progress(done, images)
    dataset.save(out)
    log.info(
        "wrote %d images (%d parts) to %s in %.1f s",
        images,
        len(dataset.annotations),
        out,
        time.perf_counter() - started,
    )
    return dataset


def _run(jobs: list, workers: int) -> Iterator[tuple[str, list[dict]]]:
    if workers <= 1:
        yield from map(_render, jobs)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        yield from pool.map(_render, jobs, chunksize=max(1, len(jobs) // (workers * 8)))
