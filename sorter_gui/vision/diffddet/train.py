"""The training loop: resumable, single process or DistributedDataParallel (torchrun).

``train(...)`` runs to the configured iteration count (or ``max_hours``, or the run's time budget
``minutes``), writing into the run folder: ``last.pt`` (everything needed to resume), ``best.pt``
(weights of the best validation score), ``losses.jsonl``, ``val.jsonl``, ``loss_plot.png`` (the
paper's Fig. 5 curves) and ``config.toml``.

The run's parts come from its training data (or the config's ``[model] parts``); every dataset is
renumbered onto them by name. ``init`` starts from a checkpoint's weights, the class tower
refitted to the run's parts by name (:mod:`sorter_gui.vision.diffddet.finetune`).

Selection is held out by construction: ``sorter-train`` given no validation set holds out a
seeded ``[train] holdout_fraction`` of each training set (logged, and named in the summary), and
validation images that are also training images are warned about. ``best.pt`` carries the
operating point (:mod:`sorter_gui.vision.operating_point`) chosen on the same validation
detections that made it the best: the score threshold of the highest recall at ``[train]
target_precision``.
"""

from __future__ import annotations

import io
import json
import logging
import math
import os
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

from sorter_gui.config import save_toml
from sorter_gui.fileio import atomic_write_bytes, atomic_write_text
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.diffddet.checkpoint import (
    CheckpointError,
    catalogue_of,
    load_state,
    model_config_of,
    operating_point_of,
    read_checkpoint,
    save_checkpoint,
)
from sorter_gui.vision.diffddet.config import RunConfig
from sorter_gui.vision.diffddet.data import (
    BatchSource,
    DatasetMix,
    PrefetchingBatches,
    on_parts,
    training_catalogue,
)
from sorter_gui.vision.diffddet.finetune import (
    describe_resize,
    is_class_tensor,
    resize_class_tower,
)
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.diffddet.selection import describe_split, shared_images
from sorter_gui.vision.diffddet.validate import subset, validate_scored
from sorter_gui.vision.operating_point import (
    OperatingPoint,
    ScoredMatches,
    choose_operating_point,
    too_few_parts,
)

log = logging.getLogger(__name__)

LOSS_KEYS = ("total", "box", "label", "direction", "angle")
VAL_KEY = "category_direction_map50"


@dataclass(frozen=True)
class Progress:
    iteration: int
    iterations: int
    losses: dict[str, float]
    lr: float
    seconds_per_iteration: float
    #: seconds the run has trained (resumed runs included) and its time budget (None: none)
    elapsed_s: float = 0.0
    budget_s: float | None = None


def lr_at(iteration: int, cfg: RunConfig, fraction: float | None = None) -> float:
    """The learning rate at ``iteration``; ``fraction`` (0..1) is how far the run is through
    its budget when that is further than ``iteration / iterations``."""
    t = cfg.train
    factor = 1.0
    if t.warmup_iterations and iteration < t.warmup_iterations:
        factor = 0.001 + (1 - 0.001) * iteration / t.warmup_iterations
    done = max(iteration / t.iterations, fraction or 0.0)
    for frac in t.lr_drop_at:
        if done >= frac:
            factor *= 0.1
    return t.lr * factor


def validation_score(metrics: dict[str, Any]) -> float:
    """mAP50 category x direction; category mAP50 where no part has a labelled direction."""
    value = metrics["category_direction"]["map50"]
    if value is None:
        value = metrics["category"]["map50"]
    return float(value or 0.0)


def _dist_info() -> tuple[int, int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", 0))
    return 0, 1, 0


def setup_distributed(device: str) -> bool:
    """Initialise the process group when started by torchrun (WORLD_SIZE > 1)."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or dist.is_initialized():
        return False
    backend = "nccl" if device.startswith("cuda") else "gloo"
    dist.init_process_group(backend=backend)
    return True


class _StopFlag:
    """Set by SIGTERM/SIGINT so the loop can save a checkpoint and stop cleanly."""

    def __init__(self) -> None:
        self.stop = False

    def install(self) -> None:
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                signal.signal(sig, self._handler)
            except ValueError:  # not the main thread
                return

    def _handler(self, signum: int, frame: Any) -> None:
        self.stop = True


def train(
    cfg: RunConfig,
    data: CocoDataset | Sequence[CocoDataset],
    out_dir: str | Path,
    val: CocoDataset | Sequence[CocoDataset] | None = None,
    resume: bool = False,
    device: str = "cpu",
    on_progress: Callable[[Progress], None] | None = None,
    init: str | Path | None = None,
    selection: str = "validation",
) -> dict[str, Any]:
    """Train; returns a summary (iterations done, best validation score, timings).

    Several training datasets are read as one; with several validation sets the score is
    the mean of theirs. ``init`` starts a new run from a checkpoint's weights (the tensors
    whose name and shape fit, the class tower by part name; see :func:`init_from`).
    ``selection`` names the validation data's role in the records (with its folders and the
    images a check reads: at most ``[train] val_images`` of each set). Without
    validation sets nothing is selected: ``best.pt`` is the last weights, with no operating
    point (``sorter-train`` holds a part of the training data out instead)."""
    train_sets = [data] if isinstance(data, CocoDataset) else list(data)
    val_sets = [] if val is None else [val] if isinstance(val, CocoDataset) else list(val)
    overlap = shared_images(train_sets, val_sets)
    if overlap:
        log.warning(
            "%d validation image(s) are also training images: the checkpoint and the operating "
            "point are chosen on images the run trains on",
            overlap,
        )
    # a check reads at most val_images of each set: those are the images that select
    val_sets = [subset(v, cfg.train.val_images) for v in val_sets]
    selected_on = describe_split(selection, val_sets) if val_sets else None
    parts = training_catalogue(train_sets, val_sets, cfg.model.parts)
    cfg = cfg.model_copy(update={"model": cfg.model.model_copy(update={"parts": parts})})
    train_sets = [on_parts(d, parts) for d in train_sets]
    val_sets = [on_parts(d, parts) for d in val_sets]
    out = Path(out_dir)
    rank, world, local_rank = _dist_info()
    is_main = rank == 0
    if device.startswith("cuda") and world > 1:
        device = f"cuda:{local_rank}"
        torch.cuda.set_device(local_rank)
    tcfg = cfg.train
    if tcfg.threads:
        torch.set_num_threads(tcfg.threads)
    torch.manual_seed(tcfg.seed)
    last_path = out / "last.pt"

    model = DiffDDet(cfg.model).to(device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    use_amp = tcfg.amp and device.startswith("cuda")
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp)
    start = 0
    best = -1.0
    operating_point: OperatingPoint | None = None
    no_point: str | None = None  # why best.pt records no operating point
    elapsed_before = 0.0
    # an angle refiner knows no part list: the run's checkpoints carry the one it started from
    carried: dict[str, Any] = {}
    if resume and last_path.is_file():
        payload = read_checkpoint(last_path)
        carried = refiner_of(payload)
        saved = model_config_of(payload, last_path)
        if saved != cfg.model:
            raise CheckpointError(
                f"{last_path}: was trained with another [model] configuration than the one "
                "given; expected the same config to resume"
            )
        load_state(model, payload["model"], last_path)
        optimizer.load_state_dict(payload["optimizer"])
        if "scaler" in payload and use_amp:
            scaler.load_state_dict(payload["scaler"])
        start = int(payload["iteration"])
        best = float(payload.get("best", -1.0))
        if (out / "best.pt").is_file():
            operating_point = operating_point_of(read_checkpoint(out / "best.pt"), out / "best.pt")
        elapsed_before = float(payload.get("elapsed_s", 0.0))
        log.info("resumed %s at iteration %d", last_path, start)
    elif last_path.is_file() and is_main:
        raise CheckpointError(
            f"{last_path}: the run folder already holds a checkpoint; pass --resume to continue "
            "it or choose a new --out"
        )
    elif init is not None:
        init_from(model, init)
        carried = refiner_of(read_checkpoint(init))
    if is_main:
        out.mkdir(parents=True, exist_ok=True)
        save_toml(out / "config.toml", cfg)

    net: torch.nn.Module = model
    if world > 1:
        # FPN levels that receive no RoI in a batch leave their output conv unused
        net = DistributedDataParallel(
            model,
            device_ids=[local_rank] if "cuda" in device else None,
            find_unused_parameters=True,
        )
    batches = BatchSource(
        DatasetMix(train_sets),
        cfg.model.input_width,
        cfg.model.input_height,
        tcfg.batch_size,
        augment=tcfg.augment,
        seed=tcfg.seed,
        rank=rank,
    )
    source = PrefetchingBatches(batches) if tcfg.num_workers else batches
    stop = _StopFlag()
    if is_main:
        stop.install()
    t_start = time.time()
    deadline = t_start + tcfg.max_hours * 3600 if tcfg.max_hours else None
    budget_s = tcfg.minutes * 60.0 if tcfg.minutes else None
    validation_s = 0.0  # how long the last validation took: kept in reserve before the budget
    validated_at = -1
    stopped: str | None = None

    def elapsed() -> float:
        return elapsed_before + time.time() - t_start

    window: list[dict[str, float]] = []
    it = start
    last_tick = time.time()
    model.train()
    loss_log = out / "losses.jsonl"

    def checkpoint(iteration: int) -> None:
        if not is_main:
            return
        meta = {"iterations": iteration, "description": f"DiffDDet run {out.name}"}
        save_checkpoint(
            last_path,
            model,
            meta,
            **carried,
            optimizer=optimizer.state_dict(),
            scaler=scaler.state_dict(),
            iteration=iteration,
            best=best,
            elapsed_s=elapsed_before + time.time() - t_start,
        )
        write_loss_plot(loss_log, out / "loss_plot.png")

    def validation(iteration: int) -> None:
        nonlocal best, validation_s, validated_at, operating_point, no_point
        validated_at = iteration
        if is_main:
            started = time.time()
            model.eval()
            checked = [validate_scored(model, v, tcfg.val_images, device) for v in val_sets]
            model.train()
            scored = [m for m, _ in checked]
            score = float(np.mean([validation_score(m) for m in scored]))
            joined = ScoredMatches.join([s for _, s in checked])
            point = choose_operating_point(joined, str(selected_on), tcfg.target_precision)
            if no_point is None and (no_point := too_few_parts(joined)) is not None:
                log.warning("%s", no_point)
            record = {
                "iteration": iteration,
                "score": score,
                **_flat(scored[0]),
                "threshold": point.threshold,
                "precision": point.precision,
                "recall": point.recall,
            }
            if len(scored) > 1:
                record["sets"] = [_flat(m) for m in scored]
            with (out / "val.jsonl").open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(record) + "\n")
            log.info("iteration %d validation %s", iteration, record)
            if score > best:
                best = score
                operating_point = None if no_point else point
                recorded = {} if no_point else {"operating_point": point.to_dict()}
                save_checkpoint(
                    out / "best.pt",
                    model,
                    {
                        "iterations": iteration,
                        "val": record,
                        "selected_on": selected_on,
                        "description": f"best of {out.name}",
                        **({"notes": [no_point]} if no_point else {}),
                    },
                    **carried,
                    **recorded,
                )
            validation_s = time.time() - started
        if world > 1:
            dist.barrier()

    while it < tcfg.iterations:
        lr = lr_at(it, cfg, None if budget_s is None else elapsed() / budget_s)
        for group in optimizer.param_groups:
            group["lr"] = lr
        images, targets = source.batch(it)
        images = images.to(device)
        with torch.autocast("cuda", dtype=torch.float16, enabled=use_amp):
            losses = net(images, targets)
        optimizer.zero_grad(set_to_none=True)
        scaler.scale(losses["total"]).backward()
        scaler.unscale_(optimizer)
        torch.nn.utils.clip_grad_norm_(model.parameters(), tcfg.grad_clip)
        scaler.step(optimizer)
        scaler.update()
        it += 1
        values = {k: float(losses[k].detach()) for k in LOSS_KEYS}
        if not all(math.isfinite(v) for v in values.values()):
            raise FloatingPointError(f"non-finite loss at iteration {it}: {values}")
        window.append(values)
        if it % tcfg.log_every == 0 or it == tcfg.iterations:
            now = time.time()
            mean = {k: float(np.mean([w[k] for w in window])) for k in LOSS_KEYS}
            spi = (now - last_tick) / len(window)
            window, last_tick = [], now
            if is_main:
                with loss_log.open("a", encoding="utf-8") as fh:
                    fh.write(json.dumps({"iteration": it, "lr": lr, "s_per_it": spi, **mean}))
                    fh.write("\n")
                if on_progress is not None:
                    on_progress(Progress(it, tcfg.iterations, mean, lr, spi, elapsed(), budget_s))
        if val_sets and (it % tcfg.val_every == 0 or it == tcfg.iterations):
            validation(it)
        out_of_time = deadline is not None and time.time() > deadline
        # stop early enough that the closing validation still fits in the budget (every rank
        # agrees on it: they all take part in that validation)
        over_budget = budget_s is not None and _agree(
            elapsed() + validation_s >= budget_s, world, device
        )
        should_stop = over_budget or _agree(stop.stop or out_of_time, world, device)
        if should_stop:
            stopped = "budget" if over_budget else "max_hours" if out_of_time else "signal"
            if val_sets and validated_at != it and stopped == "budget":
                validation(it)
        if it % tcfg.checkpoint_every == 0 or it == tcfg.iterations or should_stop:
            checkpoint(it)
        if is_main and tcfg.snapshot_every and it % tcfg.snapshot_every == 0:
            save_checkpoint(
                out / f"iter_{it:06d}.pt",
                model,
                {"iterations": it, "description": out.name},
                **carried,
            )
        if should_stop:
            log.info("stopping at iteration %d (%s)", it, stopped)
            break
    if isinstance(source, PrefetchingBatches):
        source.close()
    if is_main and not val_sets:
        # without validation, the last weights are the ones to ship
        save_checkpoint(
            out / "best.pt", model, {"iterations": it, "description": out.name}, **carried
        )
    return {
        "iterations": it,
        "best": best,
        "elapsed_s": elapsed(),
        "finished": it >= tcfg.iterations or stopped == "budget",
        "stopped": stopped,
        "world_size": world,
        "parts": list(parts),
        "selected_on": selected_on,
        "selection_overlaps_training": overlap,
        "operating_point": None if operating_point is None else operating_point.to_dict(),
        **({"operating_point_note": no_point} if no_point else {}),
    }


def refiner_of(payload: dict[str, Any]) -> dict[str, Any]:
    """``{"refiner": ...}`` when the checkpoint carries an angle refiner, else ``{}``."""
    return {"refiner": payload["refiner"]} if "refiner" in payload else {}


def init_from(model: DiffDDet, path: str | Path) -> dict[str, list[str]]:
    """Copy a checkpoint's weights into ``model`` where name and shape fit; the class tower's
    rows by part name (a part the checkpoint lacks keeps its fresh prior rows). The rest keep
    their fresh initialisation. Returns {"loaded", "kept"} tensor names (logged)."""
    payload = read_checkpoint(path)
    state = payload["model"]
    own = model.state_dict()
    old_parts = catalogue_of(payload, path).parts
    new_parts = model.cfg.catalogue
    fits = {
        k: v
        for k, v in state.items()
        if k in own
        and not is_class_tensor(k)
        and isinstance(v, torch.Tensor)
        and v.shape == own[k].shape
    }
    saved_mode = payload["model_config"].get("label_mode", "directional")
    if saved_mode == model.cfg.label_mode:
        fits.update(resize_class_tower(state, old_parts, own, new_parts, model.cfg.label_mode))
        log.info("initialising from %s: %s", path, describe_resize(old_parts, new_parts))
    if not fits:
        raise CheckpointError(
            f"{path}: none of its weights fit this network; expected a DiffDDet "
            "checkpoint of the same backbone and head"
        )
    model.load_state_dict(fits, strict=False)
    kept = sorted(set(own) - set(fits))
    log.info(
        "initialised from %s: %d tensors loaded, %d new (%s)",
        path,
        len(fits),
        len(kept),
        ", ".join(kept[:6]) + (" ..." if len(kept) > 6 else ""),
    )
    return {"loaded": sorted(fits), "kept": kept}


def _agree(flag: bool, world: int, device: str) -> bool:
    """All ranks stop together when any one wants to."""
    if world <= 1:
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(t)
    return bool(t.item() > 0)


def _flat(metrics: dict[str, Any]) -> dict[str, Any]:
    return {
        "category_map50": metrics["category"]["map50"],
        "category_map50_95": metrics["category"]["map50_95"],
        "category_direction_map50": metrics["category_direction"]["map50"],
        "category_direction_map50_95": metrics["category_direction"]["map50_95"],
        "direction_accuracy": metrics["direction_accuracy"],
        "angle": metrics.get("angle"),
    }


def read_loss_log(path: Path) -> list[dict[str, float]]:
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut by a crash
    return rows


def write_loss_plot(loss_log: Path, png: Path) -> None:
    """Total, box, label and direction losses against iteration (the paper's Fig. 5)."""
    rows = read_loss_log(loss_log)
    if not rows:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    its = [r["iteration"] for r in rows]
    keys = [k for k in LOSS_KEYS if any(k in r for r in rows)]
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.2), sharex=True)
    for ax, key in zip(axes.flat, keys, strict=True):
        ax.plot(its, [r.get(key, float("nan")) for r in rows], lw=0.8)
        ax.set_title(f"{key} loss")
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(png, buf.getvalue())


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(summary, indent=2) + "\n")
