"""The DiffusionDet detection head with DiffDDet's direction tower.

Each stage: RoIAlign 7x7 → self-attention across proposals → dynamic instance interaction →
FFN → time modulation → towers (class, box, and direction). Stages are unshared; each
stage's boxes are detached and become the next stage's proposals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.pooler import LevelPooler

BOX_DELTA_WEIGHTS = (2.0, 2.0, 1.0, 1.0)
SCALE_CLAMP = math.log(100000.0 / 16)


def sinusoidal_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """(B,) time steps → (B, dim) sinusoidal features."""
    half = dim // 2
    freq = torch.exp(
        torch.arange(half, device=t.device, dtype=torch.float32) * -(math.log(10000.0) / (half - 1))
    )
    args = t.float()[:, None] * freq[None]
    return torch.cat([args.sin(), args.cos()], dim=-1)


def apply_deltas(deltas: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Box deltas (R, 4) relative to xyxy boxes (R, 4) → xyxy boxes, weights (2, 2, 1, 1)."""
    boxes = boxes.to(deltas.dtype)
    widths = boxes[:, 2] - boxes[:, 0]
    heights = boxes[:, 3] - boxes[:, 1]
    cx = boxes[:, 0] + 0.5 * widths
    cy = boxes[:, 1] + 0.5 * heights
    wx, wy, ww, wh = BOX_DELTA_WEIGHTS
    dx = deltas[:, 0] / wx
    dy = deltas[:, 1] / wy
    dw = (deltas[:, 2] / ww).clamp(max=SCALE_CLAMP)
    dh = (deltas[:, 3] / wh).clamp(max=SCALE_CLAMP)
    pcx = dx * widths + cx
    pcy = dy * heights + cy
    pw = torch.exp(dw) * widths
    ph = torch.exp(dh) * heights
    return torch.stack([pcx - 0.5 * pw, pcy - 0.5 * ph, pcx + 0.5 * pw, pcy + 0.5 * ph], dim=1)


def _tower(d: int, depth: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for _ in range(depth):
        layers += [nn.Linear(d, d, bias=False), nn.LayerNorm(d), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class DynamicConv(nn.Module):
    """Dynamic instance interaction: per-proposal 1x1 'convolutions' over its RoI feature."""

    def __init__(self, d: int, dim_dynamic: int, pooler_resolution: int) -> None:
        super().__init__()
        self.d = d
        self.dim_dynamic = dim_dynamic
        self.num_params = d * dim_dynamic
        self.dynamic_layer = nn.Linear(d, 2 * self.num_params)
        self.norm1 = nn.LayerNorm(dim_dynamic)
        self.norm2 = nn.LayerNorm(d)
        self.out_layer = nn.Linear(d * pooler_resolution**2, d)
        self.norm3 = nn.LayerNorm(d)
        self.act = nn.ReLU(inplace=True)

    def forward(self, pro_features: torch.Tensor, roi_features: torch.Tensor) -> torch.Tensor:
        """pro_features (R, d), roi_features (S*S, R, d) → (R, d)."""
        features = roi_features.permute(1, 0, 2)  # (R, S*S, d)
        params = self.dynamic_layer(pro_features)
        p1 = params[:, : self.num_params].view(-1, self.d, self.dim_dynamic)
        p2 = params[:, self.num_params :].view(-1, self.dim_dynamic, self.d)
        features = self.act(self.norm1(torch.bmm(features, p1)))
        features = self.act(self.norm2(torch.bmm(features, p2)))
        return self.act(self.norm3(self.out_layer(features.flatten(1))))


@dataclass
class StageOutput:
    """One stage's outputs; ``angles`` are (cos 2θ, sin 2θ) vectors, not normalised."""

    logits: torch.Tensor
    boxes: torch.Tensor
    directions: torch.Tensor | None
    angles: torch.Tensor | None
    features: torch.Tensor


class HeadStage(nn.Module):
    """One refinement stage."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        d = cfg.hidden_dim
        self.d = d
        self.self_attn = nn.MultiheadAttention(d, cfg.num_heads, dropout=0.0)
        self.inst_interact = DynamicConv(d, cfg.dim_dynamic, cfg.pooler_resolution)
        self.linear1 = nn.Linear(d, cfg.dim_feedforward)
        self.linear2 = nn.Linear(cfg.dim_feedforward, d)
        self.norm1 = nn.LayerNorm(d)
        self.norm2 = nn.LayerNorm(d)
        self.norm3 = nn.LayerNorm(d)
        self.act = nn.ReLU(inplace=True)
        self.block_time_mlp = nn.Sequential(nn.SiLU(), nn.Linear(4 * d, 2 * d))
        self.cls_tower = _tower(d, 1)
        self.reg_tower = _tower(d, 3)
        self.class_logits = nn.Linear(d, cfg.num_classes)
        self.bbox_deltas = nn.Linear(d, 4)
        self.has_direction = cfg.has_direction_head
        if self.has_direction:
            self.dir_tower = _tower(d, 1)
            self.direction_logits = nn.Linear(d, 4)
        self.has_angle = cfg.angle_head
        if self.has_angle:
            self.angle_vector = nn.Linear(d, 2)

    def forward(
        self,
        features: list[torch.Tensor],
        boxes: torch.Tensor,
        pro_features: torch.Tensor | None,
        pooler: LevelPooler,
        time_emb: torch.Tensor,
    ) -> StageOutput:
        """boxes (B, N, 4) xyxy px → class logits (B, N, K), boxes (B, N, 4), direction
        logits (B, N, 4) and angle vectors (B, N, 2) (or None), proposal features (B*N, d)."""
        b, n = boxes.shape[:2]
        roi = pooler(features, list(boxes.unbind(0)))  # (B*N, d, S, S)
        roi = roi.view(b * n, self.d, -1).permute(2, 0, 1)  # (S*S, B*N, d)
        if pro_features is None:
            pro_features = roi.mean(0)
        # self-attention across the proposals of each image: (N, B, d)
        pro = pro_features.view(b, n, self.d).permute(1, 0, 2)
        attn = self.self_attn(pro, pro, value=pro, need_weights=False)[0]
        pro = self.norm1(pro + attn)
        pro = pro.permute(1, 0, 2).reshape(b * n, self.d)
        obj = self.norm2(pro + self.inst_interact(pro, roi))
        obj = self.norm3(obj + self.linear2(self.act(self.linear1(obj))))
        scale, shift = self.block_time_mlp(time_emb).repeat_interleave(n, dim=0).chunk(2, dim=1)
        fc = obj * (scale + 1) + shift
        logits = self.class_logits(self.cls_tower(fc))
        deltas = self.bbox_deltas(self.reg_tower(fc))
        new_boxes = apply_deltas(deltas, boxes.reshape(-1, 4))
        dir_logits = angle = None
        if self.has_direction:
            dir_features = self.dir_tower(fc)
            dir_logits = self.direction_logits(dir_features).view(b, n, 4)
            if self.has_angle:
                angle = self.angle_vector(dir_features).view(b, n, 2)
        return StageOutput(logits.view(b, n, -1), new_boxes.view(b, n, 4), dir_logits, angle, obj)


class DynamicHead(nn.Module):
    """All stages plus the time embedding; returns every stage's outputs (deep supervision)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        d = cfg.hidden_dim
        self.d = d
        self.pooler = LevelPooler(
            cfg.pooler_resolution,
            sampling_ratio=cfg.pooler_sampling_ratio,
            canonical_size=cfg.pooler_canonical_size,
        )
        self.time_mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, 4 * d))
        self.stages = nn.ModuleList(HeadStage(cfg) for _ in range(cfg.num_stages))
        self._init_parameters(cfg)

    def _init_parameters(self, cfg: ModelConfig) -> None:
        # Explicit per-layer initialisation. The original sets every parameter whose last
        # dimension equals the class count to the focal prior, which with 3-4 classes also
        # hits the 4-wide box-delta and direction biases; here each bias is set on purpose.
        for p in self.parameters():
            if p.dim() > 1:
                nn.init.xavier_uniform_(p)
        class_prior = -math.log((1 - cfg.prior_prob) / cfg.prior_prob)
        for stage in self.stages:
            nn.init.constant_(stage.class_logits.bias, class_prior)
            nn.init.zeros_(stage.bbox_deltas.bias)
            nn.init.normal_(stage.bbox_deltas.weight, std=1e-3)
            if stage.has_direction:
                # one of four directions is true for every matched box: prior 1/4
                nn.init.constant_(stage.direction_logits.bias, -math.log(3.0))
            if stage.has_angle:
                nn.init.zeros_(stage.angle_vector.bias)
                nn.init.normal_(stage.angle_vector.weight, std=1e-3)

    def forward(
        self, features: list[torch.Tensor], boxes: torch.Tensor, t: torch.Tensor
    ) -> list[StageOutput]:
        time_emb = self.time_mlp(sinusoidal_embedding(t, self.d))
        outputs = []
        pro_features = None
        for stage in self.stages:
            out = stage(features, boxes, pro_features, self.pooler, time_emb)
            outputs.append(out)
            pro_features = out.features
            boxes = out.boxes.detach()
        return outputs
