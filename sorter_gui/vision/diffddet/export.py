"""Turn a training checkpoint into the file that ships: weights and config only, plus a note.

The head has no per-proposal parameters, so the number of proposals used at inference may
differ from training (DiffusionDet's "dynamic boxes"); ``--proposals`` stores that number.
Nor has the network a fixed input size: ``--input WxH`` stores the size frames are letterboxed
to at inference (a model trained with scale variety may find small parts better a little
larger than it was trained at; measure it on validation data first). The training size stays
in the file's notes. ``--sampling-ratio N`` stores how many points per side RoIAlign reads in
each bin (trained at 2; 1, the bin's centre, is a quarter of the pooling's work: measure it on
validation data too).

    python -m sorter_gui.vision.diffddet.export RUN/best.pt resources/models/diffddet.pt \
        [--proposals 150] [--input 560x448] [--sampling-ratio 1] [--description TEXT]
        [--refiner refiner.pt]

``--refiner`` puts an angle refiner (``python -m sorter_gui.vision.angle_refiner_train``) into
the same file, so the detector reads each part's angle again from the frame's pixels.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from sorter_gui.vision.diffddet.checkpoint import (
    CheckpointError,
    load_failure,
    load_refiner,
    load_state,
    model_config_of,
    read_checkpoint,
    save_checkpoint,
)
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.model import DiffDDet


def export_checkpoint(
    src: str | Path,
    dst: str | Path,
    num_proposals: int | None = None,
    description: str | None = None,
    refiner: str | Path | None = None,
    input_size: tuple[int, int] | None = None,
    sampling_ratio: int | None = None,
) -> Path:
    payload = read_checkpoint(src)
    cfg = model_config_of(payload, src)
    trained_input = [cfg.input_width, cfg.input_height]
    if num_proposals is not None:
        cfg = cfg.model_copy(update={"num_proposals": num_proposals})
    if sampling_ratio is not None:
        cfg = cfg.model_copy(update={"pooler_sampling_ratio": sampling_ratio})
    if input_size is not None:
        cfg = ModelConfig.model_validate(
            {**cfg.model_dump(), "input_width": input_size[0], "input_height": input_size[1]}
        )
    model = DiffDDet(cfg)
    load_state(model, payload["model"], src)
    meta = dict(payload.get("meta", {}))
    # an exported file exported again keeps what it was trained at and from
    meta.setdefault("exported_from", str(src))
    meta.setdefault("trained_proposals", int(payload["model_config"].get("num_proposals", 0)))
    meta.setdefault("trained_input", trained_input)
    meta.setdefault(
        "trained_sampling_ratio", int(payload["model_config"].get("pooler_sampling_ratio", 2))
    )
    if description:
        meta["description"] = description
    extra = {}
    if refiner is not None:
        extra["refiner"] = read_refiner_file(refiner)
        meta["refiner"] = extra["refiner"].get("meta", {}).get("summary", {}).get("val")
    elif "refiner" in payload:
        extra["refiner"] = payload["refiner"]
    return save_checkpoint(dst, model, meta, **extra)


def read_refiner_file(path: str | Path) -> dict[str, Any]:
    """A refiner file's payload, checked by building the refiner from it."""
    try:
        payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for corrupt or unsafe files
        raise CheckpointError(
            f"{path}: cannot be read as an angle refiner ({load_failure(exc)})"
        ) from None
    if load_refiner({"refiner": payload}, path) is None:
        raise CheckpointError(f"{path}: not an angle refiner")
    return payload


def input_size(text: str) -> tuple[int, int]:
    """``WxH`` (e.g. ``560x448``), each side 32 to 4096 pixels."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 560x448") from None
    if not (32 <= width <= 4096 and 32 <= height <= 4096):
        raise argparse.ArgumentTypeError(f"{text!r}: each side must be 32 to 4096 pixels")
    return width, height


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sorter_gui.vision.diffddet.export")
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    ap.add_argument("--proposals", type=int, default=None, help="proposals at inference")
    ap.add_argument(
        "--input", type=input_size, default=None, metavar="WxH", help="input size at inference"
    )
    ap.add_argument(
        "--sampling-ratio", type=int, default=None, help="RoIAlign samples per bin side (1-4)"
    )
    ap.add_argument("--description", default=None)
    ap.add_argument("--refiner", type=Path, default=None, help="angle refiner file to include")
    args = ap.parse_args(argv)
    if args.proposals is not None and args.proposals < 1:
        print("export: --proposals must be at least 1", file=sys.stderr)
        return 2
    if args.sampling_ratio is not None and not 1 <= args.sampling_ratio <= 4:
        print(f"export: --sampling-ratio {args.sampling_ratio}: expected 1 to 4", file=sys.stderr)
        return 2
    try:
        path = export_checkpoint(
            args.src, args.dst, args.proposals, args.description, args.refiner, args.input,
            args.sampling_ratio,
        )  # fmt: skip
    except CheckpointError as exc:
        print(f"export: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
