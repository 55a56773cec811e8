"""Held-Karp dynamic programming: the exact optimum for small problems, vectorised per layer."""

from __future__ import annotations

import numpy as np

from sorter_gui.planning.problem import CostModel

EXACT_MAX_ITEMS = 15  # 2^15 * 15 states; n = 12 takes a few milliseconds


def held_karp(costs: CostModel) -> np.ndarray:
    """The optimal order. ``dp[mask, j]`` is the cheapest way to serve the items of ``mask``
    ending with item ``j``; layers of equal popcount are filled at once with numpy."""
    n = costs.n
    if n > EXACT_MAX_ITEMS:
        raise ValueError(f"exact: at most {EXACT_MAX_ITEMS} items (Held-Karp), got {n}")
    if n == 0:
        return np.empty(0, dtype=np.intp)
    full = 1 << n
    bits = np.arange(n)
    dp = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, dtype=np.int8)
    dp[1 << bits, bits] = costs.start
    masks_all = np.arange(full)
    popcount = ((masks_all[:, None] >> bits) & 1).sum(axis=1)
    into = np.ascontiguousarray(costs.link.T)  # into[j, i] = link[i, j]
    for size in range(1, n):
        masks = np.nonzero(popcount == size)[0]
        # (M, next j, last i): the minimum runs along the contiguous last axis
        cand = dp[masks][:, None, :] + into[None, :, :]
        best_i = np.argmin(cand, axis=2)
        best = np.take_along_axis(cand, best_i[:, :, None], axis=2)[:, :, 0]
        m_idx, j_idx = np.nonzero(((masks[:, None] >> bits) & 1) == 0)
        new = masks[m_idx] | (1 << j_idx)
        dp[new, j_idx] = best[m_idx, j_idx]
        parent[new, j_idx] = best_i[m_idx, j_idx]
    last = int(np.argmin(dp[full - 1] + costs.end))
    order = []
    mask = full - 1
    while last >= 0:
        order.append(last)
        prev = int(parent[mask, last])
        mask ^= 1 << last
        last = prev
    return np.array(order[::-1], dtype=np.intp)
