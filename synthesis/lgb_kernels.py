"""Compiled (numba) generation loop of the Local Grid Bootstrap (:mod:`synthesis.lgb`).

The same steps as :func:`synthesis.lgb.lgb_generate` with the ``"cached"`` search, one
generated frame per iteration of a compiled loop, bit-identical to the numpy path for the
same seed (``tests/synthesis/test_lgb_kernels.py``): the squared distances add the
coordinates in the order of scipy's ``sqeuclidean_distance_double`` (as the numpy path
does), neighbours are ordered by distance and then by row, and every sum over neighbours
or cell members runs in row order (``np.add.accumulate`` in the numpy path).

Neighbour search. As in the numpy path, a step starts from an *anchor*, the observed state
following the drawn neighbour, and computes the distances from the generated state ``y``
to a prefix of the anchor's candidate list, the ``K`` observed states nearest to the
anchor, sorted; the triangle inequality certifies the neighbourhood found in the prefix
(see :mod:`synthesis.lgb`). Here the lists are built lazily, the first time a state is an
anchor, by an exact search of a grid of the states (:mod:`synthesis.lgb_grid`; one cell,
a scan of every state, for small models), into a pool of lists that grows as anchors
come (the numpy path builds all of them in ``lgb_fit`` with a batched kd-tree query,
which costs as much as the whole compiled generation); a search the list cannot certify
asks the grid too (the *fallbacks*). Revisited states reuse their neighbourhood, weights
and cells from a memo, as in the numpy path.

This module imports numba; :mod:`synthesis.lgb` imports it only when the compiled path
runs, so importing the library or the CLI does not load the compiler.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.typed import Dict

from synthesis.lgb_grid import canonical as _canonical
from synthesis.lgb_grid import grid_nearest
from synthesis.lgb_grid import rows_d2 as _rows_d2

__all__ = ["lgb_generate_compiled"]

_SAFETY = 1e-9  # as synthesis.lgb_search._SAFETY


@njit(cache=True)
def _smallest(d2, rows, count, k):
    """Positions of the ``k`` smallest of ``d2[:count]``, by distance then ``rows``."""
    if count <= 2 * k:
        return _canonical(d2, rows, count)
    threshold = np.partition(d2[:count], k - 1)[k - 1]
    picked = np.empty(count, dtype=np.int64)
    n = 0
    for i in range(count):
        if d2[i] <= threshold:
            picked[n] = i
            n += 1
    sub_d2, sub_rows = np.empty(n), np.empty(n, dtype=np.int64)
    for i in range(n):
        sub_d2[i], sub_rows[i] = d2[picked[i]], rows[picked[i]]
    order = _canonical(sub_d2, sub_rows, n)
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = picked[order[i]]
    return out


@njit(cache=True)
def _nearest_all(states, y, k, d2_all, rows_all):
    """Rows and squared distances of the ``k`` states nearest to ``y``, canonical order."""
    n_states = states.shape[0]
    for i in range(n_states):
        rows_all[i] = i
    _rows_d2(states, rows_all, 0, n_states, y, d2_all)
    threshold = np.partition(d2_all, k - 1)[k - 1] if k < n_states else np.inf
    count = 0
    for i in range(n_states):
        if d2_all[i] <= threshold:
            rows_all[count] = i
            count += 1
    picked = np.empty(count)
    for i in range(count):
        picked[i] = d2_all[rows_all[i]]
    order = _canonical(picked, rows_all[:count], count)
    out_rows = np.empty(k, dtype=np.int64)
    out_d2 = np.empty(k)
    for i in range(k):
        out_rows[i] = rows_all[order[i]]
        out_d2[i] = picked[order[i]]
    return out_rows, out_d2


@njit(cache=True)
def _state_key(y):
    """A 64-bit hash of the state's bits (a hit is checked against the stored state)."""
    h = np.int64(-3750763034362895579)
    for b in y.view(np.int64):
        h = (h ^ b) * np.int64(1099511628211)
    return h


@njit(cache=True)
def _grid_search(states, y, k, grid, d2_all, rows_all):
    """The ``k`` states nearest to ``y`` (rows, squared distances), as :func:`_nearest_all`."""
    axes, origin, side, shape, start, rows, margin = grid
    return grid_nearest(states, y, k, axes, origin, side, shape, start, rows, margin, d2_all, rows_all)


@njit(cache=True)
def _neighbourhood(states, y, cand_s, cdist_s, k_min, k_max, radius0, grid, work, near, dist, prefix):
    """The ``k_max`` states nearest to ``y`` into ``near`` / ``dist`` (canonical order).

    ``cand_s`` / ``cdist_s`` are the anchor's candidate list and distances. Returns the
    next step's prefix length and whether the anchor's list certified the result (False:
    the grid answered).
    """
    d2_all, rows_all, d2p, rows_p = work
    n_states = states.shape[0]
    big_k = cand_s.shape[0]
    outside = np.inf if big_k == n_states else cdist_s[big_k - 1]
    size = prefix
    computed = 0  # the second pass only adds the distances the first did not compute
    for scan in range(2):
        for j in range(computed, size):
            rows_p[j] = cand_s[j]
        _rows_d2(states, rows_p, computed, size, y, d2p)
        computed = size
        ranked = _smallest(d2p, rows_p, size, k_max)
        for j in range(k_max):
            dist[j] = math.sqrt(d2p[ranked[j]])
        inside = np.searchsorted(dist, radius0, side="right")
        kth = dist[k_max - 1]
        if inside < k_max:
            kth = max(radius0, dist[k_min - 1])
        ball = kth + math.sqrt(d2p[0])  # cand[s, 0] duplicates the anchor
        bound = cdist_s[size] if size < big_k else outside
        need = np.searchsorted(cdist_s, ball / (1.0 - _SAFETY), side="right")
        if ball < bound * (1.0 - _SAFETY):
            for j in range(k_max):
                near[j] = rows_p[ranked[j]]
            # the next step's first pass: a margin over what this one needed
            return min(big_k, max(min(big_k, k_max + 1), need + (need >> 2) + 32)), True
        if scan == 1 or need >= big_k:
            break
        size = need + 1
    rows_k, d2_k = _grid_search(states, y, k_max, grid, d2_all, rows_all)
    for j in range(k_max):
        near[j] = rows_k[j]
        dist[j] = math.sqrt(d2_k[j])
    return prefix, False


@njit(cache=True)
def _weights_and_cells(successors, near, dist, k, cumulative, codes, deviation, subdivisions):
    """Kernel weights (cumulative) and the grid cell code of each of the ``k`` successors."""
    n_dims = successors.shape[1]
    radius = dist[k - 1]
    if radius > 0:
        factor = -0.5 / (radius * radius)
        total = 0.0
        for j in range(k):
            total = total + math.exp(dist[j] * dist[j] * factor)
            cumulative[j] = total
    else:  # every neighbour duplicates the current state
        for j in range(k):
            cumulative[j] = j + 1.0
    mean = np.empty(n_dims)
    for j in range(k):  # sums in row order from the first term, as np.add.accumulate
        for d in range(n_dims):
            value = successors[near[j], d]
            deviation[j, d] = value
            mean[d] = value if j == 0 else mean[d] + value
    scale = np.zeros(n_dims)
    for d in range(n_dims):
        mean[d] = mean[d] / float(k)
    for j in range(k):
        for d in range(n_dims):
            deviation[j, d] = deviation[j, d] - mean[d]
            scale[d] = max(scale[d], abs(deviation[j, d]))
    half_cells = subdivisions / 2.0
    ceiling = float(subdivisions - 1)
    tiny = np.finfo(np.float64).tiny
    for d in range(n_dims):
        scale[d] = half_cells / max(scale[d], tiny)
    for j in range(k):
        code = 0.0
        power = 1.0
        for d in range(n_dims):
            cell = min(math.floor(deviation[j, d] * scale[d] + half_cells), ceiling)
            code += cell * power
            power *= subdivisions
        codes[j] = code


@njit(cache=True)
def lgb_generate_compiled(
    states,
    successors,
    next_state,
    start,
    uniforms,
    order,
    k_min,
    k_max,
    radius0,
    subdivisions,
    observed,
    n_candidates,
    memo_size,
    grid,
):
    """Generate frames ``order .. N-1`` of an LGB chain; see :func:`synthesis.lgb.lgb_generate`.

    Parameters
    ----------
    states : float array (S, p D); successors : float array (S, D)
    next_state : int array (S,); start : int, the start state
    uniforms : float array (N,), the Generator's draws; order : int, ``p``
    k_min, k_max : int; radius0 : float, the global radius ``r0``
    subdivisions : int; observed : int array of copied columns
    n_candidates : int, ``K`` (at most S)
    memo_size : int, states whose neighbourhood, weights and cells are kept for a revisit
    grid : tuple, the grid of :func:`synthesis.lgb_index.state_grid` (``axes``, ``origin``,
        ``side``, ``shape``, ``start``, ``rows``) and the projection's rounding margin

    Returns
    -------
    frames (N - p, D), chosen (N - p,) rows of the drawn successors' states,
    sizes (N - p,), cell_counts (N - p,), searches, fallbacks
    """
    n_states, m = states.shape
    n_dims = successors.shape[1]
    n_frames = uniforms.shape[0]
    n_out = max(n_frames - order, 0)
    frames = np.empty((n_out, n_dims))
    chosen = np.empty(n_out, dtype=np.int64)
    sizes = np.empty(n_out, dtype=np.int64)
    cell_counts = np.empty(n_out, dtype=np.int64)
    # candidate lists of the anchors met so far, in a pool that doubles when full (an
    # (S, K) table would reserve gigabytes at the paper's size for a few thousand lists)
    pool_row = np.full(n_states, -1, dtype=np.int64)
    cand = np.empty((min(n_states, 256), n_candidates), dtype=np.int64)
    cdist = np.empty((min(n_states, 256), n_candidates))
    used = 0
    work = (
        np.empty(n_states),
        np.empty(n_states, dtype=np.int64),
        np.empty(n_candidates),
        np.empty(n_candidates, dtype=np.int64),
    )
    dist = np.empty(k_max)
    near = np.empty(k_max, dtype=np.int64)
    cumulative = np.empty(k_max)
    codes = np.empty(k_max)
    deviation = np.empty((k_max, n_dims))
    # revisited states (the chain often comes back to the same barycentre, to the bit)
    # reuse what depends on the state alone: neighbours, weights and cell codes
    memo = Dict.empty(key_type=types.int64, value_type=types.int64)
    memo_states = np.empty((memo_size, m))
    memo_k = np.empty(memo_size, dtype=np.int64)
    memo_near = np.empty((memo_size, k_max), dtype=np.int64)
    memo_cumulative = np.empty((memo_size, k_max))
    memo_codes = np.empty((memo_size, k_max))
    prefix = min(n_candidates, k_max + 1)
    y = states[start].copy()
    anchor = start
    searches = fallbacks = 0
    frame = np.empty(n_dims)
    for t in range(order, n_frames):
        key = _state_key(y)
        slot = memo[key] if key in memo else -1
        if slot >= 0:
            for j in range(m):
                if memo_states[slot, j] != y[j]:
                    slot = -1  # a hash collision: search
                    break
        if slot >= 0:
            k = memo_k[slot]
            for j in range(k):
                near[j] = memo_near[slot, j]
                cumulative[j] = memo_cumulative[slot, j]
                codes[j] = memo_codes[slot, j]
        else:
            searches += 1
            if pool_row[anchor] < 0:
                if used == cand.shape[0]:
                    grown = min(n_states, 2 * used)
                    cand_new = np.empty((grown, n_candidates), dtype=np.int64)
                    cdist_new = np.empty((grown, n_candidates))
                    cand_new[:used], cdist_new[:used] = cand[:used], cdist[:used]
                    cand, cdist = cand_new, cdist_new
                rows_s, d2_s = _grid_search(states, states[anchor], n_candidates, grid, work[0], work[1])
                for j in range(n_candidates):
                    cand[used, j] = rows_s[j]
                    cdist[used, j] = math.sqrt(d2_s[j])
                pool_row[anchor] = used
                used += 1
            row = pool_row[anchor]
            prefix, certified = _neighbourhood(
                states, y, cand[row], cdist[row], k_min, k_max, radius0, grid, work, near, dist, prefix
            )
            fallbacks += 0 if certified else 1
            k = np.searchsorted(dist, radius0, side="right")
            k = k_min if k < k_min else k_max if k > k_max else k
            _weights_and_cells(successors, near, dist, k, cumulative, codes, deviation, subdivisions)
            if len(memo) < memo_size and key not in memo:
                slot = len(memo)
                memo[key] = slot
                memo_states[slot] = y
                memo_k[slot] = k
                memo_near[slot, :k] = near[:k]
                memo_cumulative[slot, :k] = cumulative[:k]
                memo_codes[slot, :k] = codes[:k]
        drawn = np.searchsorted(cumulative[:k], uniforms[t] * cumulative[k - 1], side="right")
        if drawn >= k:
            drawn = k - 1
        code = codes[drawn]
        members = 0
        for j in range(k):
            if codes[j] == code:
                for d in range(n_dims):
                    value = successors[near[j], d]
                    frame[d] = value if members == 0 else frame[d] + value
                members += 1
        for d in range(n_dims):
            frame[d] = frame[d] / members
        pick = near[drawn]
        for c in observed:
            frame[c] = successors[pick, c]
        out = t - order
        frames[out] = frame
        chosen[out] = pick
        sizes[out] = k
        cell_counts[out] = members
        anchor = next_state[pick]
        # the state shifts: newest frame first
        for j in range(m - 1, n_dims - 1, -1):
            y[j] = y[j - n_dims]
        for d in range(n_dims):
            y[d] = frame[d]
    return frames, chosen, sizes, cell_counts, searches, fallbacks


@njit(cache=True)
def lgb_dynamic_compiled(
    states,
    grid,
    increments,
    successors,
    following,
    group_start,
    group_rows,
    level,
    is_level,
    observed,
    start,
    uniforms,
    branches,
    order,
    k_min,
    k_max,
    radius0,
    scale,
    subdivisions,
    block,
    pull,
):
    """Frames ``order .. N-1`` of :func:`synthesis.lgb_dynamic.lgb_dynamic_generate`.

    The numpy reference's steps, in the same floating-point order: full-scan neighbours
    at block starts (by distance, then row), the kernel and grid of
    :func:`_weights_and_cells` over ``grid``, then per frame the members' mean increment
    and successor (summed in neighbour order), the pull, and the state shift.

    Returns
    -------
    frames (N - p, D), chosen (N - p,) the drawn member's state per frame, sizes
    (N - p,) neighbourhood sizes at block starts (0 elsewhere), counts (N - p,) members.
    """
    n_states, m = states.shape
    n_dims = successors.shape[1]
    n_frames = uniforms.shape[0]
    n_out = max(n_frames - order, 0)
    frames = np.empty((n_out, n_dims))
    chosen = np.empty(n_out, dtype=np.int64)
    sizes = np.zeros(n_out, dtype=np.int64)
    counts = np.empty(n_out, dtype=np.int64)
    d2_all = np.empty(n_states)
    rows_all = np.empty(n_states, dtype=np.int64)
    dist = np.empty(k_max)
    cumulative = np.empty(k_max)
    codes = np.empty(k_max)
    deviation = np.empty((k_max, grid.shape[1]))
    members = np.empty(k_max, dtype=np.int64)
    moved = np.empty(k_max + 1, dtype=np.int64)
    n_members = 0
    lead = 0
    left = 0
    y = states[start].copy()
    frame = np.empty(n_dims)
    step = np.empty(n_dims)
    nxt = np.empty(n_dims)
    n_level = level.shape[0]
    shift = (order - 1) * n_dims
    for t in range(order, n_frames):
        out = t - order
        if left == 0:
            near, d2 = _nearest_all(states, y, k_max, d2_all, rows_all)
            for j in range(k_max):
                dist[j] = math.sqrt(d2[j])
            k = np.searchsorted(dist, radius0, side="right")
            k = k_min if k < k_min else k_max if k > k_max else k
            _weights_and_cells(grid, near, dist, k, cumulative, codes, deviation, subdivisions)
            drawn = np.searchsorted(cumulative[:k], uniforms[t] * cumulative[k - 1], side="right")
            if drawn >= k:
                drawn = k - 1
            n_members = 0
            for j in range(k):
                if codes[j] == codes[drawn]:
                    members[n_members] = near[j]
                    n_members += 1
            lead = near[drawn]
            left = block
            sizes[out] = k
        for i in range(n_members):
            for d in range(n_dims):
                a, b = increments[members[i], d], successors[members[i], d]
                step[d] = a if i == 0 else step[d] + a
                nxt[d] = b if i == 0 else nxt[d] + b
        for d in range(n_dims):
            step[d] = step[d] / float(n_members)
            nxt[d] = nxt[d] / float(n_members)
            if is_level[d]:
                value = y[d] + step[d]
                frame[d] = value + pull * (nxt[d] - value)
            else:
                frame[d] = nxt[d]
        for c in observed:
            if is_level[c]:
                value = y[c] + increments[lead, c]
                frame[c] = value + pull * (successors[lead, c] - value)
            else:
                frame[c] = successors[lead, c]
        for d in range(n_dims):
            frames[out, d] = frame[d]
        chosen[out] = lead
        counts[out] = n_members
        # the state shifts: newest frame first, then the older frames, then the velocity
        for j in range(n_level):
            y[m - n_level + j] = scale * (frame[level[j]] - y[level[j]])
        for j in range(shift - 1, -1, -1):
            y[n_dims + j] = y[j]
        for d in range(n_dims):
            y[d] = frame[d]
        left -= 1
        # every member, then the lead, moves to a state following it; a path that ends
        # forces a new draw (as the numpy loop, which then keeps none of the moves)
        u = branches[t]
        ended = False
        for i in range(n_members + 1):
            row = members[i] if i < n_members else lead
            group = following[row]
            if group < 0:
                ended = True
                break
            count = group_start[group + 1] - group_start[group]
            pick = min(np.int64(u * count), count - 1)
            moved[i] = group_rows[group_start[group] + max(pick, 0)]
        if ended:
            left = 0
        else:
            for i in range(n_members):
                members[i] = moved[i]
            lead = moved[n_members]
    return frames, chosen, sizes, counts
