"""DiffDDet: ResNet-FPN backbone + DiffusionDet head (+ direction tower), train and infer."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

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
from sorter_gui.vision.diffddet.head import DynamicHead, StageOutput
from sorter_gui.vision.diffddet.losses import (
    angle_loss,
    box_losses,
    class_focal_loss,
    direction_loss,
    vector_angle,
)
from sorter_gui.vision.diffddet.matcher import MatchCosts, match

PIXEL_MEAN_BGR = (103.53, 116.28, 123.675)
PIXEL_STD_BGR = (57.375, 57.12, 58.395)
MIN_BOX_NORM = 1e-3  # proposals narrower than this (normalised) would pool nothing

#: the head's last stage: (features, proposals (1, N, 4) px, time (1,)) → its outputs
HeadFn = Callable[[list[torch.Tensor], torch.Tensor, torch.Tensor], StageOutput]


@dataclass
class Target:
    """Ground truth of one image at network input size: xyxy px, 0-based categories;
    direction -1 and angle NaN where the label has none."""

    boxes: torch.Tensor  # (G, 4) float
    categories: torch.Tensor  # (G,) int64
    directions: torch.Tensor  # (G,) int64, 0..3 or -1
    angles: torch.Tensor | None = None  # (G,) float degrees CCW on screen, NaN unknown


@dataclass
class Prediction:
    boxes: torch.Tensor  # (M, 4) xyxy px at network input size
    scores: torch.Tensor  # (M,)
    categories: torch.Tensor  # (M,)
    directions: torch.Tensor  # (M,) 0..3
    angles: torch.Tensor | None = None  # (M,) degrees in [0, 180) (angle head only)
    angle_confidence: torch.Tensor | None = None  # (M,) length of the angle vector

    def select(self, index: torch.Tensor) -> Prediction:
        return Prediction(
            **{
                f.name: None if (v := getattr(self, f.name)) is None else v[index]
                for f in fields(self)
            }
        )

    @staticmethod
    def concat(parts: list[Prediction]) -> Prediction:
        def cat(name: str) -> torch.Tensor | None:
            values = [getattr(p, name) for p in parts]
            return None if values[0] is None else torch.cat(values)

        return Prediction(**{f.name: cat(f.name) for f in fields(Prediction)})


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
            if bool((target.directions < 0).any()):
                raise ValueError(
                    "label_mode 'combined' needs a direction on every label; this dataset has "
                    "labels without one (train in 'directional' mode)"
                )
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
        outputs = self.head(feats, torch.stack(proposals), torch.cat(times))
        return self.criterion(outputs, targets, size)

    def criterion(
        self, outputs: list[StageOutput], targets: list[Target], size: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        device = size.device
        keys = ("label", "l1", "giou", "direction", "angle")
        sums = {k: torch.zeros((), device=device) for k in keys}
        matched = 0
        for out in outputs:
            logits, boxes, dirs = out.logits, out.boxes, out.directions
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
                    true_dirs = tgt.directions.to(device)[gi]
                    known = true_dirs >= 0
                    sums["direction"] = sums["direction"] + direction_loss(
                        dirs[b][pi][known],
                        true_dirs[known],
                        cfg.direction_loss,
                        cfg.focal_alpha,
                        cfg.focal_gamma,
                    )
                if out.angles is not None and tgt.angles is not None:
                    sums["angle"] = sums["angle"] + angle_loss(
                        out.angles[b][pi], tgt.angles.to(device)[gi]
                    )
                matched += int(pi.numel())
        # normalise by matched predictions per stage, averaged across processes (as DETR)
        num = torch.tensor(float(matched) / len(outputs), device=device)
        if dist.is_available() and dist.is_initialized():
            dist.all_reduce(num)
            num = num / dist.get_world_size()
        num = num.clamp(min=1.0)
        losses = {
            "label": cfg.class_weight * sums["label"] / num,
            "box": (cfg.l1_weight * sums["l1"] + cfg.giou_weight * sums["giou"]) / num,
            "direction": cfg.direction_weight * sums["direction"] / num,
            "angle": cfg.angle_weight * sums["angle"] / num,
        }
        losses["total"] = losses["label"] + losses["box"] + losses["direction"] + losses["angle"]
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
            self.sample(
                [f[i : i + 1] for f in feats],
                size,
                steps,
                renewal_threshold,
                nms_threshold,
                generator,
            )
            for i in range(images.shape[0])
        ]

    def last_stage(
        self, feats: list[torch.Tensor], boxes: torch.Tensor, t: torch.Tensor
    ) -> StageOutput:
        """The head's last stage for proposals ``boxes`` (1, N, 4) px at time ``t`` (1,)."""
        return self.head(feats, boxes, t)[-1]

    @torch.no_grad()
    def sample(
        self,
        feats: list[torch.Tensor],
        size: torch.Tensor,
        steps: int,
        renewal_threshold: float,
        nms_threshold: float,
        generator: torch.Generator | None,
        head: HeadFn | None = None,
    ) -> Prediction:
        """One image's detections from its features: ``steps`` DDIM steps through ``head``
        (default :meth:`last_stage`; an exported head takes the same inputs), box renewal
        between steps, the steps' outputs ensembled, then NMS."""
        head = self.last_stage if head is None else head
        n = self.cfg.num_proposals
        device = size.device
        diff = self.diffusion
        x = torch.randn(n, 4, generator=generator).to(device)
        collected: list[Prediction] = []
        for t, t_next in diff.time_pairs(steps):
            boxes_px = self._norm_to_px(diff.boxes_from_signal(x), size)
            t_tensor = torch.full((1,), t, dtype=torch.int64, device=device)
            last = head(feats, boxes_px[None], t_tensor)
            logits, out_boxes = last.logits[0], last.boxes[0]
            collected.append(self._topk(last, size))
            if t_next < 0:
                break
            x0 = diff.signal_from_boxes(box_xyxy_to_cxcywh(out_boxes / size)).clamp(
                -diff.scale, diff.scale
            )
            eps = diff.predict_noise(x, t, x0)
            if renewal_threshold > 0:
                keep = logits.sigmoid().max(dim=1).values > renewal_threshold
                x0, eps = x0[keep], eps[keep]
            x = diff.ddim_step(x0, eps, t, t_next, generator=generator)
            if x.shape[0] < n:
                fresh = torch.randn(n - x.shape[0], 4, generator=generator).to(device)
                x = torch.cat([x, fresh], dim=0)
        pred = collected[0] if len(collected) == 1 else Prediction.concat(collected)
        keep = batched_nms(pred.boxes, pred.scores, pred.categories, nms_threshold)
        return pred.select(keep)

    def _topk(self, out: StageOutput, size: torch.Tensor) -> Prediction:
        """The N best (proposal, class) pairs, as DiffusionDet's sigmoid inference."""
        logits, boxes = out.logits[0], out.boxes[0]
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
            assert out.directions is not None
            directions = out.directions[0][box_idx].argmax(dim=1)
        angles = confidence = None
        if out.angles is not None:
            angles, confidence = vector_angle(out.angles[0][box_idx])
        return Prediction(chosen, scores, categories, directions, angles, confidence)
