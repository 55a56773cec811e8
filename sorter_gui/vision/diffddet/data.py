"""From a COCO dataset folder to training batches at the network's input size, with every
dataset's part indices put on the run's one catalogue (by name)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace

import numpy as np
import torch

from sorter_gui.domain.catalogue import CatalogueError, describe
from sorter_gui.vision.augment import Augmenter
from sorter_gui.vision.dataset import CocoDataset, Sample
from sorter_gui.vision.diffddet.model import PIXEL_MEAN_BGR, Target
from sorter_gui.vision.letterbox import letterbox_for

MIN_BOX_PX = 1.0
log = logging.getLogger(__name__)


def _where(dataset: CocoDataset, option: str) -> str:
    return f"{option} {dataset.root}" if dataset.root is not None else option


def training_catalogue(
    train_sets: Sequence[CocoDataset],
    val_sets: Sequence[CocoDataset] = (),
    declared: Sequence[str] | None = None,
) -> tuple[str, ...]:
    """The run's parts: ``declared`` (a config's ``[model] parts``), else every training set's
    parts in order of first appearance. Raises :class:`CatalogueError` when a training set has a
    part the declared catalogue lacks, or a validation set's parts are not the training data's."""
    seen: list[str] = []
    for ds in train_sets:
        seen.extend(n for n in ds.categories if n not in seen)
    if declared is not None:
        for ds in train_sets:
            unknown = [n for n in ds.categories if n not in declared]
            if unknown:
                raise CatalogueError(
                    f"{_where(ds, '--data')}: its parts {describe(ds.categories)} are not all in "
                    f"the training catalogue {describe(declared)} ([model] parts): "
                    f"{', '.join(unknown)} missing"
                )
    for ds in val_sets:
        if set(ds.categories) != set(seen):
            raise CatalogueError(
                f"{_where(ds, '--val')}: its parts {describe(ds.categories)} do not match the "
                f"training data's parts {describe(seen)}; expected a validation set of the same "
                "parts"
            )
    if len({tuple(ds.categories) for ds in train_sets}) > 1:
        log.warning(
            "the training sets list different parts (%s): a part a set does not list is "
            "background in its images",
            "; ".join(describe(ds.categories) for ds in train_sets),
        )
    return tuple(declared) if declared is not None else tuple(seen)


def on_parts(dataset: CocoDataset, parts: Sequence[str]) -> CocoDataset:
    """``dataset`` with its categories renumbered onto ``parts`` (by name; a view that shares
    the images). Raises :class:`CatalogueError` for a part ``parts`` lacks."""
    names = tuple(parts)
    if tuple(dataset.categories) == names:
        return dataset
    unknown = [n for n in dataset.categories if n not in names]
    if unknown:
        raise CatalogueError(
            f"{_where(dataset, 'dataset')}: parts {', '.join(unknown)} are not in the catalogue "
            f"{describe(names)}"
        )
    new_id = {i + 1: names.index(n) + 1 for i, n in enumerate(dataset.categories)}
    return CocoDataset(
        images=list(dataset.images),
        annotations=[replace(a, category_id=new_id[a.category_id]) for a in dataset.annotations],
        root=dataset.root,
        info=dict(dataset.info),
        categories=names,
    )


def resize_sample(sample: Sample, width: int, height: int) -> Sample:
    """The sample letterboxed into (width, height) as ``detect`` does it, boxes scaled alike
    (one scale for both axes, so angles are unchanged)."""
    h, w = sample.image.shape[:2]
    if (w, h) == (width, height):
        return sample
    box = letterbox_for(sample.image, width, height)
    return Sample(
        sample.image_id,
        box.apply(sample.image, PIXEL_MEAN_BGR),
        box.boxes_to_input(sample.boxes_xyxy).astype(np.float32),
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
        angles=torch.from_numpy(sample.angles[keep].astype(np.float32)),
    )
    return image, target


class DatasetMix:
    """Several datasets read as one: index ``i`` runs through them in order."""

    def __init__(self, datasets: Sequence[CocoDataset]) -> None:
        self.datasets = list(datasets)
        self.offsets = np.cumsum([0, *(len(d) for d in self.datasets)])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, index: int) -> Sample:
        k = int(np.searchsorted(self.offsets, index, side="right")) - 1
        return self.datasets[k][index - int(self.offsets[k])]


class BatchSource:
    """Random augmented batches from a dataset; deterministic per (seed, rank, iteration)."""

    def __init__(
        self,
        dataset: CocoDataset | DatasetMix,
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


class PrefetchingBatches:
    """A :class:`BatchSource` whose next iteration's batch is made on a worker thread while the
    current one trains. Reading and augmenting images is OpenCV and numpy work that lets go of
    the GIL, so one core prepares while torch computes; the batches are the source's own."""

    def __init__(self, source: BatchSource) -> None:
        self.source = source
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="train-batches")
        self._ahead: tuple[int, Future[tuple[torch.Tensor, list[Target]]]] | None = None

    def batch(self, iteration: int) -> tuple[torch.Tensor, list[Target]]:
        ahead, self._ahead = self._ahead, None
        if ahead is not None and ahead[0] == iteration:
            made = ahead[1].result()
        else:
            if ahead is not None:
                ahead[1].cancel()
            made = self.source.batch(iteration)
        self._ahead = (iteration + 1, self._pool.submit(self.source.batch, iteration + 1))
        return made

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._ahead = None


def collate(samples: Sequence[Sample]) -> tuple[torch.Tensor, list[Target]]:
    pairs = [sample_to_tensors(s) for s in samples]
    return torch.stack([p[0] for p in pairs]), [p[1] for p in pairs]
