"""A certificate: the assignment (cycle-cover) relaxation bounds the optimum from below.

Every order is a Hamiltonian cycle through the depot node of ``CostModel.depot``, and every such
cycle is an assignment of one successor to each node; the cheapest assignment (which may split
into several cycles) can therefore only be shorter than the best order.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from sorter_gui.planning.problem import CostModel


def assignment_lower_bound(costs: CostModel) -> float:
    """Lower bound on the total length of any order (fixed pick→drop legs included)."""
    if costs.n == 0:
        return float(costs.depot[0, 0])
    matrix = costs.depot.copy()
    np.fill_diagonal(matrix, np.inf)
    rows, cols = linear_sum_assignment(matrix)
    return float(matrix[rows, cols].sum()) + costs.fixed
