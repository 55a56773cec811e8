"""RoI pooling over FPN levels with the original level rule and aligned RoIAlign.

torchvision's MultiScaleRoIAlign uses ``aligned=False``; DiffusionDet (detectron2's
ROIPooler) uses ``aligned=True`` and the FPN paper's level assignment, reproduced here.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torchvision.ops import roi_align


def assign_levels(
    boxes: torch.Tensor, min_level: int, max_level: int, canonical_size: float = 224.0
) -> torch.Tensor:
    """Level index (0-based from ``min_level``) per box: floor(4 + log2(sqrt(area) / 224))."""
    sizes = torch.sqrt(((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])).clamp(min=1e-8))
    levels = torch.floor(4 + torch.log2(sizes / canonical_size + 1e-8))
    return (levels.clamp(min=min_level, max=max_level) - min_level).to(torch.int64)


class LevelPooler(nn.Module):
    """RoI features (R, C, S, S) for per-image boxes from FPN features p2..p5."""

    def __init__(
        self,
        output_size: int,
        strides: tuple[int, ...] = (4, 8, 16, 32),
        sampling_ratio: int = 2,
        canonical_size: float = 224.0,
    ) -> None:
        super().__init__()
        self.output_size = output_size
        self.scales = [1.0 / s for s in strides]
        self.min_level = round(math.log2(strides[0]))
        self.max_level = round(math.log2(strides[-1]))
        self.sampling_ratio = sampling_ratio
        self.canonical_size = canonical_size

    def forward(self, features: list[torch.Tensor], boxes: list[torch.Tensor]) -> torch.Tensor:
        rois = torch.cat(
            [torch.cat([torch.full_like(b[:, :1], i), b], dim=1) for i, b in enumerate(boxes)]
        )
        levels = assign_levels(rois[:, 1:], self.min_level, self.max_level, self.canonical_size)
        # every level pools its own boxes (none is skipped, so the traced graph has them all);
        # the pooled rows come back in the boxes' order through the inverse permutation
        order, pooled = [], []
        for level, (feature, scale) in enumerate(zip(features, self.scales, strict=True)):
            idx = torch.nonzero(levels == level).squeeze(1)
            order.append(idx)
            pooled.append(
                roi_align(
                    feature,
                    rois[idx].to(feature.dtype),
                    output_size=self.output_size,
                    spatial_scale=scale,
                    sampling_ratio=self.sampling_ratio,
                    aligned=True,
                )
            )
        return torch.cat(pooled)[torch.argsort(torch.cat(order))]
