"""Model and training configuration of DiffDDet (pydantic over TOML).

A training config file has two tables, ``[model]`` and ``[train]``; the model table is also
stored inside every checkpoint so that a checkpoint rebuilds exactly the network it holds.

``[model] parts`` is the catalogue, the part names in class order. A training config normally
leaves it out: the run takes it from its training data (and every checkpoint records it). A
network built without one has the paper's three parts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator

from sorter_gui.config import StrictModel, load_toml
from sorter_gui.domain.angles import NUM_DIRECTIONS
from sorter_gui.domain.catalogue import PAPER_PARTS, CatalogueError, check_part_names

DirectionLoss = Literal["sfcl", "sfcl-eq8", "focal"]
LabelMode = Literal["directional", "combined"]


class ModelConfig(StrictModel):
    """The network: backbone, head, diffusion and loss settings."""

    input_width: int = Field(320, ge=32, le=4096, description="network input size, pixels")
    input_height: int = Field(256, ge=32, le=4096)
    # backbone: a ResNet built from torchvision's blocks with configurable widths and depths
    block: Literal["basic", "bottleneck"] = "basic"
    layers: tuple[int, int, int, int] = (2, 2, 2, 2)
    widths: tuple[int, int, int, int] = (16, 32, 64, 128)
    stem_width: int = Field(16, ge=4)
    # FPN / head
    hidden_dim: int = Field(64, ge=8, description="FPN channels = head width d")
    num_stages: int = Field(3, ge=1, le=12)
    num_heads: int = Field(4, ge=1)
    dim_feedforward: int = Field(256, ge=8)
    dim_dynamic: int = Field(32, ge=4)
    pooler_resolution: int = Field(7, ge=2)
    pooler_canonical_size: float = Field(224.0, gt=0)
    pooler_sampling_ratio: int = Field(
        2,
        ge=1,
        le=4,
        description="RoIAlign samples per bin side (an inference setting like the proposal "
        "count; 1 reads each bin's centre: a quarter of the pooling's work)",
    )
    num_proposals: int = Field(100, ge=1, le=5000)
    # diffusion
    timesteps: int = Field(1000, ge=10)
    signal_scale: float = Field(2.0, gt=0)
    # labels and losses
    label_mode: LabelMode = "directional"
    direction_loss: DirectionLoss = "sfcl"
    focal_alpha: float = Field(0.25, ge=0, le=1)
    focal_gamma: float = Field(2.0, ge=0)
    class_weight: float = 2.0
    l1_weight: float = 5.0
    giou_weight: float = 2.0
    direction_weight: float = 2.0
    # a continuous angle regressed on (cos 2θ, sin 2θ) from the direction tower; False in
    # checkpoints written before it existed
    angle_head: bool = False
    angle_weight: float = Field(2.0, ge=0)
    prior_prob: float = Field(0.01, gt=0, lt=1)
    # the catalogue: part names in class order (None: from the training data; the paper's
    # three parts for a network built without one)
    parts: tuple[str, ...] | None = None

    @field_validator("parts")
    @classmethod
    def _check_parts(cls, value: tuple[str, ...] | None) -> tuple[str, ...] | None:
        if value is None:
            return None
        try:
            return check_part_names(value, "parts")
        except CatalogueError as exc:
            raise ValueError(str(exc)) from None

    @model_validator(mode="after")
    def _check(self) -> ModelConfig:
        if self.hidden_dim % self.num_heads:
            raise ValueError(
                f"hidden_dim ({self.hidden_dim}) must be divisible by num_heads ({self.num_heads})"
            )
        if self.angle_head and self.label_mode != "directional":
            raise ValueError("angle_head needs label_mode = 'directional' (its direction tower)")
        return self

    @property
    def catalogue(self) -> tuple[str, ...]:
        """The part names the class tower scores, in order."""
        return PAPER_PARTS if self.parts is None else self.parts

    @property
    def num_categories(self) -> int:
        return len(self.catalogue)

    @property
    def num_classes(self) -> int:
        """Width of the class tower: one per part, or part x direction (combined labels)."""
        k = self.num_categories
        return k * NUM_DIRECTIONS if self.label_mode == "combined" else k

    @property
    def has_direction_head(self) -> bool:
        return self.label_mode == "directional"


class TrainConfig(StrictModel):
    """Optimisation settings."""

    iterations: int = Field(6000, ge=1)
    batch_size: int = Field(4, ge=1)
    lr: float = Field(2.5e-4, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    warmup_iterations: int = Field(200, ge=0)
    lr_drop_at: tuple[float, ...] = Field((0.75, 0.92), description="fractions of iterations")
    grad_clip: float = Field(1.0, gt=0)
    checkpoint_every: int = Field(250, ge=1)
    snapshot_every: int | None = Field(
        None, ge=1, description="also keep the weights every N iterations (iter_NNNNNN.pt)"
    )
    val_every: int = Field(1000, ge=1)
    val_images: int = Field(100, ge=1, description="at most this many val images per check")
    log_every: int = Field(10, ge=1)
    seed: int = 0
    num_workers: int = Field(
        1, ge=0, le=1, description="a thread making the next batch while this one trains (0: none)"
    )
    threads: int = Field(0, ge=0, description="torch CPU threads; 0 leaves torch's default")
    augment: bool = True
    amp: bool = Field(True, description="mixed precision, used only on CUDA")
    max_hours: float | None = Field(None, gt=0, description="stop (resumably) after this long")
    target_precision: float | None = Field(
        0.98,
        ge=0,
        le=1,
        description="the operating point: the score threshold of the highest validation recall "
        "at this precision (none reaching it, or unset: the best F1)",
    )
    holdout_fraction: float = Field(
        0.2,
        gt=0,
        lt=1,
        description="without a validation set, this seeded share of the training images is "
        "held out to choose the checkpoint and the operating point",
    )
    minutes: float | None = Field(
        None,
        gt=0,
        description="time budget of the whole run: it stops there, keeping its best validated "
        "weights; warm-up aside, lr_drop_at then counts fractions of whichever of iterations "
        "or minutes ends the run first",
    )


class RunConfig(StrictModel):
    model: ModelConfig = ModelConfig()
    train: TrainConfig = TrainConfig()


def load_run_config(path: str | Path) -> RunConfig:
    return load_toml(path, RunConfig)
