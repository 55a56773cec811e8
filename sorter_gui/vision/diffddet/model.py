"""DiffDDet: ResNet-FPN backbone + DiffusionDet head (+ direction tower), train and infer."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn
from torchvision.ops import batched_nms

from sorter_gui.vision.diffddet.backbone import Backbone
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.diffusion import (
    BoxDiffusion,
    box_cxcywh_to_xyxy,
    box_xyxy_to_cxcywh,
)
from sorter_gui.vision.diffddet.head import DynamicHead
from sorter_gui.vision.diffddet.losses import box_losses, class_focal_loss, direction_loss
from sorter_gui.vision.diffddet.matcher import MatchCosts, match

PIXEL_MEAN_BGR = (103.53, 116.28, 123.675)
PIXEL_STD_BGR = (57.375, 57.12, 58.395)
MIN_BOX_NORM = 1e-3  # proposals narrower than this (normalised) would pool nothing


@dataclass
class Target:
    """Ground truth of one image at network input size: xyxy px, 0-based categories."""

    boxes: torch.Tensor  # (G, 4) float
    categories: torch.Tensor  # (G,) int64, 0..2
    directions: torch.Tensor  # (G,) int64, 0..3


@dataclass
class Prediction:
    boxes: torch.Tensor  # (M, 4) xyxy px at network input size
    scores: torch.Tensor  # (M,)
    categories: torch.Tensor  # (M,) 0..2
    directions: torch.Tensor  # (M,) 0..3


class DiffDDet(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.backbone = Backbone(cfg)
        self.head = DynamicHead(cfg)
        self.diffusion = BoxDiffusion(cfg.timesteps, cfg.signal_scale)
        self.costs = MatchCosts(
            cls=cfg.class_weight,
            l1=cfg.l1_weight,
            giou=cfg.giou_weight,
            alpha=cfg.focal_alpha,
            gamma=cfg.focal_gamma,
        )
        self.register_buffer("pixel_mean", torch.tensor(PIXEL_MEAN_BGR).view(1, 3, 1, 1), False)
        self.register_buffer("pixel_std", torch.tensor(PIXEL_STD_BGR).view(1, 3, 1, 1), False)

    # --- shared -------------------------------------------------------------------------
    def features(self, images: torch.Tensor) -> list[torch.Tensor]:
        """images: (B, 3, H, W) float BGR 0..255 at the network input size."""
        return self.backbone((images - self.pixel_mean) / self.pixel_std)

    def _size_xyxy(self, images: torch.Tensor) -> torch.Tensor:
        h, w = images.shape[-2:]
        return torch.tensor([w, h, w, h], dtype=torch.float32, device=images.device)

    def _norm_to_px(self, cxcywh: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
        cxcywh = torch.cat([cxcywh[..., :2], cxcywh[..., 2:].clamp(min=MIN_BOX_NORM)], dim=-1)
        return box_cxcywh_to_xyxy(cxcywh) * size

    def class_labels(self, target: Target) -> torch.Tensor:
        if self.cfg.label_mode == "combined":
            return target.categories * 4 + target.directions
        return target.categories

    # --- training -------------------------------------------------------------------------
    def forward(
        self, images: torch.Tensor, targets: list[Target], generator: torch.Generator | None = None
    ) -> dict[str, torch.Tensor]:
        """Losses for one batch (weighted components and ``total``)."""
        size = self._size_xyxy(images)
        proposals, times = [], []
        for tgt in targets:
            gt = box_xyxy_to_cxcywh(tgt.boxes.float() / size)
            boxes, t = self.diffusion.corrupt(gt, self.cfg.num_proposals, generator)
            proposals.append(self._norm_to_px(boxes, size))
            times.append(t)
        feats = self.features(images)
        all_logits, all_boxes, all_dirs = self.head(feats, torch.stack(proposals), torch.cat(times))
        return self.criterion(all_logits, all_boxes, all_dirs, targets, size)

    def criterion(
        self,
        all_logits: list[torch.Tensor],
        all_boxes: list[torch.Tensor],
        all_dirs: list[torch.Tensor | None],
        targets: list[Target],
        size: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        device = size.device
        sums = {k: torch.zeros((), device=device) for k in ("label", "l1", "giou", "direction")}
        matched = 0
        for logits, boxes, dirs in zip(all_logits, all_boxes, all_dirs, strict=True):
            for b, tgt in enumerate(targets):
                labels = self.class_labels(tgt).to(device)
                gt_boxes = tgt.boxes.to(device).float()
                pi, gi = match(logits[b], boxes[b], labels, gt_boxes, size, self.costs)
                target_classes = torch.full(
                    (logits.shape[1],), -1, dtype=torch.int64, device=device
                )
                target_classes[pi] = labels[gi]
                sums["label"] = sums["label"] + class_focal_loss(
                    logits[b], target_classes, cfg.focal_alpha, cfg.focal_gamma
                )
                l1, giou = box_losses(boxes[b][pi], gt_boxes[gi], size)
                sums["l1"] = sums["l1"] + l1
                sums["giou"] = sums["giou"] + giou
                if dirs is not None:
                    sums["direction"] = sums["direction"] + direction_loss(
                        dirs[b][pi],
                        tgt.directions.to(device)[gi],
                        cfg.direction_loss,
                        cfg.focal_alpha,
                        cfg.focal_gamma,
                    )
                matched += int(pi.numel())
        # normalise by matched predictions per stage, averaged across processes (as DETR)
        num = torch.tensor(float(matched) / len(all_logits), device=device)
        if dist.is_available() and dist.is_initialized():
            dist.all_reduce(num)
            num = num / dist.get_world_size()
        num = num.clamp(min=1.0)
        losses = {
            "label": cfg.class_weight * sums["label"] / num,
            "box": (cfg.l1_weight * sums["l1"] + cfg.giou_weight * sums["giou"]) / num,
            "direction": cfg.direction_weight * sums["direction"] / num,
        }
        losses["total"] = losses["label"] + losses["box"] + losses["direction"]
        return losses

    # --- inference ------------------------------------------------------------------------
    @torch.no_grad()
    def predict(
        self,
        images: torch.Tensor,
        steps: int = 1,
        renewal_threshold: float = 0.5,
        nms_threshold: float = 0.5,
        generator: torch.Generator | None = None,
    ) -> list[Prediction]:
        """DDIM sampling with box renewal; multi-step outputs are ensembled, then NMS."""
        size = self._size_xyxy(images)
        feats = self.features(images)
        return [
            self._predict_one(
                [f[i : i + 1] for f in feats],
                size,
                steps,
                renewal_threshold,
                nms_threshold,
                generator,
            )
            for i in range(images.shape[0])
        ]

    def _predict_one(
        self,
        feats: list[torch.Tensor],
        size: torch.Tensor,
        steps: int,
        renewal_threshold: float,
        nms_threshold: float,
        generator: torch.Generator | None,
    ) -> Prediction:
        n = self.cfg.num_proposals
        device = size.device
        diff = self.diffusion
        x = torch.randn(n, 4, generator=generator).to(device)
        collected: list[Prediction] = []
        for t, t_next in diff.time_pairs(steps):
            boxes_px = self._norm_to_px(diff.boxes_from_signal(x), size)
            t_tensor = torch.full((1,), t, dtype=torch.int64, device=device)
            all_logits, all_boxes, all_dirs = self.head(feats, boxes_px[None], t_tensor)
            logits, out_boxes = all_logits[-1][0], all_boxes[-1][0]
            dirs = all_dirs[-1][0] if all_dirs[-1] is not None else None
            x0 = diff.signal_from_boxes(box_xyxy_to_cxcywh(out_boxes / size)).clamp(
                -diff.scale, diff.scale
            )
            eps = diff.predict_noise(x, t, x0)
            collected.append(self._topk(logits, out_boxes, dirs, size))
            if t_next < 0:
                break
            if renewal_threshold > 0:
                keep = logits.sigmoid().max(dim=1).values > renewal_threshold
                x0, eps = x0[keep], eps[keep]
            x = diff.ddim_step(x0, eps, t, t_next, generator=generator)
            if x.shape[0] < n:
                fresh = torch.randn(n - x.shape[0], 4, generator=generator).to(device)
                x = torch.cat([x, fresh], dim=0)
        pred = Prediction(
            *(
                torch.cat(parts)
                for parts in zip(
                    *((p.boxes, p.scores, p.categories, p.directions) for p in collected),
                    strict=True,
                )
            )
        )
        keep = batched_nms(pred.boxes, pred.scores, pred.categories, nms_threshold)
        return Prediction(
            pred.boxes[keep], pred.scores[keep], pred.categories[keep], pred.directions[keep]
        )

    def _topk(
        self,
        logits: torch.Tensor,
        boxes: torch.Tensor,
        dirs: torch.Tensor | None,
        size: torch.Tensor,
    ) -> Prediction:
        """The N best (proposal, class) pairs, as DiffusionDet's sigmoid inference."""
        n, k = logits.shape
        scores, idx = logits.float().sigmoid().flatten().topk(n, sorted=False)
        labels = idx % k
        box_idx = torch.div(idx, k, rounding_mode="floor")
        chosen = boxes[box_idx].float()
        chosen = torch.minimum(chosen.clamp(min=0), size)
        if self.cfg.label_mode == "combined":
            categories = torch.div(labels, 4, rounding_mode="floor")
            directions = labels % 4
        else:
            categories = labels
            assert dirs is not None
            directions = dirs[box_idx].argmax(dim=1)
        return Prediction(chosen, scores, categories, directions)
