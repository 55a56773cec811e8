from __future__ import annotations

import pytest
import torch

from sorter_gui.vision.diffddet.config import ModelConfig


@pytest.fixture(autouse=True)
def _few_threads():
    # the machine is shared: tests never take every core
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def tiny_cfg() -> ModelConfig:
    return ModelConfig(
        input_width=96,
        input_height=64,
        widths=(8, 16, 16, 16),
        stem_width=8,
        layers=(1, 1, 1, 1),
        hidden_dim=32,
        num_heads=4,
        dim_feedforward=64,
        dim_dynamic=8,
        num_stages=2,
        num_proposals=12,
    )
