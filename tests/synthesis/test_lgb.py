"""Tests for synthesis/lgb.py: the Local Grid Bootstrap (section 5.2.1)."""

from __future__ import annotations

import numpy as np
import pytest

from synthesis.lgb import lgb_fit, lgb_generate, lgb_resample


@pytest.fixture
def seed() -> int:
    return 20180501


def _circle(n_frames: int = 2000, turns: int = 10, noise: float = 0.0, seed: int = 0):
    t = np.linspace(0.0, 2 * np.pi * turns, n_frames)
    x = np.c_[np.cos(t), np.sin(t), 0.3 * np.cos(2 * t)]
    return x + noise * np.random.default_rng(seed).normal(size=x.shape)


def _triangle_wave(n_periods: int, period: int = 40) -> np.ndarray:
    up = np.arange(period // 2, dtype=np.float64)
    cycle = np.concatenate([up, period // 2 - up])  # 0 .. 20 .. 1
    return np.tile(cycle, n_periods)[:, None]


def test_fit_collects_each_observed_pair_once() -> None:
    frames = np.arange(5.0)[:, None]
    paths = [np.array([0, 1, 2, 3, 4]), np.array([2, 3, 4, 0])]
    model = lgb_fit(frames, paths, order=2, k_min=1, k_max=2)
    pairs = {(tuple(s), int(f)) for s, f in zip(model.state_frames, model.successor_frames,
                                                strict=True)}
    # newest first: state (X_i, X_{i-1}) -> X_{i+1}; (3,2)->4 appears in both paths
    assert pairs == {((1, 0), 2), ((2, 1), 3), ((3, 2), 4), ((4, 3), 0)}
    np.testing.assert_array_equal(model.states, frames[model.state_frames][..., 0])


def test_same_seed_same_output_and_other_seed_differs(seed: int) -> None:
    model = lgb_fit(_circle(noise=0.01), order=1)
    a = lgb_generate(model, 400, rng=seed)
    b = lgb_generate(model, 400, rng=np.random.default_rng(seed))
    c = lgb_generate(model, 400, rng=seed + 1)
    np.testing.assert_array_equal(a.frames, b.frames)
    np.testing.assert_array_equal(a.source, b.source)
    assert not np.array_equal(a.frames, c.frames)


@pytest.mark.parametrize("n_frames", [1, 3, 7, 5000])
def test_any_length_independent_of_the_input(n_frames: int, seed: int) -> None:
    data = _circle(300, turns=2, noise=0.01)
    out = lgb_resample(data, n_frames, order=3, rng=seed)
    assert out.frames.shape == (n_frames, 3)
    assert np.all(np.isfinite(out.frames))


def test_output_stays_on_the_observed_manifold(seed: int) -> None:
    data = _circle(noise=0.005)
    out = lgb_resample(data, 3000, order=1, rng=seed)
    radius = np.hypot(out.frames[:, 0], out.frames[:, 1])
    assert np.abs(radius - 1).max() < 0.05
    # and it goes round: every quarter of the circle is visited
    quadrant = (np.arctan2(out.frames[:, 1], out.frames[:, 0]) // (np.pi / 2)).astype(int)
    assert set(quadrant.tolist()) == {-2, -1, 0, 1}


def test_neighbourhood_holds_between_k_min_and_k_max(seed: int) -> None:
    model = lgb_fit(_circle(noise=0.01), order=1, k_min=50, k_max=100)
    out = lgb_generate(model, 2000, rng=seed)
    assert out.neighbours[:1].tolist() == [0]
    assert out.neighbours[1:].min() >= 50 and out.neighbours[1:].max() <= 100
    # the adaptive radius really varies the size (it is not a fixed k)
    assert len(np.unique(out.neighbours[1:])) > 10
    assert np.all(out.cell_sizes[1:] >= 1) and np.all(out.cell_sizes[1:] <= out.neighbours[1:])


def test_each_frame_is_the_barycentre_of_observed_successors(seed: int) -> None:
    data = _circle(noise=0.01)
    model = lgb_fit(data, order=1)
    out = lgb_generate(model, 300, rng=seed)
    successors = data[model.successor_frames]
    low, high = successors.min(axis=0), successors.max(axis=0)
    assert np.all(out.frames >= low - 1e-12) and np.all(out.frames <= high + 1e-12)
    # a cell is a third of the successors' spread: the drawn successor lies close by
    step = np.median(np.linalg.norm(np.diff(data, axis=0), axis=1))
    assert np.median(np.linalg.norm(out.frames - data[out.source], axis=1)) < 3 * step
    # averaging over cells of several successors creates frames never observed
    assert np.mean(out.cell_sizes[1:] > 1) > 0.5


def test_observed_columns_are_copied_from_the_drawn_successor(seed: int) -> None:
    data = _circle(noise=0.01)
    out = lgb_resample(data, 500, order=1, rng=seed, observed_columns=[2])
    np.testing.assert_array_equal(out.frames[:, 2], data[out.source, 2])
    assert not np.array_equal(out.frames[1:, :2], data[out.source[1:], :2])


def test_order_three_knows_the_direction_order_one_does_not(seed: int) -> None:
    # A triangle wave: the same position is passed going up and going down. A state of
    # order 3 carries the direction, so the chain only turns at the ends, as observed; a
    # state of order 1 does not, so the chain turns back at random.
    data = _triangle_wave(60)

    def turns(x: np.ndarray) -> float:
        step = np.sign(np.diff(x[:, 0]))
        step = step[step != 0]
        return float(np.mean(step[1:] != step[:-1]))

    order3 = lgb_resample(data, 2000, order=3, rng=seed).frames
    order1 = lgb_resample(data, 2000, order=1, rng=seed).frames
    # (order 3 turns a little early at the peaks, where averaging successors pulls inwards)
    assert turns(data) <= turns(order3) < 1.5 * turns(data)
    assert turns(order1) > 5 * turns(data)


def test_kdtree_and_brute_force_search_agree(seed: int) -> None:
    model = lgb_fit(_circle(noise=0.01), order=2)
    tree = lgb_generate(model, 500, rng=seed, neighbour_search="kdtree")
    brute = lgb_generate(model, 500, rng=seed, neighbour_search="brute")
    np.testing.assert_allclose(tree.frames, brute.frames, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(tree.source, brute.source)


def test_constant_data_and_tiny_data_are_handled(seed: int) -> None:
    # zero radius (all neighbours duplicate the state) and zero spread (one cell)
    constant = lgb_resample(np.ones((80, 2)), 50, rng=seed)
    np.testing.assert_array_equal(constant.frames, np.ones((50, 2)))
    # fewer observed states than k_min: the neighbourhood is capped at what there is
    tiny = lgb_resample(np.arange(12.0).reshape(6, 2), 40, rng=seed)
    assert tiny.neighbours[1:].max() == 5 and np.all(np.isfinite(tiny.frames))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"order": 0}, "`order`"),
        ({"k_min": 60, "k_max": 50}, "`k_max`"),
        ({"paths": [np.array([0, 100])]}, r"`paths\[0\]`"),
        ({"paths": [np.array([0])]}, "no path is longer"),
    ],
)
def test_fit_rejects_bad_parameters(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        lgb_fit(_circle(100), **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_frames": 0}, "`n_frames`"),
        ({"n_frames": 2.5}, "`n_frames`"),
        ({"rng": "seed"}, "`rng`"),
        ({"observed_columns": [3]}, "`observed_columns`"),
        ({"neighbour_search": "ball"}, "`neighbour_search`"),
        ({"start": -1}, "`start`"),
    ],
)
def test_generate_rejects_bad_parameters(kwargs: dict, match: str) -> None:
    model = lgb_fit(_circle(100))
    kwargs = {"n_frames": 10} | kwargs
    with pytest.raises(ValueError, match=match):
        lgb_generate(model, **kwargs)


def test_rejects_non_finite_frames() -> None:
    data = _circle(100)
    data[5, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        lgb_fit(data)
