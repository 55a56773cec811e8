from __future__ import annotations

import math

import pytest
import torch

from sorter_gui.vision.diffddet.losses import (
    circle_alpha,
    cyclic_distance,
    direction_loss,
    sfcl_loss,
)


def _sig(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def test_cyclic_distance_is_eq6_fixed() -> None:
    a = torch.tensor([0, 0, 0, 0, 1, 3])
    b = torch.tensor([0, 1, 2, 3, 3, 1])
    assert cyclic_distance(a, b, 4).tolist() == [0, 1, 2, 1, 2, 2]


def test_alpha_is_eq7() -> None:
    alpha = circle_alpha(torch.tensor([0, 2]), 4)
    expected = torch.tensor([[1, 0.5, 1 / 3, 0.5], [1 / 3, 0.5, 1, 0.5]])
    assert torch.allclose(alpha, expected)


def _hand_algorithm(logits: list[float], target: int, gamma: float = 2.0) -> float:
    total = 0.0
    for j, x in enumerate(logits):
        p = _sig(x)
        d = min(abs(j - target), 4 - abs(j - target))
        a = 1 / (1 + d)
        y = 1.0 if j == target else 0.0
        ce = -(y * math.log(p) + (1 - y) * math.log(1 - p))
        total += a * (1 - p) ** gamma * ce + (1 - a) * p**gamma * ce
    return total


def _hand_eq8(logits: list[float], target: int, gamma: float = 2.0) -> float:
    total = 0.0
    for j, x in enumerate(logits):
        p = _sig(x)
        d = min(abs(j - target), 4 - abs(j - target))
        a = 1 / (1 + d)
        total += -a * (1 - p) ** gamma * math.log(p) - (1 - a) * p**gamma * math.log(1 - p)
    return total


@pytest.mark.parametrize("target", [0, 1, 2, 3])
def test_sfcl_matches_hand_computation(target: int) -> None:
    logits = [0.3, -1.2, 2.0, -0.4]
    x = torch.tensor([logits])
    t = torch.tensor([target])
    assert float(sfcl_loss(x, t, 2.0, "algorithm")) == pytest.approx(
        _hand_algorithm(logits, target), rel=1e-5
    )
    assert float(sfcl_loss(x, t, 2.0, "eq8")) == pytest.approx(_hand_eq8(logits, target), rel=1e-5)


def test_sfcl_known_value() -> None:
    # all logits 0 (p = 0.5), target 0: alpha = (1, 1/2, 1/3, 1/2); every weight is 0.25 and
    # every BCE is log 2, so the loss is 4 * 0.25 * log 2
    loss = sfcl_loss(torch.zeros(1, 4), torch.tensor([0]), 2.0, "algorithm")
    assert float(loss) == pytest.approx(math.log(2.0), rel=1e-6)


@pytest.mark.parametrize("kind", ["sfcl", "sfcl-eq8"])
def test_cyclic_symmetry(kind: str) -> None:
    # a confident vote for direction 3 costs the same as one for direction 1 when 0 is true
    vote_1 = torch.tensor([[-1.0, 3.0, -2.0, -2.0]])
    vote_3 = torch.tensor([[-1.0, -2.0, -2.0, 3.0]])
    vote_2 = torch.tensor([[-1.0, -2.0, 3.0, -2.0]])
    target = torch.tensor([0])
    l1 = direction_loss(vote_1, target, kind, 0.25, 2.0)
    l3 = direction_loss(vote_3, target, kind, 0.25, 2.0)
    l2 = direction_loss(vote_2, target, kind, 0.25, 2.0)
    assert float(l1) == pytest.approx(float(l3), rel=1e-6)
    # ... and a vote 90 degrees off costs more than one 45 degrees off
    assert float(l2) > float(l1)


def test_plain_focal_has_no_cyclic_preference() -> None:
    vote_1 = torch.tensor([[-1.0, 3.0, -2.0, -2.0]])
    vote_2 = torch.tensor([[-1.0, -2.0, 3.0, -2.0]])
    target = torch.tensor([0])
    f1 = direction_loss(vote_1, target, "focal", 0.25, 2.0)
    f2 = direction_loss(vote_2, target, "focal", 0.25, 2.0)
    assert float(f1) == pytest.approx(float(f2), rel=1e-6)


def test_sfcl_prefers_the_right_answer() -> None:
    target = torch.tensor([2])
    right = torch.tensor([[-4.0, -4.0, 4.0, -4.0]])
    wrong = torch.tensor([[4.0, -4.0, -4.0, -4.0]])
    for kind in ("sfcl", "sfcl-eq8", "focal"):
        assert direction_loss(right, target, kind, 0.25, 2.0) < direction_loss(
            wrong, target, kind, 0.25, 2.0
        )


def test_unknown_kinds_are_errors() -> None:
    with pytest.raises(ValueError, match="direction loss"):
        direction_loss(torch.zeros(1, 4), torch.tensor([0]), "bce", 0.25, 2.0)
    with pytest.raises(ValueError, match="reading"):
        sfcl_loss(torch.zeros(1, 4), torch.tensor([0]), 2.0, "paper")


def test_empty_direction_loss_is_zero_and_differentiable() -> None:
    x = torch.zeros(0, 4, requires_grad=True)
    loss = direction_loss(x, torch.zeros(0, dtype=torch.int64), "sfcl", 0.25, 2.0)
    loss.backward()
    assert float(loss.detach()) == 0.0
