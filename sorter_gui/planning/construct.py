"""Constructive orders: the paper's nearest neighbour."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from sorter_gui.planning.problem import CostModel


def nearest_neighbour(costs: CostModel) -> np.ndarray:
    """From the start, always go to the unvisited pick nearest to where the arm is (its last
    drop). Ties go to the lowest index, so the result is deterministic."""
    n = costs.n
    order = np.empty(n, dtype=np.intp)
    if n == 0:
        return order
    visited = np.zeros(n, dtype=bool)
    row = costs.start
    for k in range(n):
        masked = np.where(visited, np.inf, row)
        j = int(np.argmin(masked))
        order[k] = j
        visited[j] = True
        row = costs.link[j]
    return order


def assignment_successors(costs: CostModel) -> np.ndarray:
    """Successor of each depot-graph node in the cheapest assignment (a cycle cover)."""
    matrix = costs.depot.copy()
    np.fill_diagonal(matrix, np.inf)
    _, cols = linear_sum_assignment(matrix)
    return cols.astype(np.intp)


def _cycle_labels(succ: np.ndarray) -> np.ndarray:
    labels = np.full(len(succ), -1, dtype=np.intp)
    for node in range(len(succ)):
        if labels[node] < 0:
            here = node
            while labels[here] < 0:
                labels[here] = node
                here = succ[here]
    return labels


def patched_assignment(costs: CostModel, succ: np.ndarray | None = None) -> np.ndarray:
    """Karp-style patching: take the assignment's cycle cover and repeatedly join the two
    cycles whose cheapest edge exchange (a→a', b→b' become a→b', b→a') costs least."""
    n = costs.n
    if n < 2:
        return np.arange(n, dtype=np.intp)
    d = costs.depot
    succ = assignment_successors(costs) if succ is None else succ.copy()
    while True:
        labels = _cycle_labels(succ)
        if np.all(labels == labels[0]):
            break
        here = d[np.arange(n + 1), succ]
        delta = d[:, succ] + d[:, succ].T - here[:, None] - here[None, :]
        delta[labels[:, None] == labels[None, :]] = np.inf
        a, b = np.unravel_index(int(np.argmin(delta)), delta.shape)
        succ[a], succ[b] = succ[b], succ[a]
    order = np.empty(n, dtype=np.intp)
    node = succ[0]
    for k in range(n):
        order[k] = node - 1
        node = succ[node]
    return order
