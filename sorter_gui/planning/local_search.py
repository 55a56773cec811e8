"""Local search on the asymmetric cost: 2-opt and or-opt, each neighbourhood scored at once.

A tour is the item order framed by the depot: ``t = [0, o_1 + 1, ..., o_n + 1, 0]`` over the
nodes of ``CostModel.depot``; edge ``k`` joins positions ``k`` and ``k + 1``.

- 2-opt reverses positions ``i..j``; on an asymmetric cost the edges inside flip direction,
  which prefix sums of the forward and backward edge costs price in O(1) per move.
- or-opt moves a segment of 1 to 3 items elsewhere, as it is or reversed.

Each round scores every move of both neighbourhoods as numpy arrays, then applies the most
improving ones whose edge ranges do not overlap (their gains add up exactly), and repeats
until no move improves. ``perturbed_search`` then kicks the tour (a segment-swap "double
bridge", which keeps direction) and keeps the result when it is better (iterated local search).
"""

from __future__ import annotations

import numpy as np

from sorter_gui.planning.problem import CostModel

EPS = 1e-9
MAX_MOVES_PER_ROUND = 32
OR_OPT_LENGTHS = (1, 2, 3)


def to_tour(order: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.asarray(order, dtype=np.intp) + 1, [0]])


def to_order(tour: np.ndarray) -> np.ndarray:
    return tour[1:-1] - 1


def tour_cost(depot: np.ndarray, tour: np.ndarray) -> float:
    return float(depot[tour[:-1], tour[1:]].sum())


def _candidates(depot: np.ndarray, t: np.ndarray) -> list[tuple[float, int, int, tuple]]:
    """(delta, first edge, last edge, move) of the best improving moves, best first."""
    n = len(t) - 2
    fwd = depot[t[:-1], t[1:]]
    bwd = depot[t[1:], t[:-1]]
    F = np.concatenate([[0.0], np.cumsum(fwd)])
    R = np.concatenate([[0.0], np.cumsum(bwd)])
    found: list[tuple[float, int, int, tuple]] = []

    # 2-opt: reverse positions i..j (1 <= i < j <= n); edges i-1..j change
    if n >= 2:
        p = np.arange(1, n + 1)
        delta = (
            depot[t[p - 1][:, None], t[p][None, :]]
            + depot[t[p][:, None], t[p + 1][None, :]]
            - fwd[p - 1][:, None]
            - fwd[p][None, :]
            + (R[p][None, :] - R[p][:, None])
            - (F[p][None, :] - F[p][:, None])
        )
        delta[np.tril_indices(n)] = np.inf
        _collect(delta, found, lambda a, b: (p[a] - 1, p[b], ("rev", p[a], p[b])))

    # or-opt: move segment s..e (length L) to between positions k and k + 1
    k = np.arange(0, n + 1)
    for length in OR_OPT_LENGTHS:
        if length >= n:
            break
        s = np.arange(1, n - length + 2)
        e = s + length - 1
        removal = fwd[s - 1] + fwd[e] - depot[t[s - 1], t[e + 1]]
        inside = (k[None, :] >= s[:, None] - 1) & (k[None, :] <= e[:, None])
        ahead = depot[t[k][None, :], t[s][:, None]] + depot[t[e][:, None], t[k + 1][None, :]]
        delta = ahead - fwd[k][None, :] - removal[:, None]
        delta[inside] = np.inf
        _collect(delta, found, _or_move(s, e, k, False))
        if length > 1:
            flipped = depot[t[k][None, :], t[e][:, None]] + depot[t[s][:, None], t[k + 1][None, :]]
            turn = (R[e] - R[s]) - (F[e] - F[s])
            delta = flipped - fwd[k][None, :] - removal[:, None] + turn[:, None]
            delta[inside] = np.inf
            _collect(delta, found, _or_move(s, e, k, True))
    found.sort(key=lambda c: c[0])
    return found


def _or_move(s: np.ndarray, e: np.ndarray, k: np.ndarray, flip: bool):
    def describe(a: int, b: int) -> tuple[int, int, tuple]:
        si, ei, ki = int(s[a]), int(e[a]), int(k[b])
        first, last = (ki, ei) if ki < si else (si - 1, ki)
        return first, last, ("move", si, ei, ki, flip)

    return describe


def _collect(delta: np.ndarray, found: list, describe) -> None:
    flat = delta.ravel()
    count = min(MAX_MOVES_PER_ROUND, flat.size)
    top = np.argpartition(flat, count - 1)[:count] if count < flat.size else np.arange(flat.size)
    top = top[flat[top] < -EPS]
    cols = delta.shape[1]
    for index in top:
        first, last, move = describe(int(index) // cols, int(index) % cols)
        found.append((float(flat[index]), int(first), int(last), move))


def _apply(t: np.ndarray, move: tuple) -> np.ndarray:
    if move[0] == "rev":
        _, i, j = move
        out = t.copy()
        out[i : j + 1] = t[i : j + 1][::-1]
        return out
    _, s, e, k, flip = move
    segment = t[s : e + 1][::-1] if flip else t[s : e + 1]
    if k < s:
        return np.concatenate([t[: k + 1], segment, t[k + 1 : s], t[e + 1 :]])
    return np.concatenate([t[:s], t[e + 1 : k + 1], segment, t[k + 1 :]])


def local_search(depot: np.ndarray, tour: np.ndarray, max_rounds: int = 10_000) -> np.ndarray:
    """Descend to a tour no 2-opt or or-opt move improves."""
    t = np.asarray(tour, dtype=np.intp)
    for _ in range(max_rounds):
        candidates = _candidates(depot, t)
        if not candidates:
            break
        taken: list[tuple[int, int]] = []
        moves = []
        for _delta, first, last, move in candidates:
            if all(last < a or first > b for a, b in taken):
                taken.append((first, last))
                moves.append(move)
        # disjoint edge ranges: applying from the right keeps the left positions valid
        for move in sorted(moves, key=lambda m: -m[1]):
            t = _apply(t, move)
    return t


def segment_swap_kick(rng: np.random.Generator, tour: np.ndarray, window: int) -> np.ndarray:
    """Exchange two adjacent segments inside a random window (a local double bridge)."""
    n = len(tour) - 2
    if n < 4:
        return tour.copy()
    span = min(n, window)
    lo = int(rng.integers(1, n - span + 2))
    cuts = np.sort(rng.choice(np.arange(lo + 1, lo + span), size=2, replace=False))
    a, b = int(cuts[0]), int(cuts[1])
    end = lo + span
    return np.concatenate([tour[:lo], tour[b:end], tour[a:b], tour[lo:a], tour[end:]])


def perturbed_search(
    depot: np.ndarray,
    tour: np.ndarray,
    rng: np.random.Generator,
    kicks: int,
    window: int = 30,
) -> tuple[np.ndarray, float]:
    """Iterated local search: kick, descend, keep when not worse. Returns (tour, cost)."""
    best = local_search(depot, tour)
    best_cost = tour_cost(depot, best)
    for _ in range(kicks):
        trial = local_search(depot, segment_swap_kick(rng, best, window))
        cost = tour_cost(depot, trial)
        if cost <= best_cost - EPS or (cost <= best_cost + EPS and not np.array_equal(trial, best)):
            best, best_cost = trial, cost
    return best, best_cost


def improve_order(
    costs: CostModel, order: np.ndarray, rng: np.random.Generator | None = None, kicks: int = 0
) -> tuple[np.ndarray, float]:
    """Local search (and ``kicks`` perturbations) on an item order. Returns (order, length)."""
    if costs.n < 2:
        return np.asarray(order, dtype=np.intp), costs.length(order)
    if kicks and rng is not None:
        tour, _ = perturbed_search(costs.depot, to_tour(order), rng, kicks)
    else:
        tour = local_search(costs.depot, to_tour(order))
    result = to_order(tour)
    return result, costs.length(result)
