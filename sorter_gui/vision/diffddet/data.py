"""From a COCO dataset folder to training batches at the network's input size."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch

from sorter_gui.vision.augment import Augmenter
from sorter_gui.vision.dataset import CocoDataset, Sample
from sorter_gui.vision.diffddet.model import Target

MIN_BOX_PX = 1.0


def resize_sample(sample: Sample, width: int, height: int) -> Sample:
    """The sample at (width, height), its boxes scaled alike."""
    h, w = sample.image.shape[:2]
    if (w, h) == (width, height):
        return sample
    interp = cv2.INTER_AREA if w > width else cv2.INTER_LINEAR
    image = cv2.resize(sample.image, (width, height), interpolation=interp)
    scale = np.array([width / w, height / h, width / w, height / h], dtype=np.float32)
    return Sample(
        sample.image_id,
        image,
        sample.boxes_xyxy * scale,
        sample.categories,
        sample.directions,
        sample.angles,
    )


def sample_to_tensors(sample: Sample) -> tuple[torch.Tensor, Target]:
    image = torch.from_numpy(np.ascontiguousarray(sample.image)).permute(2, 0, 1).float()
    h, w = sample.image.shape[:2]
    boxes = sample.boxes_xyxy.astype(np.float32).reshape(-1, 4).copy()
    boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
    boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
    keep = ((boxes[:, 2] - boxes[:, 0]) >= MIN_BOX_PX) & ((boxes[:, 3] - boxes[:, 1]) >= MIN_BOX_PX)
    target = Target(
        boxes=torch.from_numpy(boxes[keep]),
        categories=torch.from_numpy(sample.categories[keep].astype(np.int64)),
        directions=torch.from_numpy(sample.directions[keep].astype(np.int64)),
    )
    return image, target


class BatchSource:
    """Random augmented batches from a dataset; deterministic per (seed, rank, iteration)."""

    def __init__(
        self,
        dataset: CocoDataset,
        width: int,
        height: int,
        batch_size: int,
        augment: bool = True,
        seed: int = 0,
        rank: int = 0,
    ) -> None:
        if len(dataset) == 0:
            raise ValueError("the training dataset has no images")
        self.dataset = dataset
        self.width = width
        self.height = height
        self.batch_size = batch_size
        self.augmenter = Augmenter() if augment else None
        self.seed = seed
        self.rank = rank

    def batch(self, iteration: int) -> tuple[torch.Tensor, list[Target]]:
        rng = np.random.default_rng([self.seed, self.rank, iteration])
        indices = rng.integers(0, len(self.dataset), size=self.batch_size)
        return collate([self.load(int(i), rng) for i in indices])

    def load(self, index: int, rng: np.random.Generator | None = None) -> Sample:
        sample = resize_sample(self.dataset[index], self.width, self.height)
        if self.augmenter is not None and rng is not None:
            sample = self.augmenter(sample, rng)
            sample = resize_sample(sample, self.width, self.height)
        return sample


def collate(samples: Sequence[Sample]) -> tuple[torch.Tensor, list[Target]]:
    pairs = [sample_to_tensors(s) for s in samples]
    return torch.stack([p[0] for p in pairs]), [p[1] for p in pairs]
