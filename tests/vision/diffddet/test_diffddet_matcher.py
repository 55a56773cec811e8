from __future__ import annotations

import pytest
import torch

from sorter_gui.vision.diffddet.matcher import match

SIZE = torch.tensor([100.0, 100.0, 100.0, 100.0])


def _logits(n: int, k: int = 3) -> torch.Tensor:
    return torch.zeros(n, k)


def test_each_gt_gets_its_matching_prediction() -> None:
    gt = torch.tensor([[10.0, 10.0, 30.0, 30.0], [60.0, 60.0, 90.0, 80.0]])
    preds = torch.tensor(
        [[61.0, 59.0, 89.0, 81.0], [50.0, 0.0, 55.0, 5.0], [11.0, 9.0, 31.0, 30.0]]
    )
    pi, gi = match(_logits(3), preds, torch.tensor([0, 1]), gt, SIZE)
    pairs = dict(zip(gi.tolist(), pi.tolist(), strict=True))
    assert pairs[0] == 2 and pairs[1] == 0
    assert 1 not in pi.tolist()


def test_a_prediction_is_never_matched_twice() -> None:
    gt = torch.tensor([[10.0, 10.0, 30.0, 30.0], [12.0, 12.0, 32.0, 32.0]])
    preds = torch.tensor([[11.0, 11.0, 31.0, 31.0]] * 4)
    pi, gi = match(_logits(4), preds, torch.tensor([0, 0]), gt, SIZE)
    assert len(set(pi.tolist())) == len(pi)
    assert set(gi.tolist()) == {0, 1}  # both GT are covered


@pytest.mark.timeout(120)  # a hang guard only: that the call returns at all is the check
def test_more_objects_than_proposals_terminates() -> None:
    g = 40
    xs = torch.arange(g, dtype=torch.float32) * 2
    gt = torch.stack([xs, xs, xs + 5, xs + 5], dim=1)
    preds = gt[:3] + 0.5
    pi, _ = match(_logits(3), preds, torch.zeros(g, dtype=torch.int64), gt, SIZE)
    assert len(pi) == 3 and len(set(pi.tolist())) == 3


def test_fewer_than_five_proposals() -> None:
    gt = torch.tensor([[10.0, 10.0, 30.0, 30.0]])
    preds = torch.tensor([[10.0, 10.0, 30.0, 30.0], [70.0, 70.0, 90.0, 90.0]])
    pi, gi = match(_logits(2), preds, torch.tensor([1]), gt, SIZE)
    assert pi.tolist() == [0] and gi.tolist() == [0]


def test_no_gt_or_no_predictions() -> None:
    preds = torch.tensor([[10.0, 10.0, 30.0, 30.0]])
    pi, gi = match(_logits(1), preds, torch.zeros(0, dtype=torch.int64), torch.zeros(0, 4), SIZE)
    assert pi.numel() == 0 and gi.numel() == 0
    gt = torch.tensor([[10.0, 10.0, 30.0, 30.0]])
    pi, gi = match(_logits(0), torch.zeros(0, 4), torch.tensor([0]), gt, SIZE)
    assert pi.numel() == 0


def test_far_predictions_still_give_every_gt_one() -> None:
    # nothing overlaps: the fallback still assigns each GT its cheapest prediction
    gt = torch.tensor([[10.0, 10.0, 20.0, 20.0], [70.0, 70.0, 80.0, 80.0]])
    preds = torch.tensor([[40.0, 40.0, 45.0, 45.0], [90.0, 0.0, 99.0, 9.0], [0, 90, 9, 99.0]])
    pi, gi = match(_logits(3), preds, torch.tensor([0, 2]), gt, SIZE)
    assert sorted(gi.tolist()) == [0, 1]
    assert len(set(pi.tolist())) == 2
