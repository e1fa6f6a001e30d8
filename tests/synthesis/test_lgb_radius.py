"""Tests for synthesis/lgb_radius.py: the compiled k-th distances are the kd-tree's, bit for bit.

The kd-tree (scipy's cKDTree) is the reference: the compiled search must return the same
float64 values, hence the same global radius, on paths (where its bounds are tight), on
queries out of path order (loose bounds), with exact ties and duplicate states, and in
below and above 8 dimensions (the two orders of addition of the tree).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from synthesis.lgb_dynamic import lgb_dynamic_fit
from synthesis.lgb_index import global_radius
from synthesis.lgb_radius import kth_distances
from synthesis.transitions import close_trajectories, transition_frames


def _paths(dims: int, seed: int, n_sequences: int = 3, frames: int = 700) -> np.ndarray:
    """States along smooth random paths (sums of sinusoids), as the LGB's observations."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 200.0
    freq = rng.uniform(0.3, 2.0, size=(n_sequences, 3, dims))
    phase = rng.uniform(0, 2 * np.pi, size=(n_sequences, 3, dims))
    amp = rng.uniform(2.0, 15.0, size=(n_sequences, 3, dims))
    waves = amp[:, None] * np.sin(2 * np.pi * freq[:, None] * t[None, :, None, None] + phase[:, None])
    return waves.sum(axis=2).reshape(-1, dims)


def _tree(states: np.ndarray, queries: np.ndarray, k: int) -> np.ndarray:
    return cKDTree(states).query(states[queries], k=[k])[0][:, 0]


@pytest.mark.parametrize("dims", [2, 3, 7, 8, 9, 12, 16])
@pytest.mark.parametrize("k", [1, 2, 52])
def test_kth_distances_are_the_trees_along_paths(dims: int, k: int) -> None:
    states = _paths(dims, seed=dims)
    queries = np.arange(len(states))
    got = kth_distances(states, queries, k)
    np.testing.assert_array_equal(got, _tree(states, queries, k))


@pytest.mark.parametrize("dims", [3, 12])
def test_kth_distances_out_of_path_order_and_sampled(dims: int) -> None:
    states = _paths(dims, seed=10 + dims)
    rng = np.random.default_rng(dims)
    for queries in (rng.permutation(len(states)), np.sort(rng.choice(len(states), 300, replace=False))):
        np.testing.assert_array_equal(kth_distances(states, queries, 30), _tree(states, queries, 30))


def test_kth_distances_with_duplicates_ties_and_every_state() -> None:
    # a lattice: many states at exactly equal distances; each state three times
    grid = np.stack(np.meshgrid(np.arange(6.0), np.arange(6.0), np.arange(4.0)), axis=-1).reshape(-1, 3)
    states = np.repeat(grid, 3, axis=0)
    queries = np.arange(len(states))
    for k in (1, 3, 4, 20, len(states)):
        np.testing.assert_array_equal(kth_distances(states, queries, k), _tree(states, queries, k))


def test_kth_distances_rejects_k_out_of_range() -> None:
    states = _paths(3, seed=0, frames=50)
    with pytest.raises(ValueError, match="`k`"):
        kth_distances(states, np.arange(10), len(states) + 1)
    with pytest.raises(ValueError, match="`k`"):
        kth_distances(states, np.arange(10), 0)


@pytest.mark.parametrize("sample", [200, 10_000])
def test_global_radius_compiled_is_the_trees(sample: int) -> None:
    states = _paths(12, seed=3)
    tree = cKDTree(states)
    reference = global_radius(tree, states, 40, sample=sample, rng=5)
    assert global_radius(None, states, 40, sample=sample, rng=5, backend="numba") == reference
    assert global_radius(None, states, 40, sample=sample, rng=5) == reference  # tree built here
    with pytest.raises(ValueError, match="`backend`"):
        global_radius(tree, states, 40, backend="brute")


def test_global_radius_hands_large_databases_to_the_tree(monkeypatch: pytest.MonkeyPatch) -> None:
    import synthesis.lgb_radius

    states = _paths(9, seed=4)
    reference = global_radius(cKDTree(states), states, 40, sample=len(states))
    monkeypatch.setattr(synthesis.lgb_radius, "MAX_STATES", len(states) - 1)
    called = []
    monkeypatch.setattr(synthesis.lgb_radius, "kth_distances", lambda *args: called.append(args))
    assert global_radius(None, states, 40, sample=len(states), backend="numba") == reference
    assert not called  # the tree answered


@pytest.mark.parametrize("order", [1, 3])
def test_dynamic_fit_radius_is_the_same_with_either_backend(order: int) -> None:
    # closed paths, as resample builds them: the transitions revisit states (ties)
    sequences = [_paths(6, seed=s, n_sequences=1, frames=800) for s in range(3)]
    closed = close_trajectories(sequences, transition_frames=transition_frames(200.0))
    kwargs = {"order": order, "k_min": 5, "k_max": 100, "rate_columns": (5,)}
    compiled = lgb_dynamic_fit(closed.frames, list(closed.paths), **kwargs)
    reference = lgb_dynamic_fit(closed.frames, list(closed.paths), **kwargs, backend="numpy")
    assert compiled.radius == reference.radius
    expected = np.median(cKDTree(reference.states).query(reference.states, k=[52])[0])
    assert reference.radius == expected
    with pytest.raises(ValueError, match="`backend`"):
        lgb_dynamic_fit(closed.frames, list(closed.paths), **kwargs, backend="tree")
