from __future__ import annotations

import math

import numpy as np
import pytest

from sorter_gui.planning import InstanceError, PlanItem, PlanProblem
from sorter_gui.planning.instances import LAYOUTS, generate_instance
from sorter_gui.planning.problem import (
    CostModel,
    order_length,
    problem_from_dict,
    problem_to_dict,
)


def two_items(end=None) -> PlanProblem:
    return PlanProblem(
        start=(0.0, 0.0),
        items=(PlanItem("a", (3.0, 4.0), (3.0, 0.0)), PlanItem("b", (6.0, 4.0), (6.0, 0.0))),
        end=end,
    )


def test_cost_by_hand_without_end() -> None:
    costs = CostModel.of(two_items())
    # a then b: start->a 5, a 4, a drop->b pick 5, b 4
    assert costs.length([0, 1]) == pytest.approx(18.0)
    # b then a: start->b sqrt(52), b 4, b drop (6,0)->a pick (3,4) 5, a 4
    assert costs.length([1, 0]) == pytest.approx(math.sqrt(52) + 13.0)
    assert costs.fixed == pytest.approx(8.0)


def test_cost_by_hand_with_end() -> None:
    costs = CostModel.of(two_items(end=(6.0, 3.0)))
    assert costs.length([0, 1]) == pytest.approx(21.0)  # + (6,0)->(6,3)
    assert costs.length([1, 0]) == pytest.approx(math.sqrt(52) + 13.0 + math.sqrt(18))


@pytest.mark.parametrize("layout", LAYOUTS)
def test_vectorised_lengths_match_the_definition(layout: str) -> None:
    problem = generate_instance(9, seed=4, layout=layout)
    problem = PlanProblem(problem.start, problem.items, end=(200.0, 50.0))
    costs = CostModel.of(problem)
    rng = np.random.default_rng(1)
    pop = np.argsort(rng.random((20, 9)), axis=1)
    expected = [order_length(problem, list(row)) for row in pop]
    assert np.allclose(costs.lengths(pop), expected)
    assert costs.length(pop[3]) == pytest.approx(expected[3])


def test_numpy_numbers_are_accepted() -> None:
    item = PlanItem("n", (np.float32(1.5), np.int64(2)), np.array([3.0, 4.0]))
    assert item.pick == (1.5, 2.0) and item.drop == (3.0, 4.0)
    assert all(type(v) is float for v in item.pick + item.drop)


def test_json_round_trip() -> None:
    problem = generate_instance(7, seed=2, layout="slots")
    assert problem_from_dict(problem_to_dict(problem)) == problem


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"items": [{"id": "a", "pick": [0, 0], "drop": [1, 1]}]}, "missing key 'start'"),
        ({"start": [0, 0]}, "missing key 'items'"),
        ({"start": [0, 0], "items": []}, "empty"),
        ({"start": [0, "x"], "items": [{"id": "a", "pick": [0, 0], "drop": [1, 1]}]}, "start"),
        ({"start": [0, 0], "items": [{"id": "a", "pick": [0], "drop": [1, 1]}]}, "items[0].pick"),
        ({"start": [0, 0], "items": [{"id": "a", "drop": [1, 1]}]}, "missing key 'pick'"),
        (
            {"start": [0, 0], "items": [{"id": "a", "pick": [0, 0], "drop": [1, float("nan")]}]},
            "items[0].drop",
        ),
        (
            {
                "start": [0, 0],
                "items": [
                    {"id": "a", "pick": [0, 0], "drop": [1, 1]},
                    {"id": "a", "pick": [2, 0], "drop": [1, 1]},
                ],
            },
            "duplicate id 'a'",
        ),
        ({"start": [0, 0], "items": [{"id": "a", "pick": [0, 0], "drop": [1, True]}]}, "drop"),
        (
            {"start": [0, 0], "end": "home", "items": [{"id": 1, "pick": [0, 0], "drop": [1, 1]}]},
            "end",
        ),
        ([1, 2], "JSON object"),
    ],
)
def test_bad_instances_name_the_problem(data: object, needle: str) -> None:
    with pytest.raises(InstanceError) as caught:
        problem_from_dict(data)
    assert needle in str(caught.value)


def test_generated_instances_are_reachable_and_deterministic() -> None:
    for layout in LAYOUTS:
        problem = generate_instance(40, seed=5, layout=layout)
        assert problem == generate_instance(40, seed=5, layout=layout)
        for item in problem.items:
            for x, y in (item.pick, item.drop):
                assert 135.0 <= math.hypot(x, y) <= 320.0
    slots = generate_instance(40, seed=5, layout="slots")
    assert len({it.drop for it in slots.items}) == 40
    bins = generate_instance(40, seed=5, layout="bins")
    assert len({it.drop for it in bins.items}) <= 3
    with pytest.raises(ValueError, match="layout"):
        generate_instance(3, layout="pile")
