"""Train the angle refiner on labelled parts (any dataset whose labels carry an angle).

Each labelled part gives crops whose turn is off the true angle by up to ``max_offset_deg``
(with the box centre and size jittered as a detector's are), labelled with the residual the
refiner must read off. A held-out set gives the error after the full two-pass refinement.

    python -m sorter_gui.vision.angle_refiner_train --data DIR [--data DIR ...] --val DIR \
        --out refiner.pt [--steps 6000] [--minutes M] [--threads 1]
"""

from __future__ import annotations

import argparse
import io
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from sorter_gui.fileio import atomic_write_bytes
from sorter_gui.log import setup_logging
from sorter_gui.vision.angle_refiner import (
    FORMAT,
    AngleRefiner,
    RefinerConfig,
    crop_parts,
    crops_to_tensor,
    refine_angles,
)
from sorter_gui.vision.dataset import CocoDataset, DatasetError
from sorter_gui.vision.diffddet.losses import angle_vector

log = logging.getLogger(__name__)

VERSION = 1


def wrap_residual(deg: np.ndarray) -> np.ndarray:
    """Undirected angle differences into [-90, 90)."""
    return (np.asarray(deg) + 90.0) % 180.0 - 90.0


def crop_bank(
    datasets: Sequence[CocoDataset],
    cfg: RefinerConfig,
    rng: np.random.Generator,
    per_part: int = 2,
    max_offset_deg: float = 25.0,
    max_images: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Crops (N, S, S, 3) and their residual angles (N,) from every labelled part."""
    crops, residuals = [], []
    for dataset in datasets:
        entries = dataset.images if max_images is None else dataset.images[:max_images]
        for entry in entries:
            anns = [a for a in dataset.annotations_for(entry.id) if a.angle is not None]
            if not anns:
                continue
            image = dataset.read_image(entry)
            boxes = np.array([a.box_xyxy for a in anns], dtype=np.float64)
            angles = np.array([a.angle for a in anns], dtype=np.float64)
            for _ in range(per_part):
                size = np.stack([boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]], axis=1)
                diag = np.hypot(size[:, 0], size[:, 1])[:, None]
                shift = rng.uniform(-0.06, 0.06, size=(len(anns), 2)) * diag
                grow = rng.uniform(0.85, 1.2, size=(len(anns), 1))
                centre = (boxes[:, :2] + boxes[:, 2:]) / 2 + shift
                half = size * grow / 2
                jittered = np.concatenate([centre - half, centre + half], axis=1)
                offset = rng.uniform(-max_offset_deg, max_offset_deg, size=len(anns))
                crops.append(crop_parts(image, jittered, angles + offset, cfg))
                residuals.append(wrap_residual(-offset))
    if not crops:
        raise DatasetError("no labelled part with an angle in the training data")
    return np.concatenate(crops), np.concatenate(residuals).astype(np.float32)


def augment_batch(
    crops: torch.Tensor, residual: torch.Tensor, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mirrors (the residual changes sign), half turns (it does not) and photometric jitter."""
    n = crops.shape[0]
    flip_u = torch.from_numpy(rng.random(n) < 0.5)
    flip_v = torch.from_numpy(rng.random(n) < 0.5)
    crops = torch.where(flip_u[:, None, None, None], crops.flip(3), crops)
    crops = torch.where(flip_v[:, None, None, None], crops.flip(2), crops)
    sign = torch.where(flip_u ^ flip_v, -1.0, 1.0)
    gain = torch.from_numpy(rng.uniform(0.75, 1.25, size=(n, 1, 1, 1))).float()
    bias = torch.from_numpy(rng.uniform(-25, 25, size=(n, 1, 1, 1))).float()
    channel = torch.from_numpy(rng.uniform(0.92, 1.08, size=(n, 3, 1, 1))).float()
    crops = ((crops - 128.0) * gain + 128.0 + bias) * channel
    return crops.clamp(0, 255), residual * sign


def end_to_end_errors(
    refiner: AngleRefiner,
    datasets: Sequence[CocoDataset],
    rng: np.random.Generator,
    max_images: int,
    max_offset_deg: float = 15.0,
) -> np.ndarray:
    """Angle errors (degrees) of the full refinement, started up to ``max_offset_deg`` off."""
    errors = []
    for dataset in datasets:
        for entry in dataset.images[:max_images]:
            anns = [a for a in dataset.annotations_for(entry.id) if a.angle is not None]
            if not anns:
                continue
            image = dataset.read_image(entry)
            boxes = np.array([a.box_xyxy for a in anns])
            truth = np.array([a.angle for a in anns])
            start = truth + rng.uniform(-max_offset_deg, max_offset_deg, size=len(anns))
            found, _ = refine_angles(refiner, image, boxes, start)
            errors.append(np.abs(wrap_residual(found - truth)))
    return np.concatenate(errors) if errors else np.zeros(0)


def train_refiner(
    train_sets: Sequence[CocoDataset],
    val_sets: Sequence[CocoDataset],
    cfg: RefinerConfig,
    steps: int = 6000,
    batch_size: int = 256,
    lr: float = 2e-3,
    seed: int = 0,
    minutes: float | None = None,
    log_every: int = 200,
) -> tuple[AngleRefiner, dict[str, Any]]:
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    started = time.monotonic()
    crops, residual = crop_bank(train_sets, cfg, rng)
    log.info("crop bank: %d crops in %.0f s", len(crops), time.monotonic() - started)
    crops_t = torch.from_numpy(crops)
    target_t = torch.from_numpy(residual)
    model = AngleRefiner(cfg)
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    deadline = None if minutes is None else started + 60.0 * minutes
    model.train()
    step = 0
    history: list[dict[str, float]] = []
    running: list[float] = []
    while step < steps and (deadline is None or time.monotonic() < deadline):
        factor = 0.5 * (1 + math.cos(math.pi * step / steps))
        for group in optimizer.param_groups:
            group["lr"] = lr * max(factor, 0.02)
        idx = torch.from_numpy(rng.integers(0, len(crops_t), size=batch_size))
        batch, res = augment_batch(
            crops_to_tensor(crops_t[idx].numpy()), target_t[idx].clone(), rng
        )
        loss = F.smooth_l1_loss(model(batch), angle_vector(res), beta=0.05)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        running.append(loss.item())
        step += 1
        if step % log_every == 0:
            history.append({"step": step, "loss": float(np.mean(running))})
            log.info("refiner step %d loss %.4f", step, history[-1]["loss"])
            running = []
    model.eval()
    errors = end_to_end_errors(model, val_sets, np.random.default_rng(seed + 1), 60)
    summary: dict[str, Any] = {
        "steps": step,
        "crops": len(crops),
        "seconds": time.monotonic() - started,
        "history": history,
    }
    if errors.size:
        summary["val"] = {
            "parts": int(errors.size),
            "median_deg": float(np.median(errors)),
            "p95_deg": float(np.percentile(errors, 95)),
            "within_2": float(np.mean(errors <= 2.0)),
        }
    return model, summary


def refiner_payload(model: AngleRefiner, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """What a checkpoint stores of a refiner (a DiffDDet file keeps it under ``refiner``)."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "config": model.cfg.model_dump(mode="json"),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "meta": dict(meta or {}),
    }


def save_refiner(path: str | Path, model: AngleRefiner, meta: dict[str, Any]) -> Path:
    buffer = io.BytesIO()
    torch.save(refiner_payload(model, meta), buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m sorter_gui.vision.angle_refiner_train",
        description="Train the angle refiner on datasets whose labels carry angles.",
    )
    ap.add_argument("--data", type=Path, action="append", required=True, help="training set")
    ap.add_argument("--val", type=Path, action="append", default=[], help="held-out set")
    ap.add_argument("--out", type=Path, required=True, help="refiner file to write")
    ap.add_argument("--steps", type=int, default=6000, help="optimisation steps")
    ap.add_argument("--minutes", type=float, default=None, help="stop after this long")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    ap.add_argument("--seed", type=int, default=0, help="random seed")
    args = ap.parse_args(argv)
    setup_logging(logging.INFO)
    if args.steps < 1 or (args.minutes is not None and not args.minutes > 0):
        print("angle_refiner_train: --steps and --minutes must be positive", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    try:
        train_sets = [CocoDataset.load(d) for d in args.data]
        val_sets = [CocoDataset.load(d) for d in args.val]
        model, summary = train_refiner(
            train_sets, val_sets, RefinerConfig(), args.steps, seed=args.seed,
            minutes=args.minutes,
        )  # fmt: skip
    except DatasetError as exc:
        print(f"angle_refiner_train: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    save_refiner(args.out, model, {"summary": summary, "data": [str(d) for d in args.data]})
    print(f"wrote {args.out}: {summary.get('val', 'no validation set')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
