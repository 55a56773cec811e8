"""``sorter-train``: train DiffDDet on a COCO folder written by ``sorter-dataset``.

    sorter-train --data DIR [--val DIR] --config CFG --out RUN_DIR [--resume] [--seed N]
    sorter-train --data DIR --val DIR --init MODEL [--minutes M] --out RUN_DIR   (fine-tune)
    sorter-train export --format onnx MODEL.pt   (its network for ONNX Runtime, beside it)

With ``--init`` and no ``--config`` (or a config without a ``[model]`` table) the network is the
checkpoint's and the ``[train]`` settings are the shipped ``finetune`` config's; the class tower
is refitted to the data's parts by name.

Multi-process (DistributedDataParallel): ``torchrun --nproc_per_node N -m
sorter_gui.vision.diffddet.train_cli ...`` (gloo on the CPU, NCCL on GPUs).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

import torch
import torch.distributed as dist

from sorter_gui import cli_common, paths, shipped
from sorter_gui.cli_common import integer, positive
from sorter_gui.config import ConfigError
from sorter_gui.domain.catalogue import CatalogueError
from sorter_gui.vision.dataset import CocoDataset, DatasetError
from sorter_gui.vision.diffddet.checkpoint import CheckpointError, read_checkpoint
from sorter_gui.vision.diffddet.config import RunConfig, TrainConfig, load_run_config
from sorter_gui.vision.diffddet.data import training_catalogue
from sorter_gui.vision.diffddet.finetune import finetune_model_config
from sorter_gui.vision.diffddet.selection import SelectionError, hold_out
from sorter_gui.vision.diffddet.train import (
    Progress,
    setup_distributed,
    train,
    write_summary,
)
from sorter_gui.vision.operating_point import OperatingPoint

log = logging.getLogger(__name__)
PROG = "sorter-train"
FINETUNE_CONFIG = "finetune"
EXAMPLES = """examples:
  sorter-train --data DIR [--val DIR] --config diffddet_small [--out RUN_DIR] [--resume]
  sorter-train --data DIR --val DIR --init MODEL [--minutes 20] --out RUN_DIR
  torchrun --nproc_per_node N -m sorter_gui.vision.diffddet.train_cli ...
  sorter-train export --format onnx MODEL.pt   (the network for ONNX Runtime, beside MODEL)

Fine-tuning (--init without --config): the network comes from MODEL, the [train] settings from
the shipped "finetune" config, the parts from the data (parts MODEL knows keep their weights).

Several processes (DistributedDataParallel) run under torchrun: gloo on the CPU, NCCL on GPUs."""


def build_parser() -> argparse.ArgumentParser:
    p = cli_common.make_parser(
        PROG,
        "Train the DiffDDet detector on a COCO folder written by sorter-dataset.",
        config_help="training config: a TOML file, or the name of a shipped one ("
        + ", ".join(shipped.detector_config_names())
        + "); optional with --init (default: the network of --init, the [train] of "
        f"{FINETUNE_CONFIG})",
        epilog=EXAMPLES,
    )
    p.add_argument(
        "--data",
        type=Path,
        action="append",
        required=True,
        help="training dataset folder (COCO); repeat to train on several as one",
    )
    p.add_argument(
        "--val",
        type=Path,
        action="append",
        help="validation dataset folder (COCO): chooses best.pt and its operating point (score "
        "threshold); repeat to score on the mean of several; without it a seeded part of --data "
        "is held out for that",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"run folder for checkpoints and logs (default {paths.runs_dir()}/CONFIG_NAME)",
    )
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/last.pt")
    p.add_argument(
        "--init",
        type=Path,
        metavar="MODEL",
        help="fine-tune: start from this checkpoint's weights (those whose name and shape fit "
        "the network; the class tower's rows by part name)",
    )
    p.add_argument(
        "--minutes",
        type=positive,
        default=None,
        help="time budget of the run: stop there, keeping the best validated weights in best.pt",
    )
    p.add_argument("--device", default=None, help="cpu, cuda, cuda:0 (default: cuda if present)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--seed",
        type=integer(0, 2**32 - 1),
        default=None,
        help="override [train] seed (weights, data order, noise)",
    )
    return p


def config_path(given: Path) -> Path:
    """``--config``: a file, else the name of a shipped training config."""
    if given.is_file() or given.suffix or len(given.parts) > 1:
        return given
    try:
        return shipped.detector_config(str(given))
    except KeyError as exc:
        raise ConfigError(f"--config {given}: no such file, and {exc.args[0]}") from None


def run_config(config: Path | None, init: Path | None) -> RunConfig:
    """The run's settings: ``--config``; with ``--init``, the checkpoint's network where the
    config has no ``[model]`` table, and the shipped fine-tuning ``[train]`` without a config."""
    if config is None:
        if init is None:
            raise cli_common.UsageError("give --config, or --init MODEL to fine-tune a model")
        cfg = load_run_config(shipped.detector_config(FINETUNE_CONFIG))
    else:
        cfg = load_run_config(config_path(config))
    if init is not None and "model" not in cfg.model_fields_set:
        cfg = RunConfig(model=finetune_model_config(init), train=cfg.train)
    return cfg


def default_out(args: argparse.Namespace) -> Path:
    if args.config is not None:
        return paths.runs_dir() / Path(args.config).stem
    return paths.runs_dir() / f"finetune_{Path(args.init).stem}"


def with_train(cfg: RunConfig, **changes: object) -> RunConfig:
    values = {k: v for k, v in changes.items() if v is not None}
    if not values:
        return cfg
    train = TrainConfig.model_validate({**cfg.train.model_dump(), **values})
    return cfg.model_copy(update={"train": train})


def hold_out_for_selection(
    data: list[CocoDataset], train_cfg: TrainConfig
) -> tuple[list[CocoDataset], list[CocoDataset], dict[str, object]]:
    """No --val: a seeded share of each training set held out to choose the checkpoint and
    the operating point (never trained on); said in the log and the summary."""
    pairs = [hold_out(d, train_cfg.holdout_fraction, train_cfg.seed) for d in data]
    kept, held = [p[0] for p in pairs], [p[1] for p in pairs]
    count = sum(len(v.images) for v in held)
    log.info(
        "no --val: holding out %d of the %d training images (seed %d, %g %%) to choose the "
        "checkpoint and the operating point; they are not trained on",
        count,
        sum(len(d.images) for d in data),
        train_cfg.seed,
        100 * train_cfg.holdout_fraction,
    )
    record = {
        "fraction": train_cfg.holdout_fraction,
        "seed": train_cfg.seed,
        "images": count,
        "files": [e.file_name for v in held for e in v.images],
    }
    return kept, held, record


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["export"]:
        from sorter_gui.vision.diffddet.onnx_export import main as export_main

        return export_main(argv[1:], f"{PROG} export")
    args = build_parser().parse_args(argv)
    try:
        cli_common.start_logging(args, PROG, logging.INFO)
        if args.config is None and args.init is None:
            raise cli_common.UsageError("give --config, or --init MODEL to fine-tune a model")
        if args.out is None:
            args.out = default_out(args)
        cli_common.output_dir(args.out, "--out")
    except cli_common.UsageError as exc:
        return cli_common.fail(PROG, exc)
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    try:
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise ValueError(f"--device {device}: CUDA is not available")
        cfg = with_train(run_config(args.config, args.init), seed=args.seed, minutes=args.minutes)
        data = [CocoDataset.load(d) for d in args.data]
        val = [CocoDataset.load(v) for v in args.val or []]
        training_catalogue(data, val, cfg.model.parts)  # refused before anything starts
        held_out, selection = None, "validation"
        if not val:
            data, val, held_out = hold_out_for_selection(data, cfg.train)
            selection = f"held out of --data (seed {cfg.train.seed})"
        distributed = setup_distributed(device)
        rank = dist.get_rank() if distributed else 0
        bar = None
        if rank == 0 and not args.no_progress:
            from tqdm import tqdm

            start = 0
            if args.resume and (args.out / "last.pt").is_file():
                start = int(read_checkpoint(args.out / "last.pt").get("iteration", 0))
            if cfg.train.minutes:
                # a time budget: the bar runs over its seconds, so the ETA is the budget's
                bar = tqdm(
                    total=round(cfg.train.minutes * 60),
                    desc="sorter-train",
                    unit="s",
                    bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} s [{elapsed}<{remaining}"
                    "{postfix}]",
                )
            else:
                bar = tqdm(
                    total=cfg.train.iterations, initial=start, desc="sorter-train", unit="it"
                )

        def on_progress(p: Progress) -> None:
            if bar is None:
                return
            if p.budget_s is not None:
                bar.n = min(round(p.elapsed_s), bar.total)
            else:
                bar.n = p.iteration
            bar.set_postfix(
                it=p.iteration,
                total=f"{p.losses['total']:.3f}",
                box=f"{p.losses['box']:.3f}",
                label=f"{p.losses['label']:.3f}",
                direction=f"{p.losses['direction']:.3f}",
                lr=f"{p.lr:.1e}",
            )
            bar.refresh()

        try:
            summary = train(
                cfg,
                data,
                args.out,
                val=val,
                resume=args.resume,
                device=device,
                on_progress=on_progress,
                init=args.init,
                selection=selection,
            )
        except BaseException:
            if bar is not None:
                bar.close()
            raise
        if bar is not None:
            done = summary["elapsed_s"] if cfg.train.minutes else summary["iterations"]
            bar.n = min(round(done), bar.total)
            bar.refresh()
            bar.close()
        if rank == 0:
            summary["held_out"] = held_out
            write_summary(args.out / "summary.json", summary)
            if summary["stopped"] == "budget":
                how = f"stopped at the {cfg.train.minutes:g}-minute budget"
            else:
                how = "finished" if summary["finished"] else "stopped"
            print(
                f"{how} at iteration {summary['iterations']} in "
                f"{summary['elapsed_s'] / 60:.1f} min; parts {', '.join(summary['parts'])}; "
                f"checkpoints in {args.out}"
            )
            point = summary.get("operating_point")
            if point is not None:
                print(f"operating point of best.pt: {OperatingPoint(**point).describe()}")
            elif summary.get("operating_point_note"):
                print(summary["operating_point_note"])
        if distributed:
            dist.destroy_process_group()
        return 0
    except cli_common.UsageError as exc:
        return cli_common.fail(PROG, exc)
    except (
        ConfigError,
        DatasetError,
        CheckpointError,
        CatalogueError,
        SelectionError,
        ValueError,
    ) as exc:
        print(f"sorter-train: {exc}".splitlines()[0], file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
