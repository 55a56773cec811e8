"""Checkpoint files: writing them atomically, reading them safely (``weights_only=True``).

A checkpoint is a dict ``{"format": FORMAT, "version": 2, "model_config": {...}, "catalogue":
{"parts": [names in class order], "directions": 4, "input_size": [w, h]}, "model": state_dict,
"meta": {...}}``, plus ``optimizer``/``iteration`` state in a training run's ``last.pt``, an
optional angle ``refiner`` and an optional ``operating_point`` (the score threshold chosen on the
validation split, :class:`sorter_gui.vision.operating_point.OperatingPoint`; a checkpoint without
one runs at :data:`~sorter_gui.vision.operating_point.DEFAULT_THRESHOLD`).

Version 1 (written before checkpoints carried their catalogue) is still read: its parts are the
paper's three.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from sorter_gui.config import ConfigError, parse_model
from sorter_gui.domain.angles import NUM_DIRECTIONS
from sorter_gui.domain.catalogue import PAPER_PARTS, Catalogue, CatalogueError, check_part_names
from sorter_gui.fileio import atomic_write_bytes
from sorter_gui.vision.angle_refiner import FORMAT as REFINER_FORMAT
from sorter_gui.vision.angle_refiner import AngleRefiner, RefinerConfig
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.operating_point import OperatingPoint, OperatingPointError

FORMAT = "sorter_gui.diffddet"
VERSION = 2
READABLE_VERSIONS = (1, 2)
EXPECTED = (
    "a DiffDDet checkpoint written by sorter-train (format 'sorter_gui.diffddet', version 1 or 2)"
)


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used; the message names the file and what was expected."""


class PoisonedCheckpointError(CheckpointError):
    """A well-formed checkpoint whose content must never run: NaN or infinite weights, a recorded
    validation result that is not a finite number in [0, 1], or a network too large to build."""


# the largest network a checkpoint may ask for, checked before anything is built (a ResNet-152
# backbone with a DiffusionDet head fits well inside)
SIZE_LIMITS = {
    "layers": 64,
    "widths": 2048,
    "stem_width": 1024,
    "hidden_dim": 2048,
    "num_heads": 64,
    "dim_feedforward": 16384,
    "dim_dynamic": 1024,
    "pooler_resolution": 32,
    "timesteps": 100_000,
}
MAX_PARAMETERS = 300_000_000


@dataclass(frozen=True)
class ModelCatalogue:
    """What a checkpoint says it detects: part names in class order, the number of direction
    classes and the network's input size (pixels)."""

    parts: tuple[str, ...]
    directions: int
    input_width: int
    input_height: int

    @property
    def catalogue(self) -> Catalogue:
        return Catalogue.of(self.parts)

    def to_dict(self) -> dict[str, Any]:
        return {
            "parts": list(self.parts),
            "directions": self.directions,
            "input_size": [self.input_width, self.input_height],
        }


def save_checkpoint(
    path: str | Path,
    model: DiffDDet,
    meta: dict[str, Any] | None = None,
    **training_state: Any,
) -> Path:
    cfg = model.cfg
    payload: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "model_config": cfg.model_copy(update={"parts": cfg.catalogue}).model_dump(mode="json"),
        "catalogue": ModelCatalogue(
            cfg.catalogue, NUM_DIRECTIONS, cfg.input_width, cfg.input_height
        ).to_dict(),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "meta": dict(meta or {}),
    }
    payload.update(training_state)
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def load_failure(exc: Exception) -> str:
    """Why torch.load refused a file, in a few words. torch's weights-only refusal comes with
    advice to load with ``weights_only=False``, which would run code from the file: never shown."""
    text = str(exc).strip()
    if "weights_only" in text or "Weights only load failed" in text:
        return "not a weights-only file: it is corrupt, or holds pickled code or objects"
    first = text.splitlines()[0] if text else type(exc).__name__
    return first[:200]


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checked payload of a checkpoint file (tensors on the CPU)."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: checkpoint file not found; expected {EXPECTED}")
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for corrupt or unsafe files
        raise CheckpointError(
            f"{p}: cannot be read as a safe PyTorch checkpoint ({load_failure(exc)}); "
            f"expected {EXPECTED}"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = f"format {payload.get('format')!r}" if isinstance(payload, dict) else type(payload)
        raise CheckpointError(
            f"{p}: not a DiffDDet checkpoint (found {found}); expected {EXPECTED}"
        )
    if payload.get("version") not in READABLE_VERSIONS:
        raise CheckpointError(
            f"{p}: checkpoint version {payload.get('version')!r} is not supported; "
            f"expected {EXPECTED}"
        )
    for key in ("model_config", "model"):
        if not isinstance(payload.get(key), dict):
            raise CheckpointError(f"{p}: checkpoint has no '{key}' table; expected {EXPECTED}")
    return payload


def recorded_val(payload: dict[str, Any], path: str | Path) -> dict[str, float]:
    """The validation results a checkpoint records (``meta.val``), each a finite number; a
    recorded mAP or accuracy outside [0, 1] is refused."""
    val = payload.get("meta", {}).get("val", {}) if isinstance(payload.get("meta"), dict) else {}
    if not isinstance(val, dict):
        raise PoisonedCheckpointError(f"{path}: meta.val is not a table of validation results")
    checked: dict[str, float] = {}
    for key, value in val.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        bounded = "map" in key or "accuracy" in key
        if not math.isfinite(value) or (bounded and not 0.0 <= value <= 1.0):
            raise PoisonedCheckpointError(
                f"{path}: recorded validation {key} = {value!r}; expected a finite number"
                + (" in [0, 1]" if bounded else "")
            )
        checked[key] = float(value)
    return checked


def operating_point_of(payload: dict[str, Any], path: str | Path) -> OperatingPoint | None:
    """The operating point a checkpoint records (None when it records none: an older file)."""
    raw = payload.get("operating_point")
    if raw is None:
        return None
    try:
        return OperatingPoint.from_dict(raw, str(path))
    except OperatingPointError as exc:
        raise PoisonedCheckpointError(str(exc)) from None


def model_config_of(payload: dict[str, Any], path: str | Path) -> ModelConfig:
    """The network a checkpoint describes, its parts filled in (the paper's for version 1)."""
    raw = dict(payload["model_config"])
    parts = catalogue_of(payload, path).parts
    if raw.get("parts") is not None and list(raw["parts"]) != list(parts):
        raise CheckpointError(
            f"{path}: its model configuration lists the parts {list(raw['parts'])} but its "
            f"catalogue {list(parts)}; expected {EXPECTED}"
        )
    raw["parts"] = list(parts)
    try:
        cfg = parse_model(raw, ModelConfig, f"{Path(path).name} model_config")
    except ConfigError as exc:
        raise CheckpointError(f"{path}: its model configuration is invalid: {exc}") from None
    check_model_size(cfg, path)
    return cfg


def check_model_size(cfg: ModelConfig, path: str | Path) -> None:
    """Refuse a configuration asking for a network larger than :data:`SIZE_LIMITS` /
    :data:`MAX_PARAMETERS`, before any memory is allocated for it."""
    for key, limit in SIZE_LIMITS.items():
        value = getattr(cfg, key)
        largest = max(value) if isinstance(value, tuple) else value
        if largest > limit:
            raise PoisonedCheckpointError(
                f"{path}: model_config.{key} = {value!r} asks for a network larger than this "
                f"program builds (at most {limit})"
            )
    try:
        with torch.device("meta"):  # shapes only: no memory for the weights
            count = sum(p.numel() for p in DiffDDet(cfg).parameters())
    except Exception:  # a part that cannot be built on the meta device: the limits above hold
        return
    if count > MAX_PARAMETERS:
        raise PoisonedCheckpointError(
            f"{path}: model_config describes {count:,} parameters; at most {MAX_PARAMETERS:,}"
        )


def check_finite(state: dict[str, Any], path: str | Path) -> None:
    """Refuse weights holding NaN or infinity (a diverged or tampered training run)."""
    for name, tensor in state.items():
        if (
            isinstance(tensor, torch.Tensor)
            and tensor.is_floating_point()
            and not bool(torch.isfinite(tensor).all())
        ):
            bad = int((~torch.isfinite(tensor)).sum())
            raise PoisonedCheckpointError(
                f"{path}: weights {name} hold {bad} NaN or infinite value(s); expected finite "
                "weights (the training run diverged, or the file was altered)"
            )


def catalogue_of(payload: dict[str, Any], path: str | Path) -> ModelCatalogue:
    """The checked catalogue of a checkpoint payload (version 1: the paper's three parts)."""
    cfg = payload["model_config"]
    size = [cfg.get("input_width", 320), cfg.get("input_height", 256)]
    if payload.get("version") == 1:
        return ModelCatalogue(PAPER_PARTS, NUM_DIRECTIONS, int(size[0]), int(size[1]))
    table = payload.get("catalogue")
    if not isinstance(table, dict):
        raise CheckpointError(f"{path}: checkpoint has no 'catalogue' table; expected {EXPECTED}")
    try:
        parts = check_part_names(table.get("parts") or (), f"{path}: catalogue parts")
    except CatalogueError as exc:
        raise CheckpointError(str(exc)) from None
    directions = table.get("directions")
    if directions != NUM_DIRECTIONS:
        raise CheckpointError(
            f"{path}: its catalogue has {directions!r} direction classes; this version reads "
            f"models of {NUM_DIRECTIONS} (0, 45, 90, 135 degrees)"
        )
    stored = table.get("input_size")
    if stored != size:
        raise CheckpointError(
            f"{path}: its catalogue gives the input size {stored!r} but its model configuration "
            f"{size}; expected {EXPECTED}"
        )
    return ModelCatalogue(parts, NUM_DIRECTIONS, int(size[0]), int(size[1]))


def read_catalogue(path: str | Path) -> ModelCatalogue:
    """What the checkpoint at ``path`` detects, without building its network."""
    return catalogue_of(read_checkpoint(path), path)


def load_state(model: DiffDDet, state: dict[str, Any], path: str | Path) -> None:
    """Load weights strictly, turning missing/unexpected/mis-shaped tensors into one error."""
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = sorted(
        f"{k} {tuple(state[k].shape)} (expected {tuple(own[k].shape)})"
        for k in set(own) & set(state)
        if not isinstance(state[k], torch.Tensor) or state[k].shape != own[k].shape
    )
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"missing {len(missing)} tensors (e.g. {', '.join(missing[:3])})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected (e.g. {', '.join(unexpected[:3])})")
        if wrong:
            parts.append(f"wrong shapes: {'; '.join(wrong[:3])}")
        raise CheckpointError(
            f"{path}: weights do not match the model its configuration describes: "
            + ", ".join(parts)
        )
    model.load_state_dict(state, strict=True)


def load_model(path: str | Path, device: str | torch.device = "cpu") -> tuple[DiffDDet, dict]:
    """Rebuild the network a checkpoint describes and load its weights (eval mode)."""
    payload = read_checkpoint(path)
    recorded_val(payload, path)
    operating_point_of(payload, path)
    cfg = model_config_of(payload, path)
    check_finite(payload["model"], path)
    model = DiffDDet(cfg)
    load_state(model, payload["model"], path)
    model.to(device).eval()
    return model, payload


def load_refiner(
    payload: dict[str, Any], path: str | Path, device: str | torch.device = "cpu"
) -> AngleRefiner | None:
    """The angle refiner a checkpoint carries under ``refiner`` (None when it has none)."""
    stored = payload.get("refiner")
    if stored is None:
        return None
    if not isinstance(stored, dict) or stored.get("format") != REFINER_FORMAT:
        raise CheckpointError(f"{path}: its 'refiner' entry is not an angle refiner")
    try:
        cfg = parse_model(stored.get("config"), RefinerConfig, f"{Path(path).name} refiner")
        refiner = AngleRefiner(cfg)
        refiner.load_state_dict(stored["model"], strict=True)
    except (ConfigError, KeyError, RuntimeError, TypeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CheckpointError(f"{path}: its angle refiner cannot be loaded: {first}") from None
    return refiner.to(device).eval()
