"""Compiled (numba) running median of the IK's smoothing pass (:func:`synthesis.ik.sweep._smooth`).

The numpy version (:func:`synthesis.ik.sweep._median_in_time`) partitions a copy of every
window: at 200 fps (a 35-frame window) that copy and partition were a tenth of a whole
reconstruction. Here each column keeps its window sorted as it slides, one element out
and one in per frame. An odd window's median is one of its elements, so both return the
same values (tested; ``==`` equal, as are -0.0 and 0.0).

Imports numba: :mod:`synthesis.ik.sweep` imports it only on the compiled backend.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["median_in_time_compiled"]


@njit(cache=True)
def _running_median(columns, half, out):  # pragma: no cover - compiled
    n_frames, n_columns = columns.shape
    size = 2 * half + 1
    window = np.empty(size)
    for col in range(n_columns):
        # the first window, edges repeated ("nearest"), sorted by insertion
        for k in range(size):
            v = columns[min(max(k - half, 0), n_frames - 1), col]
            i = k
            while i > 0 and window[i - 1] > v:
                window[i] = window[i - 1]
                i -= 1
            window[i] = v
        out[0, col] = window[half]
        for f in range(1, n_frames):
            gone = columns[min(max(f - 1 - half, 0), n_frames - 1), col]
            new = columns[min(f + half, n_frames - 1), col]
            i = 0
            while window[i] != gone:  # it is in the window: found before the end
                i += 1
            # drop it and insert the new value, shifting the elements between
            while i > 0 and window[i - 1] > new:
                window[i] = window[i - 1]
                i -= 1
            while i < size - 1 and window[i + 1] < new:
                window[i] = window[i + 1]
                i += 1
            window[i] = new
            out[f, col] = window[half]


def median_in_time_compiled(theta: np.ndarray, size: int) -> np.ndarray:
    """:func:`synthesis.ik.sweep._median_in_time`: running median over ``size`` (odd)
    frames (axis 0, edges repeated) of every column of ``theta`` (F, ...), compiled."""
    if size % 2 != 1 or not 1 <= size:
        raise ValueError(f"`size` must be a positive odd number, got {size!r}")
    columns = np.ascontiguousarray(theta.reshape(len(theta), -1), dtype=np.float64)
    out = np.empty_like(columns)
    if len(columns):
        _running_median(columns, size // 2, out)
    return out.reshape(theta.shape)
