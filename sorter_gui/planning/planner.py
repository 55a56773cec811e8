"""``plan()``: one entry point over every method, with progress, cancellation and a certificate.

Methods
- ``"ga"``: the paper's plain genetic algorithm (random generation 0).
- ``"ga-nn"``: the paper's improved GA (a nearest-neighbour individual in generation 0).
- ``"best"`` (default): the NN-seeded GA, with a second seed in generation 0 (the assignment
  relaxation's cycle cover patched into one tour) and a memetic step: each time the best
  individual changes it is polished by 2-opt / or-opt local search with a few perturbations
  and put back. With at most ``EXACT_IN_BEST`` items Held-Karp gives the optimum up front and
  the result is never worse; the GA stops as soon as its plan is provably optimal (it meets
  the lower bound or that optimum).
- ``"nn"``: nearest neighbour alone. ``"exact"``: Held-Karp (at most ``EXACT_MAX_ITEMS`` items).

Every result carries the assignment lower bound, so ``length / lower_bound - 1`` bounds how far
above the optimum the plan can be.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sorter_gui.planning.bounds import assignment_lower_bound
from sorter_gui.planning.construct import nearest_neighbour, patched_assignment
from sorter_gui.planning.exact import EXACT_MAX_ITEMS, held_karp
from sorter_gui.planning.ga import IMPROVEMENT_EPS, GenerationStats, evolve
from sorter_gui.planning.local_search import improve_order
from sorter_gui.planning.problem import CostModel, PlanProblem

log = logging.getLogger(__name__)

METHODS = ("ga", "ga-nn", "best", "nn", "exact")
EXACT_IN_BEST = 12
CERTIFIED_RTOL = 1e-9  # a plan this close to the lower bound is optimal up to rounding


@dataclass(frozen=True)
class PlanResult:
    """An order (indices into ``problem.items``), its total length in mm and its certificate."""

    order: tuple[int, ...]
    length: float
    lower_bound: float
    generations: int
    history: tuple[GenerationStats, ...]
    method: str
    cancelled: bool = False

    @property
    def gap_bound(self) -> float:
        """At most this fraction above the optimum (0 when the plan is provably optimal)."""
        if self.lower_bound <= 0:
            return 0.0
        return max(0.0, self.length / self.lower_bound - 1.0)

    def order_ids(self, problem: PlanProblem) -> tuple[str, ...]:
        return problem.ids(self.order)


def polish_kicks(n: int) -> int:
    # perturbations per polish: enough to fix what the descent misses, bounded for large n
    if n <= EXACT_IN_BEST:
        return 0  # Held-Karp settles these anyway
    return int(np.clip(200 // n, 1, 4))


def plan(
    problem: PlanProblem,
    method: str = "best",
    *,
    generations: int = 300,
    population: int = 60,
    seed: int | None = 0,
    patience: int = 60,
    crossover_probability: float = 0.9,
    mutation_probability: float = 0.2,
    on_generation: Callable[[GenerationStats], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> PlanResult:
    """Order the picks of ``problem``; deterministic for a given ``seed``.

    ``generations`` bounds the GA's bred generations; it also stops after ``patience``
    generations without a better best ("best" also stops as soon as its plan is provably
    optimal: it meets the lower bound, or the Held-Karp optimum for small n).
    ``on_generation`` gets every generation's stats (generation 0 included);
    ``should_stop()`` returning True ends the GA between generations with the best so far
    (``cancelled=True``).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if not isinstance(problem, PlanProblem):
        raise TypeError(f"problem: expected a PlanProblem, got {type(problem).__name__}")
    if generations < 0:
        raise ValueError(f"generations: expected >= 0, got {generations}")
    if population < 2:
        raise ValueError(f"population: expected >= 2, got {population}")
    if patience < 1:
        raise ValueError(f"patience: expected >= 1, got {patience}")
    for name, p in (("crossover", crossover_probability), ("mutation", mutation_probability)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name}_probability: expected 0..1, got {p}")

    costs = CostModel.of(problem)
    n = costs.n
    bound = assignment_lower_bound(costs)
    if n == 0:
        return PlanResult((), bound, bound, 0, (), method)

    if method == "nn":
        order = nearest_neighbour(costs)
        return _result(costs, order, bound, 0, (), method)
    if method == "exact":
        if n > EXACT_MAX_ITEMS:
            raise ValueError(f"exact: at most {EXACT_MAX_ITEMS} items (Held-Karp), got {n}")
        return _result(costs, held_karp(costs), bound, 0, (), method)

    rng = np.random.default_rng(seed)
    seeds: tuple[np.ndarray, ...] = ()
    improve = None
    exact: np.ndarray | None = None
    target = bound
    if method == "ga-nn":
        seeds = (nearest_neighbour(costs),)
    if method == "best":
        seeds = (nearest_neighbour(costs), patched_assignment(costs))
        # known optimum (n <= EXACT_IN_BEST) or the lower bound: reaching it ends the search
        exact = held_karp(costs) if n <= EXACT_IN_BEST else None
        target = bound if exact is None else max(bound, costs.length(exact))
        polish_rng = np.random.default_rng(rng.integers(2**63))
        kicks = polish_kicks(n)

        def improve(order: np.ndarray, length: float) -> tuple[np.ndarray, float]:
            return improve_order(costs, order, polish_rng, kicks)

    history: list[GenerationStats] = []
    best_order: np.ndarray | None = None
    best_length = np.inf
    stale = 0
    cancelled = False
    for stats, order, length in evolve(
        costs,
        rng,
        population=population,
        crossover_p=crossover_probability,
        mutation_p=mutation_probability,
        seeds=seeds,
        improve=improve,
    ):
        history.append(stats)
        if on_generation is not None:
            on_generation(stats)
        if best_order is None or length < best_length - IMPROVEMENT_EPS * max(1.0, best_length):
            best_order, best_length, stale = order, length, 0
        else:
            stale += 1
        if stats.generation >= generations or stale >= patience:
            break
        if method == "best" and best_length <= target * (1 + CERTIFIED_RTOL):
            break  # provably optimal already: no generation can improve on it
        if should_stop is not None and should_stop():
            cancelled = True
            break

    assert best_order is not None
    if method == "best" and exact is not None and costs.length(exact) < best_length:
        best_order = exact
    return _result(costs, best_order, bound, len(history) - 1, tuple(history), method, cancelled)


def _result(
    costs: CostModel,
    order: np.ndarray,
    bound: float,
    generations: int,
    history: tuple[GenerationStats, ...],
    method: str,
    cancelled: bool = False,
) -> PlanResult:
    length = costs.length(order)
    log.debug("plan %s: n=%d length=%.1f bound=%.1f", method, costs.n, length, bound)
    return PlanResult(
        order=tuple(int(i) for i in order),
        length=length,
        lower_bound=bound,
        generations=generations,
        history=history,
        method=method,
        cancelled=cancelled,
    )
