"""The walk of :mod:`synthesis.lgb_walk`, compiled: the same steps as its ``_walk``, bit for bit.

A frame-by-frame recursion (each frame starts from the state the previous one reached), so
it cannot be vectorised over frames; compiled it runs in microseconds per frame instead of
the numpy loop's tens. This module imports numba; :mod:`synthesis.lgb_walk` imports it
only when the compiled path runs.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _search_right(row: np.ndarray, value: float) -> int:
    """``np.searchsorted(row, value, "right")`` on a sorted row."""
    lo, hi = 0, len(row)
    while lo < hi:
        mid = (lo + hi) // 2
        if row[mid] <= value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def walk_compiled(
    frames, state_frames, successor_frames, next_state, path_starts, neighbours, cumulative,
    acceptance, is_rate, weights, uniforms, start, order, block, pull,
):  # fmt: skip
    """See :func:`synthesis.lgb_walk._walk` (same arguments and results)."""
    n_out = max(uniforms.shape[1] - order, 0)
    n_dims, k = frames.shape[1], neighbours.shape[1]
    n_paths = len(path_starts) - 1
    lengths = np.empty(n_paths, dtype=np.int64)
    for r in range(n_paths):
        lengths[r] = path_starts[r + 1] - path_starts[r]
    total = path_starts[n_paths] - path_starts[0]
    spent = np.zeros(n_paths, dtype=np.int64)
    path_of = np.empty(path_starts[n_paths], dtype=np.int64)
    for r in range(n_paths):
        path_of[path_starts[r] : path_starts[r + 1]] = r
    out = np.empty((n_out, n_dims))
    walked = np.empty(n_out, dtype=np.int64)
    proposed = np.zeros(n_out, dtype=np.bool_)
    rejected = 0
    offset = np.zeros(n_dims)
    gap = np.zeros(n_dims)
    deficit = np.empty(n_paths, dtype=np.int64)
    ramp = len(weights)
    lead, left = start, block
    for t in range(n_out):
        c = t + order
        if left == 0:
            left = block
            proposed[t] = True
            row = cumulative[lead]
            m = min(_search_right(row, uniforms[1, c] * row[k - 1]), k - 1)
            if uniforms[2, c] < acceptance[lead, m]:
                other = neighbours[lead, m]
                own, theirs = state_frames[lead, 0], state_frames[other, 0]
                for d in range(n_dims):
                    offset[d] += frames[own, d] - frames[theirs, d]
                lead = other
            else:
                rejected += 1
        s = successor_frames[lead]
        joining = ramp < len(weights)
        for d in range(n_dims):
            offset[d] *= 1.0 - pull
            if is_rate[d]:
                offset[d] = 0.0
                out[t, d] = frames[s, d]
            else:
                value = frames[s, d] + offset[d]
                if joining:
                    value += weights[ramp] * gap[d]
                out[t, d] = value
        if joining:
            ramp += 1
        walked[t] = lead
        spent[path_of[lead]] += 1
        lead = next_state[lead]
        left -= 1
        if lead < 0:
            done = 0
            for r in range(n_paths):
                done += spent[r]
            best = -(2**62)
            ties = 0
            for r in range(n_paths):
                deficit[r] = lengths[r] * done - spent[r] * total
                if deficit[r] > best:
                    best, ties = deficit[r], 1
                elif deficit[r] == best:
                    ties += 1
            pick = min(int(uniforms[3, c] * ties), ties - 1)
            path = 0
            for r in range(n_paths):
                if deficit[r] == best:
                    if pick == 0:
                        path = r
                        break
                    pick -= 1
            lead, left = path_starts[path], block
            first = state_frames[lead, 0]
            for d in range(n_dims):
                gap[d] = 0.0 if is_rate[d] else out[t, d] - offset[d] - frames[first, d]
            ramp = 0
    return out, walked, proposed, rejected
