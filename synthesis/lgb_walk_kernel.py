"""The frames of :mod:`synthesis.lgb_walk` between two proposed jumps, compiled.

The same steps as :func:`synthesis.lgb_walk._walk_segment`, bit for bit: a frame-by-frame
recursion (each frame starts from the state the previous one reached), so it cannot be
vectorised over frames; compiled it takes well under a microsecond a frame instead of the
numpy loop's ten. The proposals between segments stay in Python (a neighbourhood query of
the walked state, a few hundred per 30,000 frames). This module imports numba;
:mod:`synthesis.lgb_walk` imports it only when the compiled path runs.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def walk_segment_compiled(
    frames, state_frames, successor_frames, next_state, path_starts, is_rate, weights, uniforms, order,
    block, pull, t, lead, left, ramp, offset, gap, spent, out, walked,
):  # fmt: skip
    """See :func:`synthesis.lgb_walk._walk_segment` (same arguments and results)."""
    n_out, n_dims = out.shape
    n_paths = len(path_starts) - 1
    total = path_starts[n_paths] - path_starts[0]
    while t < n_out and left > 0:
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
        path = 0
        while path + 1 < n_paths and path_starts[path + 1] <= lead:
            path += 1
        spent[path] += 1
        lead = next_state[lead]
        left -= 1
        if lead < 0:
            done = 0
            for r in range(n_paths):
                done += spent[r]
            best = -(2**62)
            ties = 0
            for r in range(n_paths):
                deficit = (path_starts[r + 1] - path_starts[r]) * done - spent[r] * total
                if deficit > best:
                    best, ties = deficit, 1
                elif deficit == best:
                    ties += 1
            pick = min(int(uniforms[3, t + order] * ties), ties - 1)
            for r in range(n_paths):
                deficit = (path_starts[r + 1] - path_starts[r]) * done - spent[r] * total
                if deficit == best:
                    if pick == 0:
                        path = r
                        break
                    pick -= 1
            lead, left = path_starts[path], block
            first = state_frames[lead, 0]
            for d in range(n_dims):
                gap[d] = 0.0 if is_rate[d] else out[t, d] - offset[d] - frames[first, d]
            ramp = 0
        t += 1
    return t, lead, left, ramp
