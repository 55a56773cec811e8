"""The fixed synthetic test sets every detector benchmark is scored on.

200 images, seed :data:`TEST_SET_SEED`, rendered at whatever resolution the benchmark needs
(the classical baseline at 1280x1024 and 640x512, DiffDDet at 640x512 and 1280x1024): the same
seeds give the same scenes at every resolution. ``angles="paper"`` (the paper's Table II
protocol: parts near the four direction classes) is the original set; ``angles="any"`` puts
the parts at any angle, and is also rendered at 16:9. Generated once into a cache folder and
reused while its ``info`` matches.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

from sorter_gui.sim.synth_dataset import write_synth_dataset
from sorter_gui.vision.dataset import CocoDataset, DatasetError

log = logging.getLogger(__name__)

TEST_SET_SEED = 20240613
TEST_SET_IMAGES = 200


def default_cache_dir() -> Path:
    base = os.environ.get("SORTER_TESTSET_CACHE") or os.path.join(
        tempfile.gettempdir(), "sorter_gui_testsets"
    )
    return Path(base)


def testset_dir(
    images: int = TEST_SET_IMAGES,
    seed: int = TEST_SET_SEED,
    width: int = 1280,
    height: int = 1024,
    cache_dir: str | Path | None = None,
    angles: str = "paper",
) -> Path:
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    suffix = "" if angles == "paper" else f"_{angles}"
    return root / f"synth_s{seed}_n{images}_{width}x{height}{suffix}"


def make_test_set(
    out_dir: str | Path | None = None,
    images: int = TEST_SET_IMAGES,
    seed: int = TEST_SET_SEED,
    width: int = 1280,
    height: int = 1024,
    *,
    angles: str = "paper",
    workers: int | None = None,
) -> CocoDataset:
    """The test set in ``out_dir`` (default: a cache folder under the temp dir), generated if
    it is missing or was generated with other parameters."""
    out = (
        Path(out_dir)
        if out_dir is not None
        else testset_dir(images, seed, width, height, angles=angles)
    )
    wanted = {"seed": seed, "images": images, "width": width, "height": height}
    if (out / "annotations.json").is_file():
        try:
            existing = CocoDataset.load(out)
        except DatasetError as exc:
            log.warning("regenerating the test set in %s: %s", out, exc)
        else:
            made_with = existing.info.get("options", {}).get("angles", "paper")
            if made_with == angles and all(existing.info.get(k) == v for k, v in wanted.items()):
                return existing
            log.info("regenerating the test set in %s: other parameters", out)
        _remove_generated(out)
    log.info(
        "generating the %d-image test set (seed %d, %dx%d, angles %s) in %s",
        images,
        seed,
        width,
        height,
        angles,
        out,
    )
    return write_synth_dataset(out, images, seed, width, height, workers=workers, angles=angles)


def _remove_generated(folder: Path) -> None:
    """Delete what :func:`write_synth_dataset` wrote there, and nothing else."""
    for path in folder.glob("synth_*.*"):
        if path.suffix in (".png", ".jpg"):
            path.unlink()
    (folder / "annotations.json").unlink(missing_ok=True)
