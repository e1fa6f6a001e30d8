"""Exact ``k``-th nearest-state distances for the LGB's global radius, compiled (numba).

:func:`synthesis.lgb_index.global_radius` takes the median over query states of the
distance to their ``k``-th nearest observed state. The kd-tree answers each query in
30-140 microseconds in the 12-16 dimensions of :func:`synthesis.lgb_dynamic.lgb_dynamic_fit`
(2.6 of its 3 seconds at 200 fps, ``bench/bench_lgb.py``): the ball around a state meets
most of the tree's boxes in that many dimensions. The observed states, though, lie along
recorded paths, and the queries come in row order, which is mostly path order. Two
triangle inequalities then bound every query from its predecessor in the list:

* **Upper bound.** If the previous query ``s'`` has its ``k``-th distance ``r'``, the
  ``k`` states within ``r'`` of ``s'`` lie within ``u = r' + |s - s'|`` of ``s``: the
  ``k``-th distance of ``s`` is at most ``u`` (at 200 fps about 1.1 ``r``).
* **Leader.** The queries are cut into groups of :data:`GROUP` consecutive ones; the
  distances from the group's middle query ``l`` (its *leader*) to every state are computed
  once per group. A state ``z`` within ``u`` of ``s`` lies within ``u + |s - l|`` of
  ``l``: only those states of the leader's row are candidates, a few hundred of 8,400.

Each candidate's squared distance is then computed in the kd-tree's order of addition
(scipy's ``sqeuclidean_distance_double``, as :func:`synthesis.lgb_grid.rows_d2`), and the
``k``-th smallest is the tree's to the bit: every state nearer than ``u`` is a candidate
(the bounds carry a relative margin of 1e-9, far above rounding), so the ``k`` smallest
candidates are the ``k`` smallest of all. A candidate is dropped as soon as a partial sum
of its squares exceeds ``u^2`` (partial sums of non-negative terms never exceed the total,
in floating point too). ``tests/synthesis/test_lgb_radius.py`` checks the result against
the tree.

Cost: the leaders' rows are ``S^2 m / GROUP`` operations (35 ms for ``S = 8,400``, ``m = 16``)
and grow as the square of the database, the tree's queries more slowly. Measured (CPU
seconds of the four processes' dynamic fits, one core, loaded machine): the synthetic
200 fps emotion of ``bench/bench_lgb.py`` (8,400 states) 0.4 against the tree's 2.6; one
demo actor emotion (4 clips at 200 fps, 5,800 states) 0.19-0.23 against 0.31-0.35; two
(21,700 states) 1.7-1.9 against 1.75-1.8, even. Above :data:`MAX_STATES` states
:func:`synthesis.lgb_index.global_radius` keeps the tree. Queries far apart (a sparse
sample) get loose bounds and scan more candidates, correct but slower: the sampled radius
of :func:`synthesis.lgb.lgb_fit` keeps the tree.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["GROUP", "MAX_STATES", "kth_distances"]

GROUP = 8  # queries per leader (4-16 within 25 % of the best on bench_lgb's data)
MAX_STATES = 15_000  # above this the leaders' rows (quadratic) cost about the tree's
_MARGIN = 1e-9  # relative margin of the bounds, far above their rounding


@njit(cache=True)
def _d2_within(states, row, y, limit):
    """Squared distance of ``states[row]`` to ``y`` in the kd-tree's order of addition, or
    inf once a partial sum exceeds ``limit`` (then the total does too)."""
    m = y.shape[0]
    if m < 8:  # left to right, as the tree below 8 coordinates
        total = 0.0
        for j in range(m):
            d = states[row, j] - y[j]
            total = total + d * d
        return total
    d0, d1 = states[row, 0] - y[0], states[row, 1] - y[1]
    d2, d3 = states[row, 2] - y[2], states[row, 3] - y[3]
    a0, a1, a2, a3 = d0 * d0, d1 * d1, d2 * d2, d3 * d3
    last = m // 4 * 4 - 4
    for b in range(4, last + 1, 4):
        if a0 + a1 + a2 + a3 > limit:  # ((a0 + a1) + a2) + a3 <= the tree's total
            return np.inf
        d0, d1 = states[row, b] - y[b], states[row, b + 1] - y[b + 1]
        d2, d3 = states[row, b + 2] - y[b + 2], states[row, b + 3] - y[b + 3]
        a0, a1, a2, a3 = a0 + d0 * d0, a1 + d1 * d1, a2 + d2 * d2, a3 + d3 * d3
    total = a0 + a1
    total = total + a2
    total = total + a3
    for j in range(last + 4, m):
        d = states[row, j] - y[j]
        total = total + d * d
    return total


@njit(cache=True)
def _distance(states, a, b):
    """|states[a] - states[b]| in any order of addition (used in bounds only)."""
    total = 0.0
    for j in range(states.shape[1]):
        d = states[a, j] - states[b, j]
        total += d * d
    return math.sqrt(total)


@njit(cache=True)
def _kth_squared(states, states_t, queries, k, group):
    """Squared ``k``-th distances (Q,) of ``states[queries]``; see the module docstring."""
    n_states, m = states.shape
    n_queries = queries.shape[0]
    out = np.empty(n_queries)
    lead = np.empty(n_states)  # squared distances of the group's leader to every state
    to_leader = np.empty(group)  # distances of the group's queries to the leader
    group_rows = np.empty(n_states, dtype=np.int64)
    kept = np.empty(n_states)
    widen = (1.0 + _MARGIN) ** 2
    previous, previous_kth = -1, np.inf  # the last answered query and its k-th distance
    for g0 in range(0, n_queries, group):
        g1 = min(g0 + group, n_queries)
        leader = queries[(g0 + g1) // 2]
        for j in range(n_states):  # coordinate-major: vectorises over the states
            d = states_t[0, j] - states_t[0, leader]
            lead[j] = d * d
        for c in range(1, m):
            yc = states_t[c, leader]
            for j in range(n_states):
                d = states_t[c, j] - yc
                lead[j] += d * d
        # the group's candidates: within u + |s - l| of l for some query s of the group,
        # u bounded from the previous group's last query (the later ones are nearer)
        reach = 0.0 if previous >= 0 else np.inf
        for i in range(g0, g1):
            to_leader[i - g0] = math.sqrt(lead[queries[i]])
            if previous >= 0:
                u = previous_kth + _distance(states, queries[i], previous)
                reach = max(reach, u + to_leader[i - g0])
        reach2 = reach * reach * widen
        n_group = 0
        for j in range(n_states):
            if lead[j] <= reach2:
                group_rows[n_group] = j
                n_group += 1
        start, start_kth = previous, previous_kth
        for i in range(g0, g1):
            s = queries[i]
            y = states[s]
            upper = np.inf
            if previous >= 0:  # the tighter bound: from the previous query, or the group's start
                upper = previous_kth + _distance(states, s, previous)
                upper = min(upper, start_kth + _distance(states, s, start))
            limit = upper * upper * widen + 1e-300  # >= the k-th squared distance
            near2 = (upper + to_leader[i - g0]) ** 2 * widen
            n = 0
            for p in range(n_group):
                z = group_rows[p]
                if lead[z] <= near2:
                    d2 = _d2_within(states, z, y, limit)
                    if d2 <= limit:
                        kept[n] = d2
                        n += 1
            if n < k:  # the bounds hold, so this cannot happen; if it did, scan all
                n = 0
                for z in range(n_states):
                    kept[n] = _d2_within(states, z, y, np.inf)
                    n += 1
            kth = np.partition(kept[:n], k - 1)[k - 1]
            out[i] = kth
            previous, previous_kth = s, math.sqrt(kth)
    return out


def kth_distances(states: np.ndarray, queries: np.ndarray, k: int) -> np.ndarray:
    """Distance of each query state to its ``k``-th nearest state (itself the first), exact.

    Parameters
    ----------
    states : float array of shape (S, m), file unit
    queries : int array of shape (Q,)
        Rows of ``states``, best in path order (consecutive states near each other).
    k : int, 1 <= k <= S

    Returns
    -------
    float array of shape (Q,), file unit: ``cKDTree(states).query(states[queries], k=[k])``'s
    distances, bit for bit.
    """
    states = np.ascontiguousarray(states, dtype=np.float64)
    queries = np.ascontiguousarray(queries, dtype=np.int64)
    if not 1 <= k <= len(states):
        raise ValueError(f"`k` must lie in [1, {len(states)}], got {k}")
    if queries.size == 0:
        return np.empty(0)
    return np.sqrt(_kth_squared(states, np.ascontiguousarray(states.T), queries, int(k), GROUP))
