"""Tests for synthesis/lgb_index.py: the fit's distinct pairs, sampled radius and grid.

The sampled radius is checked against the full computation (every state's neighbour
distance) on a database of the demo actor, within the distribution-free bound of the
module docstring.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from synthesis.lgb import lgb_fit
from synthesis.lgb_index import global_radius, radius_quantile_bound, state_grid, unique_rows


@pytest.fixture(scope="module")
def demo_states() -> list[np.ndarray]:
    """Arm and lower-body states of about 20,000 frames of the demo actor at 200 fps."""
    from synthesis.demo_actor import generate_clip
    from synthesis.resample import PROCESSES, emotion_trajectories, trajectory_features

    motions = [
        generate_clip(action, "neutral", repetition=r, rng=r)
        for r in range(5)
        for action in ("walk", "wave", "bow", "pick")
    ]
    frames = np.concatenate([trajectory_features(t) for t in emotion_trajectories(motions)])
    return [frames[:, p.columns] for p in PROCESSES if p.name in ("arm_r", "lower_body")]


@pytest.mark.parametrize("columns", [1, 2, 4])
def test_unique_rows_is_numpys_unique_along_rows(columns: int) -> None:
    rows = np.random.default_rng(columns).integers(-3, 4, size=(5000, columns))
    keys, inverse = unique_rows(rows)
    expected, expected_inverse = np.unique(rows, axis=0, return_inverse=True)
    np.testing.assert_array_equal(keys, expected)
    np.testing.assert_array_equal(inverse, expected_inverse.reshape(-1))
    np.testing.assert_array_equal(keys[inverse], rows)


def test_unique_rows_rejects_floats() -> None:
    with pytest.raises(ValueError, match="`rows`"):
        unique_rows(np.zeros((3, 2)))


def test_radius_of_a_small_model_is_the_full_median(demo_states: list[np.ndarray]) -> None:
    model = lgb_fit(demo_states[0][:1400], n_candidates=0)
    full = np.median(cKDTree(model.states).query(model.states, k=[75])[0])
    assert model.radius == full  # S below the sample: every state, to the bit
    assert global_radius(model.tree, model.states, 75) == full


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sampled_radius_lies_within_the_stated_quantiles(demo_states: list[np.ndarray], seed: int) -> None:
    sample = 2000
    bound = radius_quantile_bound(sample)
    for states in demo_states:
        assert len(states) > 5 * sample
        tree = cKDTree(states)
        everyone = tree.query(states, k=[75])[0][:, 0]
        radius = global_radius(tree, states, 75, sample=sample, rng=seed)
        low, high = np.quantile(everyone, [0.5 - bound, 0.5 + bound])
        assert low <= radius <= high
        # what the quantile bound means in distance, on this data: within a few percent
        assert abs(radius / np.median(everyone) - 1) < 0.05


def test_sampled_radius_is_reproducible_and_seeded(demo_states: list[np.ndarray]) -> None:
    states = demo_states[1]
    tree = cKDTree(states)
    a = global_radius(tree, states, 75, sample=500, rng=3)
    assert a == global_radius(tree, states, 75, sample=500, rng=np.random.default_rng(3))
    assert a != global_radius(tree, states, 75, sample=500, rng=4)
    with pytest.raises(ValueError, match="`sample`"):
        global_radius(tree, states, 75, sample=0)


def test_quantile_bound_is_hoeffdings() -> None:
    e = radius_quantile_bound(50_000)
    assert 2 * np.exp(-2 * 50_000 * e**2) == pytest.approx(1e-4)
    assert 0.0098 < e < 0.0100


@pytest.mark.parametrize("dims", [1, 2, 6])
def test_grid_holds_every_state_once_in_its_cell(dims: int) -> None:
    states = np.random.default_rng(dims).normal(size=(3000, dims)) * np.arange(1, dims + 1)
    grid = state_grid(states, 0.3)
    assert grid["axes"].shape == (dims, 3)
    np.testing.assert_allclose(
        grid["axes"].T @ grid["axes"], np.diag([1.0] * min(dims, 3) + [0.0] * (3 - min(dims, 3))), atol=1e-12
    )
    np.testing.assert_array_equal(np.sort(grid["rows"]), np.arange(3000))
    cells = np.floor((grid["projected"] - grid["origin"]) / grid["side"][0]).astype(int)
    cells = np.minimum(cells, grid["shape"] - 1)
    flat = np.ravel_multi_index(cells.T, grid["shape"])
    for cell in np.unique(flat)[:50]:
        held = grid["rows"][grid["start"][cell] : grid["start"][cell + 1]]
        np.testing.assert_array_equal(np.sort(held), np.flatnonzero(flat == cell))
