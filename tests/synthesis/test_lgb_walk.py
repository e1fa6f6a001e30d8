"""Tests for synthesis/lgb_walk.py: the walk over the observed states (issue 11)."""

from __future__ import annotations

import numpy as np
import pytest

from synthesis.lgb_walk import join_weights, jump_table, lgb_walk_fit, lgb_walk_generate


def _recordings(seed: int = 0) -> tuple[np.ndarray, list[np.ndarray]]:
    """Three 'recordings' of a 2-D figure eight with noise, of 120, 300 and 600 frames,
    each starting and ending at a different phase."""
    rng = np.random.default_rng(seed)
    pieces, paths, start = [], [], 0
    for n, phase in ((120, 0.0), (300, 1.0), (600, 2.5)):
        t = phase + np.linspace(0, 0.05 * n, n)
        pieces.append(np.c_[np.sin(t), np.sin(2 * t), 0.01 * rng.standard_normal(n)])
        paths.append(np.arange(start, start + n))
        start += n
    return np.concatenate(pieces), paths


def _held_and_moving() -> tuple[np.ndarray, list[np.ndarray]]:
    """One recording: 400 frames held (a trembling pose) then 400 frames of a circle."""
    rng = np.random.default_rng(3)
    held = np.array([1.0, 0.0]) + 0.002 * rng.standard_normal((400, 2))
    t = np.linspace(0, 8 * np.pi, 400)
    moving = np.c_[np.cos(t), np.sin(t)]
    return np.concatenate([held, moving]), [np.arange(800)]


@pytest.mark.parametrize("order, rates", [(1, ()), (3, ()), (1, (2,))])
def test_compiled_walk_is_the_numpy_reference_bit_for_bit(order, rates) -> None:
    frames, paths = _recordings()
    model = lgb_walk_fit(frames, paths, order=order, rate_columns=rates)
    for seed in range(3):
        a = lgb_walk_generate(model, 3000, rng=seed, block=9, pull=0.05, join=20, backend="numpy")
        b = lgb_walk_generate(model, 3000, rng=seed, block=9, pull=0.05, join=20, backend="numba")
        assert np.array_equal(a.frames, b.frames)
        assert np.array_equal(a.source, b.source) and np.array_equal(a.previous, b.previous)
        assert (a.searches, a.fallbacks) == (b.searches, b.fallbacks)


def test_jumps_leave_every_observed_state_equally_likely() -> None:
    # Metropolis-Hastings: the jump kernel P (proposal x acceptance, the rest staying put)
    # has uniform stationary distribution, i.e. its columns sum to 1 as its rows do
    frames, paths = _held_and_moving()
    model = lgb_walk_fit(frames, paths)
    n = model.n_states
    neighbours, proposal, accept = jump_table(model)
    jump = np.zeros((n, n))
    rows = np.repeat(np.arange(n), model.k)
    np.add.at(jump, (rows, neighbours.ravel()), (proposal * accept).ravel())
    jump[np.arange(n), np.arange(n)] += 1.0 - jump.sum(axis=1)
    np.testing.assert_allclose(jump.sum(axis=0), 1.0, atol=1e-12)
    # and detailed balance holds pair by pair
    np.testing.assert_allclose(jump, jump.T, atol=1e-12)


def _stationary(model, correct: bool, block: int = 9) -> np.ndarray:
    """Stationary distribution of one block of the walk (a jump, then ``block`` steps
    along the path), one recording, by power iteration; without the Metropolis-Hastings
    correction (every proposal accepted) unless ``correct``."""
    n = model.n_states
    neighbours, proposal, accept = jump_table(model)
    if not correct:
        accept = np.ones_like(accept)
    jump = np.zeros((n, n))
    rows = np.repeat(np.arange(n), model.k)
    np.add.at(jump, (rows, neighbours.ravel()), (proposal * accept).ravel())
    jump[np.arange(n), np.arange(n)] += 1.0 - jump.sum(axis=1)
    step = np.zeros((n, n))
    step[np.arange(n), np.where(model.next_state < 0, 0, model.next_state)] = 1.0
    kernel = jump @ np.linalg.matrix_power(step, block)
    pi = np.full(n, 1.0 / n)
    for _ in range(3000):
        pi = pi @ kernel
    return pi


def test_the_walk_visits_held_and_moving_states_alike() -> None:
    # a held, trembling pose between two halves of a small circle: the walk's stationary
    # distribution is uniform over the states, so it spends on the held pose its share
    # of the frames. The kernel draw without the correction (every proposal accepted)
    # does not: here it dwells on the moving states, as issue 11 measured the dynamic
    # LGB dwelling where the states' neighbourhoods overlap most.
    rng = np.random.default_rng(3)
    t = np.linspace(0, 8 * np.pi, 400)
    moving = 0.005 * np.c_[np.cos(t), np.sin(t)]
    frames = np.concatenate([moving[:200], 0.002 * rng.standard_normal((400, 2)), moving[200:]])
    model = lgb_walk_fit(frames, [np.arange(800)])
    held = (model.state_frames[:, 0] >= 200) & (model.state_frames[:, 0] < 600)
    walked = _stationary(model, True)
    np.testing.assert_allclose(walked * model.n_states, 1.0, atol=1e-9)
    uncorrected = _stationary(model, False)
    assert abs(uncorrected[held].sum() - held.mean()) > 0.1, uncorrected[held].sum()


def test_each_recording_is_walked_in_proportion_to_its_length() -> None:
    frames, paths = _recordings()
    model = lgb_walk_fit(frames, paths)
    n_frames = 30_000
    result = lgb_walk_generate(model, n_frames, rng=2, block=9, pull=0.05, join=20)
    share = np.bincount(np.searchsorted([120, 420], result.source, "right"), minlength=3) / n_frames
    lengths = np.diff(model.path_starts)
    # within the longest recording's length (the walk may be inside one when it stops)
    np.testing.assert_allclose(share, lengths / lengths.sum(), atol=lengths.max() / n_frames + 0.01)


def test_joins_are_continuous_and_ramp_the_gap_away() -> None:
    frames, paths = _recordings()
    model = lgb_walk_fit(frames, paths)
    result = lgb_walk_generate(model, 5000, rng=4, block=10_000, pull=0.05, join=30)  # no jumps
    steps = np.linalg.norm(np.diff(result.frames[:, :2], axis=0), axis=1)
    observed = np.linalg.norm(np.diff(frames[:, :2], axis=0), axis=1)
    within = np.concatenate([observed[p[:-1]] for p in paths])
    # the recordings' ends are far apart (different phases), yet no output step exceeds
    # the capture's largest step plus the gap spread over the join
    gaps = np.linalg.norm(
        frames[[p[-1] for p in paths]][:, None, :2] - frames[[p[1] for p in paths]][None, :, :2], axis=2
    )
    assert steps.max() <= within.max() + 1.9 * gaps.max() / 30, (steps.max(), within.max())
    # and a recording's end continues exactly into the next one's steps once the ramp ends
    ends = np.flatnonzero(np.diff(result.source) != 1)
    assert len(ends) >= 5
    after = ends[1] + 1 + 30
    np.testing.assert_allclose(
        result.frames[after : after + 5, :2], frames[result.source[after : after + 5], :2]
    )


def test_join_weights_are_the_minimum_jerk_profile() -> None:
    w = join_weights(50)
    assert w[-1] == 0.0 and 0.99 < w[0] < 1.0
    assert np.all(np.diff(w) < 0)
    # the minimum-jerk profile is symmetric: s(k / n) + s(1 - k / n) = 1
    travelled = 1.0 - w
    np.testing.assert_allclose(travelled[:-1] + travelled[-2::-1], 1.0, atol=1e-12)
    # its speed peaks at 1.875 / n in the middle, and is 0 at both ends
    speed = np.diff(np.concatenate([[0.0], travelled]))
    assert abs(speed.max() * 50 - 1.875) < 0.01 and speed[0] < 0.01 and speed[-1] < 0.01


def test_rate_columns_are_the_observed_rates() -> None:
    frames, paths = _recordings()
    model = lgb_walk_fit(frames, paths, rate_columns=(2,))
    result = lgb_walk_generate(model, 2000, rng=5)
    np.testing.assert_array_equal(result.frames[1:, 2], frames[result.source[1:], 2])


def test_fit_and_generate_refuse_bad_input() -> None:
    frames, paths = _recordings()
    with pytest.raises(ValueError, match="finite"):
        lgb_walk_fit(np.full((10, 2), np.nan))
    with pytest.raises(ValueError, match="no path"):
        lgb_walk_fit(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="outside"):
        lgb_walk_fit(frames, [np.arange(5000)])
    with pytest.raises(ValueError, match="rate_columns"):
        lgb_walk_fit(frames, paths, rate_columns=(7,))
    model = lgb_walk_fit(frames, paths)
    with pytest.raises(ValueError, match="pull"):
        lgb_walk_generate(model, 10, pull=0.0)
    with pytest.raises(ValueError, match="backend"):
        lgb_walk_generate(model, 10, backend="gpu")
