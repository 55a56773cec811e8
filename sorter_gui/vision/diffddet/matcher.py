"""Dynamic-k (SimOTA-style) matching of predictions to ground truth, one image at a time.

Unlike the original, this never loops forever (more objects than proposals) and works with
fewer than five proposals.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torchvision.ops import box_iou, generalized_box_iou

from sorter_gui.vision.diffddet.diffusion import box_xyxy_to_cxcywh

OUTSIDE_COST = 100.0
NOT_FG_COST = 10000.0


@dataclass(frozen=True)
class MatchCosts:
    cls: float = 2.0
    l1: float = 5.0
    giou: float = 2.0
    alpha: float = 0.25
    gamma: float = 2.0
    center_radius: float = 2.5
    top_candidates: int = 5


def _in_boxes_and_centers(
    pred_xyxy: torch.Tensor, gt_xyxy: torch.Tensor, radius: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """(fg (N,), in_both (N, G)): prediction centres inside a GT box and/or its centre region."""
    centres = box_xyxy_to_cxcywh(pred_xyxy)[:, :2]
    cx, cy = centres[:, 0:1], centres[:, 1:2]
    in_box = (
        (cx > gt_xyxy[None, :, 0])
        & (cx < gt_xyxy[None, :, 2])
        & (cy > gt_xyxy[None, :, 1])
        & (cy < gt_xyxy[None, :, 3])
    )
    gt = box_xyxy_to_cxcywh(gt_xyxy)
    half_w = radius * gt[:, 2][None]
    half_h = radius * gt[:, 3][None]
    in_centre = (
        (cx > gt[None, :, 0] - half_w)
        & (cx < gt[None, :, 0] + half_w)
        & (cy > gt[None, :, 1] - half_h)
        & (cy < gt[None, :, 1] + half_h)
    )
    fg = (in_box | in_centre).any(dim=1)
    return fg, in_box & in_centre


@torch.no_grad()
def match(
    logits: torch.Tensor,
    pred_xyxy: torch.Tensor,
    gt_labels: torch.Tensor,
    gt_xyxy: torch.Tensor,
    image_size_xyxy: torch.Tensor,
    costs: MatchCosts = MatchCosts(),
) -> tuple[torch.Tensor, torch.Tensor]:
    """Match one image.

    logits (N, K), pred_xyxy (N, 4) px, gt_labels (G,), gt_xyxy (G, 4) px, image_size_xyxy (4,).
    Returns (pred_idx, gt_idx): 1-D index tensors of equal length, each prediction at most once.
    """
    n, g = pred_xyxy.shape[0], gt_xyxy.shape[0]
    empty = torch.zeros(0, dtype=torch.int64, device=pred_xyxy.device)
    if n == 0 or g == 0:
        return empty, empty
    prob = logits.float().sigmoid()[:, gt_labels]  # (N, G)
    neg = (1 - costs.alpha) * prob**costs.gamma * -(1 - prob + 1e-8).log()
    pos = costs.alpha * (1 - prob) ** costs.gamma * -(prob + 1e-8).log()
    cost_cls = pos - neg
    pred_n = pred_xyxy.float() / image_size_xyxy
    gt_n = gt_xyxy.float() / image_size_xyxy
    cost_l1 = torch.cdist(pred_n, gt_n, p=1)
    cost_giou = -generalized_box_iou(pred_xyxy.float(), gt_xyxy.float())
    fg, in_both = _in_boxes_and_centers(pred_xyxy.float(), gt_xyxy.float(), costs.center_radius)
    cost = (
        costs.cls * cost_cls
        + costs.l1 * cost_l1
        + costs.giou * cost_giou
        + OUTSIDE_COST * (~in_both).float()
    )
    cost[~fg] += NOT_FG_COST
    cost = torch.nan_to_num(cost, nan=NOT_FG_COST * 10, posinf=NOT_FG_COST * 10)

    iou = box_iou(pred_xyxy.float(), gt_xyxy.float())
    top = min(costs.top_candidates, n)
    k_per_gt = iou.topk(top, dim=0).values.sum(0).int().clamp(min=1, max=n)

    matching = torch.zeros(n, g, dtype=torch.bool, device=cost.device)
    for j in range(g):
        idx = cost[:, j].topk(int(k_per_gt[j]), largest=False).indices
        matching[idx, j] = True
    # a prediction matched to several GT keeps the cheapest
    multi = matching.sum(1) > 1
    if multi.any():
        best = cost[multi].argmin(dim=1)
        matching[multi] = False
        matching[multi.nonzero().squeeze(1), best] = True
    # GT left without a prediction take their cheapest prediction that is free, or that
    # belongs to a GT with more than one; bounded: each GT is visited once
    for j in (matching.sum(0) == 0).nonzero().flatten().tolist():
        owners = matching.sum(0)
        owner_of = torch.where(matching.any(1), matching.float().argmax(1), -1)
        free = owner_of < 0
        spare = (owner_of >= 0) & (owners.clamp(min=0)[owner_of.clamp(min=0)] > 1)
        candidates = (free | spare).nonzero().flatten()
        if candidates.numel() == 0:
            break
        i = candidates[cost[candidates, j].argmin()]
        matching[i] = False
        matching[i, j] = True
    pred_idx, gt_idx = matching.nonzero(as_tuple=True)
    return pred_idx, gt_idx
