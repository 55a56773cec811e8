"""Fine-tuning: a new run that starts from a checkpoint's network and weights.

``finetune_model_config`` is the network of a checkpoint as a training ``[model]`` table: its
parts left open (the run takes them from its data) and the proposals it was trained with (an
exported file stores the inference count). ``resize_class_tower`` fits the checkpoint's class
logits to another catalogue: a part kept by name keeps its rows (weight and bias, in each stage),
a new part keeps the fresh network's rows (the focal prior), a dropped part's rows go.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from sorter_gui.domain.angles import NUM_DIRECTIONS
from sorter_gui.vision.diffddet.checkpoint import model_config_of, read_checkpoint
from sorter_gui.vision.diffddet.config import LabelMode, ModelConfig

log = logging.getLogger(__name__)

CLASS_TENSORS = ("class_logits.weight", "class_logits.bias")


def finetune_model_config(path: str | Path) -> ModelConfig:
    """The ``[model]`` of a fine-tuning run from the checkpoint at ``path``: its network with
    the proposals, input size and RoIAlign sampling it was trained at (``export`` may set others
    for inference)."""
    payload = read_checkpoint(path)
    cfg = model_config_of(payload, path)
    update: dict[str, Any] = {"parts": None}
    meta = payload.get("meta", {})
    trained = meta.get("trained_proposals")
    if isinstance(trained, int) and trained > 0:
        update["num_proposals"] = trained
    size = meta.get("trained_input")
    if isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) for v in size):
        update["input_width"], update["input_height"] = size
    ratio = meta.get("trained_sampling_ratio")
    if isinstance(ratio, int) and ratio > 0:
        update["pooler_sampling_ratio"] = ratio
    return ModelConfig.model_validate({**cfg.model_dump(), **update})


def class_rows(
    old_parts: Sequence[str], new_parts: Sequence[str], label_mode: LabelMode
) -> dict[int, int]:
    """For each class-logit row of the new catalogue whose part the old one has, the old row."""
    per = NUM_DIRECTIONS if label_mode == "combined" else 1
    rows = {}
    for k, name in enumerate(new_parts):
        if name in old_parts:
            j = list(old_parts).index(name)
            for d in range(per):
                rows[k * per + d] = j * per + d
    return rows


def is_class_tensor(key: str) -> bool:
    return key.endswith(CLASS_TENSORS)


def resize_class_tower(
    state: Mapping[str, torch.Tensor],
    old_parts: Sequence[str],
    own: Mapping[str, torch.Tensor],
    new_parts: Sequence[str],
    label_mode: LabelMode,
) -> dict[str, torch.Tensor]:
    """``state``'s class-logit tensors refitted to ``new_parts``, starting from ``own`` (the new
    network's freshly initialised tensors); other tensors are not returned. A tensor whose
    feature width differs from the new network's is left out (nothing fits)."""
    rows = class_rows(old_parts, new_parts, label_mode)
    fitted = {}
    for key, mine in own.items():
        if not is_class_tensor(key) or key not in state:
            continue
        theirs = state[key]
        if not isinstance(theirs, torch.Tensor) or theirs.shape[1:] != mine.shape[1:]:
            continue
        out = mine.detach().clone()
        for new_row, old_row in rows.items():
            if old_row < theirs.shape[0]:
                out[new_row] = theirs[old_row].to(out.dtype)
        fitted[key] = out
    return fitted


def describe_resize(old_parts: Sequence[str], new_parts: Sequence[str]) -> str:
    kept = [n for n in new_parts if n in old_parts]
    new = [n for n in new_parts if n not in old_parts]
    dropped = [n for n in old_parts if n not in new_parts]
    return f"class tower: kept {', '.join(kept) or 'none'}; new {', '.join(new) or 'none'}" + (
        f"; dropped {', '.join(dropped)}" if dropped else ""
    )
