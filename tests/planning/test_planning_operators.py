from __future__ import annotations

import numpy as np
import pytest

from sorter_gui.planning.construct import nearest_neighbour, patched_assignment
from sorter_gui.planning.ga import (
    converged_at,
    evolve,
    order_crossover,
    random_population,
    roulette,
    swap_mutation,
)
from sorter_gui.planning.instances import generate_instance
from sorter_gui.planning.local_search import (
    _apply,
    _candidates,
    improve_order,
    local_search,
    to_order,
    to_tour,
    tour_cost,
)
from sorter_gui.planning.problem import CostModel


def assert_permutations(pop: np.ndarray) -> None:
    n = pop.shape[1]
    assert np.array_equal(np.sort(pop, axis=1), np.broadcast_to(np.arange(n), pop.shape))


@pytest.mark.parametrize("n", [1, 2, 3, 8, 57])
def test_order_crossover_gives_permutations(n: int) -> None:
    rng = np.random.default_rng(n)
    a, b = random_population(rng, 300, n), random_population(rng, 300, n)
    child = order_crossover(rng, a, b)
    assert_permutations(child)


def reference_ox(a: list[int], b: list[int], lo: int, hi: int) -> list[int]:
    """Textbook order crossover for one pair, gene by gene."""
    n = len(a)
    child: list[int | None] = [None] * n
    child[lo : hi + 1] = a[lo : hi + 1]
    kept = set(a[lo : hi + 1])
    genes = [b[(hi + 1 + k) % n] for k in range(n) if b[(hi + 1 + k) % n] not in kept]
    slots = [(hi + 1 + k) % n for k in range(n) if not lo <= (hi + 1 + k) % n <= hi]
    for slot, gene in zip(slots, genes, strict=True):
        child[slot] = gene
    return child  # type: ignore[return-value]


def test_order_crossover_matches_the_textbook_operator() -> None:
    rng = np.random.default_rng(0)
    a, b = random_population(rng, 200, 12), random_population(rng, 200, 12)
    child = order_crossover(np.random.default_rng(9), a, b)
    # the operator draws its cut points first: replay them
    cuts = np.sort(np.random.default_rng(9).integers(0, 12, size=(200, 2)), axis=1)
    for row in range(200):
        lo, hi = int(cuts[row, 0]), int(cuts[row, 1])
        assert child[row].tolist() == reference_ox(a[row].tolist(), b[row].tolist(), lo, hi)


@pytest.mark.parametrize("n", [2, 5, 40])
def test_swap_mutation_keeps_permutations_and_respects_probability(n: int) -> None:
    rng = np.random.default_rng(3)
    pop = random_population(rng, 2000, n)
    before = pop.copy()
    swap_mutation(rng, pop, 0.3)
    assert_permutations(pop)
    changed = np.any(pop != before, axis=1).mean()
    assert 0.25 < changed < 0.35
    swap_mutation(rng, pop, 0.0)
    assert_permutations(pop)


def test_roulette_prefers_short_orders() -> None:
    rng = np.random.default_rng(0)
    lengths = np.array([10.0, 20.0, 40.0, 1e9])
    picks = roulette(rng, lengths, 70_000)
    share = np.bincount(picks, minlength=4) / picks.size
    expected = (1 / lengths) / (1 / lengths).sum()
    assert np.allclose(share, expected, atol=0.01)


def test_nn_individual_is_in_generation_zero() -> None:
    problem = generate_instance(60, seed=2, layout="scatter")
    costs = CostModel.of(problem)
    nn = nearest_neighbour(costs)
    nn_length = costs.length(nn)
    seeded = evolve(
        costs, np.random.default_rng(0), population=30, crossover_p=0.9, mutation_p=0.2, seeds=(nn,)
    )
    _stats, best, length = next(seeded)
    assert length == pytest.approx(nn_length)  # on 60 scattered items NN beats any random order
    assert np.array_equal(best, nn)
    plain = evolve(costs, np.random.default_rng(0), population=30, crossover_p=0.9, mutation_p=0.2)
    assert next(plain)[2] > nn_length * 1.2


def test_ga_generations_keep_permutations_and_never_lose_the_best() -> None:
    problem = generate_instance(15, seed=1, layout="bins")
    costs = CostModel.of(problem)
    run = evolve(costs, np.random.default_rng(1), population=20, crossover_p=1.0, mutation_p=1.0)
    previous = np.inf
    for _ in range(40):
        stats, best, length = next(run)
        assert sorted(best.tolist()) == list(range(15))
        assert length == pytest.approx(costs.length(best))
        assert stats.best <= stats.mean + 1e-9
        assert length <= previous + 1e-9
        previous = length


def test_nearest_neighbour_by_hand() -> None:
    from sorter_gui.planning import PlanItem, PlanProblem

    problem = PlanProblem(
        start=(0.0, 0.0),
        items=(
            PlanItem("far", (10.0, 0.0), (11.0, 0.0)),
            PlanItem("near", (1.0, 0.0), (9.0, 0.0)),
            PlanItem("mid", (5.0, 0.0), (5.0, 1.0)),
        ),
    )
    # start -> near (1); its drop at 9 is nearest "far" (1) -> then "mid"
    assert nearest_neighbour(CostModel.of(problem)).tolist() == [1, 0, 2]


@pytest.mark.parametrize("layout", ["bins", "slots", "scatter"])
@pytest.mark.parametrize("end", [None, (120.0, -230.0)])
def test_every_local_search_delta_is_exact(layout: str, end) -> None:
    from sorter_gui.planning import PlanProblem

    base_problem = generate_instance(14, seed=7, layout=layout)
    problem = PlanProblem(base_problem.start, base_problem.items, end)
    costs = CostModel.of(problem)
    rng = np.random.default_rng(0)
    for _ in range(3):
        tour = to_tour(rng.permutation(14))
        base = tour_cost(costs.depot, tour)
        candidates = _candidates(costs.depot, tour)
        assert candidates, "a random order has improving moves"
        kinds = set()
        for delta, _first, _last, move in candidates:
            moved = _apply(tour, move)
            assert sorted(moved.tolist()) == sorted(tour.tolist())
            assert moved[0] == 0 and moved[-1] == 0
            assert tour_cost(costs.depot, moved) - base == pytest.approx(delta, abs=1e-6)
            kinds.add((move[0], move[-1] if move[0] == "move" else None))
        assert ("rev", None) in kinds and ("move", False) in kinds


def test_local_search_reaches_a_local_optimum() -> None:
    problem = generate_instance(40, seed=3, layout="scatter")
    costs = CostModel.of(problem)
    start = to_tour(np.random.default_rng(2).permutation(40))
    result = local_search(costs.depot, start)
    assert tour_cost(costs.depot, result) < tour_cost(costs.depot, start)
    assert _candidates(costs.depot, result) == []
    order, length = improve_order(costs, to_order(start), np.random.default_rng(0), kicks=5)
    assert sorted(order.tolist()) == list(range(40))
    assert length <= tour_cost(costs.depot, result) + costs.fixed + 1e-9


@pytest.mark.parametrize("layout", ["bins", "slots", "scatter"])
def test_patched_assignment_is_a_permutation(layout: str) -> None:
    costs = CostModel.of(generate_instance(30, seed=1, layout=layout))
    assert sorted(patched_assignment(costs).tolist()) == list(range(30))


def test_converged_at() -> None:
    from sorter_gui.planning import GenerationStats

    history = [GenerationStats(g, b, b + 1) for g, b in enumerate([9.0, 8.0, 8.0, 7.0, 7.0])]
    assert converged_at(history) == 3
    assert converged_at([]) == 0


@pytest.mark.parametrize("n", [3, 4, 5, 30])
def test_segment_swap_kick_keeps_the_tour_valid(n: int) -> None:
    from sorter_gui.planning.local_search import segment_swap_kick

    rng = np.random.default_rng(n)
    tour = to_tour(rng.permutation(n))
    changed = 0
    for _ in range(50):
        kicked = segment_swap_kick(rng, tour, window=10)
        assert kicked[0] == 0 and kicked[-1] == 0
        assert sorted(kicked.tolist()) == sorted(tour.tolist())
        changed += not np.array_equal(kicked, tour)
    assert changed == (50 if n >= 4 else 0)
