"""Tests for synthesis/lgb_grid.py: the grid's nearest states are the full scan's, bit for bit.

The reference is ``lgb_kernels._nearest_all``, the scan of every state that the compiled
LGB used before the grid, itself tested against the numpy LGB in ``test_lgb_kernels.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from synthesis.lgb_grid import grid_nearest
from synthesis.lgb_index import state_grid
from synthesis.lgb_kernels import _nearest_all


def _grid_args(states: np.ndarray, side: float) -> tuple:
    grid = state_grid(states, side)
    margin = 1e-9 * (float(np.abs(grid["projected"]).max()) + 1.0)
    return (
        grid["axes"],
        grid["origin"],
        float(grid["side"][0]),
        grid["shape"],
        grid["start"],
        grid["rows"],
        margin,
    )


def _check(states: np.ndarray, queries: np.ndarray, k: int, side: float) -> None:
    args = _grid_args(states, side)
    n = len(states)
    for y in queries:
        y = np.ascontiguousarray(y)
        rows, d2 = grid_nearest(states, y, k, *args, np.empty(n), np.empty(n, dtype=np.int64))
        rows_ref, d2_ref = _nearest_all(states, y, k, np.empty(n), np.empty(n, dtype=np.int64))
        np.testing.assert_array_equal(rows, rows_ref)
        np.testing.assert_array_equal(d2, d2_ref)


@pytest.mark.parametrize(("dims", "k"), [(1, 5), (2, 40), (3, 300), (6, 100), (9, 300)])
def test_grid_equals_the_full_scan_on_noise(dims: int, k: int) -> None:
    rng = np.random.default_rng(dims)
    states = rng.normal(size=(4000, dims)) * rng.uniform(0.5, 3.0, dims)
    queries = np.concatenate([states[::400], rng.normal(size=(10, dims)) * 4])  # some far off the data
    for side in (0.05, 0.5, 5.0):
        _check(states, queries, k, side)


def test_grid_orders_exact_ties_by_row() -> None:
    # integer positions: many states at exactly equal distances, and duplicates
    states = np.random.default_rng(1).integers(0, 6, size=(1500, 3)).astype(float)
    _check(states, states[::50] + 0.5, 60, 1.0)
    _check(states, states[::50], 200, 0.7)


def test_grid_equals_the_full_scan_on_closed_200_fps_trajectories() -> None:
    from synthesis.transitions import close_trajectories, transition_frames

    rng = np.random.default_rng(9)
    t = np.arange(1500) / 200.0
    freq, phase = rng.uniform(0.3, 2.0, (3, 9)), rng.uniform(0, 2 * np.pi, (3, 9))
    sequences = [10 * np.sin(2 * np.pi * freq * (t + s)[:, None, None] + phase).sum(1) for s in range(3)]
    states = close_trajectories(sequences, transition_frames=transition_frames(200.0)).frames
    _check(np.ascontiguousarray(states), states[::97] + 0.01, 300, 0.5)


def test_all_states_when_k_is_the_database() -> None:
    states = np.random.default_rng(2).normal(size=(50, 2))
    _check(states, states[:5], 50, 0.2)
