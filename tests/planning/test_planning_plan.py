from __future__ import annotations

import itertools

import numpy as np
import pytest

from sorter_gui.planning import METHODS, GenerationStats, PlanItem, PlanProblem, plan
from sorter_gui.planning.bounds import assignment_lower_bound
from sorter_gui.planning.exact import EXACT_MAX_ITEMS, held_karp
from sorter_gui.planning.instances import generate_instance
from sorter_gui.planning.problem import CostModel


def brute_force(costs: CostModel) -> float:
    return min(costs.length(p) for p in itertools.permutations(range(costs.n)))


def with_end(problem: PlanProblem, end) -> PlanProblem:
    return PlanProblem(problem.start, problem.items, end)


CASES = [
    (layout, n, seed, end)
    for layout in ("bins", "slots", "scatter")
    for n, seed in ((1, 0), (2, 1), (5, 2), (7, 3))
    for end in (None, (150.0, -200.0))
]


@pytest.mark.parametrize(("layout", "n", "seed", "end"), CASES)
def test_exact_matches_brute_force_and_bounds_hold(layout, n, seed, end) -> None:
    problem = with_end(generate_instance(n, seed, layout), end)
    costs = CostModel.of(problem)
    optimum = brute_force(costs)
    assert costs.length(held_karp(costs)) == pytest.approx(optimum)
    bound = assignment_lower_bound(costs)
    assert bound <= optimum + 1e-9
    for method in ("exact", "best"):
        result = plan(problem, method, seed=seed)
        assert result.length == pytest.approx(optimum)
        assert result.lower_bound == pytest.approx(bound)


@pytest.mark.parametrize("layout", ["bins", "slots", "scatter"])
@pytest.mark.parametrize("end", [None, (100.0, 230.0)])
def test_lower_bound_never_exceeds_any_plan(layout, end) -> None:
    problem = with_end(generate_instance(30, 11, layout), end)
    costs = CostModel.of(problem)
    lengths = {}
    for method in ("ga", "ga-nn", "best", "nn"):
        result = plan(problem, method, generations=40, seed=1)
        assert sorted(result.order) == list(range(30))
        assert result.length == pytest.approx(costs.length(result.order))
        assert result.lower_bound <= result.length + 1e-9
        lengths[method] = result.length
    rng = np.random.default_rng(0)
    random_orders = np.argsort(rng.random((200, 30)), axis=1)
    assert assignment_lower_bound(costs) <= costs.lengths(random_orders).min()
    assert lengths["best"] <= min(lengths.values()) + 1e-9


def test_paper_ga_methods_are_deterministic_for_a_seed() -> None:
    problem = generate_instance(25, 3, "scatter")
    for method in ("ga", "ga-nn", "best"):
        first = plan(problem, method, seed=42, generations=60)
        again = plan(problem, method, seed=42, generations=60)
        assert first == again
    a = plan(problem, "ga", seed=1, generations=60)
    b = plan(problem, "ga", seed=2, generations=60)
    assert a.history != b.history


def test_progress_callback_patience_and_limit() -> None:
    problem = generate_instance(20, 4, "scatter")
    seen: list[GenerationStats] = []
    result = plan(problem, "ga", generations=25, patience=1000, seed=0, on_generation=seen.append)
    assert result.generations == 25
    assert tuple(seen) == result.history
    assert [s.generation for s in seen] == list(range(26))
    assert all(s.best <= s.mean + 1e-9 for s in seen)
    patient = plan(problem, "ga-nn", generations=10_000, patience=5, seed=0)
    bests = [s.best for s in patient.history]
    assert patient.generations < 10_000
    assert bests[-1] == bests[-6]  # the last 5 generations brought nothing


def test_cancel_between_generations_returns_best_so_far() -> None:
    problem = generate_instance(40, 5, "scatter")
    calls = {"n": 0}

    def should_stop() -> bool:
        calls["n"] += 1
        return calls["n"] >= 4

    result = plan(problem, "best", generations=300, seed=0, should_stop=should_stop)
    assert result.cancelled
    assert result.generations == 3
    assert sorted(result.order) == list(range(40))
    assert result.length == pytest.approx(min(s.best for s in result.history))


def test_edge_sizes_and_bad_arguments() -> None:
    one = PlanProblem((0.0, 0.0), (PlanItem("x", (3.0, 4.0), (3.0, 0.0)),), end=(0.0, 0.0))
    for method in METHODS:
        result = plan(one, method)
        assert result.order == (0,)
        assert result.length == pytest.approx(12.0)
    empty = plan(PlanProblem((0.0, 0.0), ()))
    assert empty.order == () and empty.length == 0.0
    big = generate_instance(EXACT_MAX_ITEMS + 1, 0, "bins")
    with pytest.raises(ValueError, match="exact: at most"):
        plan(big, "exact")
    with pytest.raises(ValueError, match="method"):
        plan(one, "annealing")
    with pytest.raises(ValueError, match="mutation_probability"):
        plan(one, "ga", mutation_probability=1.5)


def test_best_is_near_the_bound_on_larger_instances() -> None:
    problem = generate_instance(80, 9, "scatter")
    result = plan(problem)
    nn = plan(problem, "nn")
    assert result.length < nn.length
    assert result.gap_bound < 0.02


def test_best_stops_once_its_plan_meets_the_bound() -> None:
    problem = generate_instance(50, 1, "bins")  # three bins: here the bound is attained
    result = plan(problem)
    assert result.gap_bound < 1e-9
    assert result.generations == 0
    assert plan(problem, "ga-nn", generations=30).generations > 0
