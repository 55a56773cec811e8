"""The paper's genetic algorithm (section III.D), vectorised over the population with numpy.

Encoding: each individual is a permutation of the item indices (the pick order). Fitness is
1 / distance (eq. 11); parents are drawn by roulette wheel on that fitness; pairs are crossed
with order crossover (OX, which always yields a permutation) with probability ``crossover_p``;
each child is mutated with probability ``mutation_p`` by swapping two genes. The best individual
is carried over unchanged (one elite), so the best distance never gets worse. The paper's
improvement is a nearest-neighbour individual placed in generation 0 (``seeds``).

Every operator works on whole (P, n) arrays: no Python loop over individuals or genes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from sorter_gui.planning.problem import CostModel

IMPROVEMENT_EPS = 1e-9


@dataclass(frozen=True)
class GenerationStats:
    """Best and mean total distance (mm) of one generation's population."""

    generation: int
    best: float
    mean: float


def random_population(rng: np.random.Generator, size: int, n: int) -> np.ndarray:
    return np.argsort(rng.random((size, n)), axis=1)


def roulette(rng: np.random.Generator, lengths: np.ndarray, count: int) -> np.ndarray:
    """Indices of ``count`` parents, each drawn with probability proportional to 1 / length."""
    fitness = 1.0 / np.maximum(lengths, 1e-12)
    wheel = np.cumsum(fitness)
    picks = np.searchsorted(wheel, rng.random(count) * wheel[-1], side="right")
    return np.minimum(picks, len(lengths) - 1)


def order_crossover(rng: np.random.Generator, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """OX, row by row at once: the child keeps a random slice of ``first`` in place and takes the
    remaining genes in the order they appear in ``second``, starting after the slice."""
    pairs, n = first.shape
    if n < 2:
        return first.copy()
    cuts = np.sort(rng.integers(0, n, size=(pairs, 2)), axis=1)
    lo, hi = cuts[:, :1], cuts[:, 1:]
    positions = np.arange(n)
    in_slice = (positions >= lo) & (positions <= hi)
    base = (np.arange(pairs) * n)[:, None]  # flat indexing: row r, column c is r * n + c
    used = np.zeros(pairs * n, dtype=bool)
    used[(base + first)[in_slice]] = True
    # second, read from just after the slice and wrapping around
    flat_rotated = base + (hi + 1 + positions) % n
    rotated = second.ravel()[flat_rotated]
    # unused genes first, in their order (a stable sort of the "used" flags)
    ranked = np.argsort(used[base + rotated], axis=1, kind="stable")
    child = np.empty(pairs * n, dtype=first.dtype)
    # the first n - len(slice) rotated positions are exactly the positions outside the slice;
    # the rest land on the slice and are overwritten by first's slice just below
    child[flat_rotated] = np.take_along_axis(rotated, ranked, axis=1)
    child = child.reshape(pairs, n)
    np.copyto(child, first, where=in_slice)
    return child


def swap_mutation(rng: np.random.Generator, population: np.ndarray, probability: float) -> None:
    """In place: each row, with ``probability``, has two random genes exchanged."""
    size, n = population.shape
    if n < 2 or probability <= 0:
        return
    rows = np.nonzero(rng.random(size) < probability)[0]
    if rows.size == 0:
        return
    a = rng.integers(0, n, size=rows.size)
    b = (a + rng.integers(1, n, size=rows.size)) % n  # always a different position
    va = population[rows, a].copy()
    population[rows, a] = population[rows, b]
    population[rows, b] = va


Improver = Callable[[np.ndarray, float], tuple[np.ndarray, float]]


def evolve(
    costs: CostModel,
    rng: np.random.Generator,
    *,
    population: int,
    crossover_p: float,
    mutation_p: float,
    seeds: tuple[np.ndarray, ...] = (),
    improve: Improver | None = None,
) -> Iterator[tuple[GenerationStats, np.ndarray, float]]:
    """Yield (stats, best order, best length) for generation 0, 1, 2, ... without end.

    ``seeds`` replace the first random individuals of generation 0. ``improve``, when given,
    is applied to each generation's best individual and its result put back in the population
    (a Lamarckian memetic step; only the default "best" planner uses it)."""
    n = costs.n
    pop = random_population(rng, population, n)
    for k, seed in enumerate(seeds[:population]):
        pop[k] = seed
    lengths = costs.lengths(pop)
    generation = 0
    last_improved: float | None = None
    while True:
        best_k = int(np.argmin(lengths))
        if improve is not None and (
            last_improved is None or lengths[best_k] < last_improved - IMPROVEMENT_EPS
        ):
            better, better_length = improve(pop[best_k], float(lengths[best_k]))
            pop[best_k] = better
            lengths[best_k] = better_length
            last_improved = better_length
        yield (
            GenerationStats(generation, float(lengths[best_k]), float(lengths.mean())),
            pop[best_k].copy(),
            float(lengths[best_k]),
        )
        generation += 1
        elite = pop[best_k].copy()
        elite_length = lengths[best_k]
        n_children = population - 1
        n_pairs = (n_children + 1) // 2
        parents = pop[roulette(rng, lengths, 2 * n_pairs)]
        mothers, fathers = parents[0::2], parents[1::2]
        cross = np.nonzero(rng.random(n_pairs) < crossover_p)[0]
        children = np.concatenate([mothers, fathers])
        if cross.size:
            # each crossed pair gives two children: mother x father and father x mother
            first = np.concatenate([mothers[cross], fathers[cross]])
            second = np.concatenate([fathers[cross], mothers[cross]])
            children[np.concatenate([cross, cross + n_pairs])] = order_crossover(rng, first, second)
        children = children[:n_children]
        swap_mutation(rng, children, mutation_p)
        pop = np.concatenate([elite[None, :], children])
        lengths = np.concatenate([[elite_length], costs.lengths(children)])


def converged_at(history: tuple[GenerationStats, ...] | list[GenerationStats]) -> int:
    """The generation at which the final best distance was first reached."""
    if not history:
        return 0
    final = history[-1].best
    for stats in history:
        if stats.best <= final + IMPROVEMENT_EPS * max(1.0, abs(final)):
            return stats.generation
    return history[-1].generation
