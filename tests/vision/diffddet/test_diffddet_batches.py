from __future__ import annotations

import threading
from pathlib import Path

import torch
from helpers import bar_dataset

from sorter_gui.vision.diffddet.data import BatchSource, PrefetchingBatches


def test_prefetched_batches_are_the_sources_own(tmp_path: Path) -> None:
    source = BatchSource(bar_dataset(tmp_path / "bars", 6), 128, 96, 2, augment=True, seed=3)
    threads: set[str] = set()
    made = source.batch

    def batch_noting_thread(iteration: int):
        threads.add(threading.current_thread().name)
        return made(iteration)

    source.batch = batch_noting_thread  # type: ignore[method-assign]
    prefetched = PrefetchingBatches(source)
    try:
        got = [prefetched.batch(i) for i in (0, 1, 2, 5, 6)]  # 5: a jump, made on the spot
    finally:
        prefetched.close()
    for (images, targets), i in zip(got, (0, 1, 2, 5, 6), strict=True):
        want_images, want_targets = made(i)
        assert torch.equal(images, want_images)
        assert [t.boxes.tolist() for t in targets] == [t.boxes.tolist() for t in want_targets]
    assert any(name.startswith("train-batches") for name in threads)
