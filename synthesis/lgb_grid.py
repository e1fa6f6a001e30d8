"""Exact nearest observed states through a grid, for the compiled LGB loop (:mod:`synthesis.lgb_kernels`).

The compiled loop needs, for each new anchor and for each search its candidate list cannot
certify, the ``k`` observed states nearest to a point, by distance then row. A scan of
every state made its generation grow with the database (exponent 1.64 in
``bench/bench_growth.py``); here the states sit in the cells of a uniform grid over their
first three principal coordinates (:func:`synthesis.lgb_index.state_grid`) and the search
visits the cells in rings of growing Chebyshev distance around the point's cell. The
projection is orthonormal, so a state outside the visited box lies at least the box's
distance ``b`` from the point; the search stops once ``k`` visited states lie nearer than
``b`` (with a margin far above rounding). Every state within the ``k``-th distance, ties
included, has then been visited, and the visited ones are ranked exactly as the full scan
ranks all of them (same squared distances bit for bit, by distance then row): the result
is the scan's, which ``tests/synthesis/test_lgb_grid.py`` checks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["canonical", "grid_nearest", "rows_d2"]

_MARGIN = 1e-9  # relative margin of the box bound, far above the projection's rounding


@njit(cache=True)
def rows_d2(states, rows, start, stop, y, out):
    """Squared distances ``out[i]`` of ``states[rows[i]]`` (m,) to ``y`` (m,) for ``i`` in
    ``start .. stop - 1``, the coordinates summed as the kd-tree does: left to right
    below 8, else in 4 accumulators over the blocks of 4, then the rest."""
    m = y.shape[0]
    if m < 8:
        for i in range(start, stop):
            row = states[rows[i]]
            total = 0.0
            for j in range(m):
                d = row[j] - y[j]
                total = total + d * d
            out[i] = total
        return
    last = m // 4 * 4 - 4
    y0, y1, y2, y3 = y[0], y[1], y[2], y[3]
    for i in range(start, stop):
        row = states[rows[i]]
        d0, d1, d2, d3 = row[0] - y0, row[1] - y1, row[2] - y2, row[3] - y3
        a0, a1, a2, a3 = d0 * d0, d1 * d1, d2 * d2, d3 * d3
        for b in range(4, last + 1, 4):
            d0, d1 = row[b] - y[b], row[b + 1] - y[b + 1]
            d2, d3 = row[b + 2] - y[b + 2], row[b + 3] - y[b + 3]
            a0, a1, a2, a3 = a0 + d0 * d0, a1 + d1 * d1, a2 + d2 * d2, a3 + d3 * d3
        total = a0 + a1
        total = total + a2
        total = total + a3
        for j in range(last + 4, m):
            d = row[j] - y[j]
            total = total + d * d
        out[i] = total


@njit(cache=True)
def canonical(d2, rows, count):
    """Positions (count,) of ``d2[:count]`` sorted by distance, then by ``rows``."""
    order = np.argsort(d2[:count], kind="mergesort")
    start = 0
    while start < count:  # ties: insertion sort of each run of equal distances by row
        end = start + 1
        while end < count and d2[order[end]] == d2[order[start]]:
            end += 1
        for i in range(start + 1, end):
            item = order[i]
            j = i - 1
            while j >= start and rows[order[j]] > rows[item]:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = item
        start = end
    return order


@njit(cache=True)
def grid_nearest(states, y, k, axes, origin, side, shape, start, rows, margin, d2_all, rows_all):
    """Rows and squared distances of the ``k`` states nearest to ``y``, by distance then row.

    Parameters
    ----------
    states : float array (S, m); y : float array (m,); k : int (1 <= k <= S)
    axes, origin, side, shape, start, rows : the grid of :func:`synthesis.lgb_index.state_grid`
        (``side`` a float, ``shape`` three cells counts)
    margin : float, file unit, an absolute bound of the projection's rounding
    d2_all : float array (S,), rows_all : int array (S,), work space

    Returns
    -------
    rows (k,), squared distances (k,)
    """
    q = np.empty(3)
    c = np.empty(3, dtype=np.int64)
    for d in range(3):
        total = 0.0
        for j in range(y.shape[0]):
            total += y[j] * axes[j, d]
        q[d] = total
        cell = math.floor((total - origin[d]) / side)
        c[d] = min(max(cell, 0), shape[d] - 1)
    s0, s1, s2 = shape[0], shape[1], shape[2]
    count = 0
    r = 0
    reach = np.inf  # the k-th distance among the states visited so far, with the margin
    while True:
        # the cells at Chebyshev distance r from c (the ring), clipped to the grid, but for
        # those whose box lies beyond ``reach`` (none of their states can be among the k)
        for i in range(max(c[0] - r, 0), min(c[0] + r, s0 - 1) + 1):
            gap = max(origin[0] + i * side - q[0], q[0] - origin[0] - (i + 1) * side, 0.0)
            gap_i = gap * gap
            edge_i = abs(i - c[0]) == r
            for j in range(max(c[1] - r, 0), min(c[1] + r, s1 - 1) + 1):
                gap = max(origin[1] + j * side - q[1], q[1] - origin[1] - (j + 1) * side, 0.0)
                gap_j = gap_i + gap * gap
                if gap_j > reach * reach:
                    continue
                edge = edge_i or abs(j - c[1]) == r
                step = 1 if edge or r == 0 else 2 * r  # inside the ring's faces only the two ends
                for h in range(c[2] - r, c[2] + r + 1, step):
                    if h < 0 or h >= s2:
                        continue
                    gap = max(origin[2] + h * side - q[2], q[2] - origin[2] - (h + 1) * side, 0.0)
                    if gap_j + gap * gap > reach * reach:
                        continue
                    cell = (i * s1 + j) * s2 + h
                    first = count
                    for p in range(start[cell], start[cell + 1]):
                        rows_all[count] = rows[p]
                        count += 1
                    rows_d2(states, rows_all, first, count, y, d2_all)
        # distance from y's projection to the nearest cell outside the visited box
        bound = np.inf
        for d in range(3):
            if c[d] - r > 0:
                bound = min(bound, q[d] - (origin[d] + (c[d] - r) * side))
            if c[d] + r < shape[d] - 1:
                bound = min(bound, origin[d] + (c[d] + r + 1) * side - q[d])
        if bound == np.inf:
            break  # every cell visited
        if count >= k:
            kth = np.partition(d2_all[:count], k - 1)[k - 1]
            reach = math.sqrt(kth) * (1.0 + _MARGIN) + margin
            if reach < bound:
                break
        r += 1
    threshold = np.partition(d2_all[:count], k - 1)[k - 1] if k < count else np.inf
    n = 0
    for i in range(count):
        if d2_all[i] <= threshold:
            d2_all[n] = d2_all[i]
            rows_all[n] = rows_all[i]
            n += 1
    order = canonical(d2_all, rows_all, n)
    out_rows = np.empty(k, dtype=np.int64)
    out_d2 = np.empty(k)
    for i in range(k):
        out_rows[i] = rows_all[order[i]]
        out_d2[i] = d2_all[order[i]]
    return out_rows, out_d2
