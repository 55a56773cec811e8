"""Which data chooses the checkpoint and the operating point: never the data a run reports as
test, never the data it trains on.

:func:`hold_out` keeps a seeded share of the training images aside for selection when a run is
given no validation set; :func:`shared_images` counts validation images that are also training
images (the run warns); :func:`describe_split` names a split in the records.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sorter_gui.vision.dataset import CocoDataset

#: the share of the training images held out for selection when a run has no validation set
HOLDOUT_FRACTION = 0.2


class SelectionError(ValueError):
    """Data too small to hold a part out; the message says what to give instead."""


def hold_out(
    dataset: CocoDataset, fraction: float = HOLDOUT_FRACTION, seed: int = 0
) -> tuple[CocoDataset, CocoDataset]:
    """(train, held out): a seeded ``fraction`` of the images (at least one) set aside, at
    least one left to train on."""
    count = len(dataset.images)
    if count < 2:
        raise SelectionError(
            f"{dataset.root or 'the training data'}: {count} image(s) and no --val: at least 2 "
            "are needed to hold one out for choosing the checkpoint; give --val DIR or more "
            "images"
        )
    n_out = min(count - 1, max(1, round(count * fraction)))
    chosen = set(np.random.default_rng(seed).permutation(count)[:n_out].tolist())
    kept = [e for i, e in enumerate(dataset.images) if i not in chosen]
    out = [e for i, e in enumerate(dataset.images) if i in chosen]
    return dataset.select(kept), dataset.select(out)


def image_files(dataset: CocoDataset) -> set[Path]:
    return {dataset.image_path(e).resolve() for e in dataset.images}


def shared_images(train_sets: Sequence[CocoDataset], val_sets: Sequence[CocoDataset]) -> int:
    """How many validation images are also training images (the same file)."""
    trained = set().union(*(image_files(d) for d in train_sets if d.root is not None))
    return sum(len(image_files(v) & trained) for v in val_sets if v.root is not None)


def describe_split(role: str, datasets: Sequence[CocoDataset]) -> str:
    """e.g. ``"validation: data/val (61 images, 321 parts)"``."""
    named = "; ".join(
        f"{d.root if d.root is not None else 'in memory'} ({len(d.images)} images, "
        f"{len(d.annotations)} parts)"
        for d in datasets
    )
    return f"{role}: {named}"
