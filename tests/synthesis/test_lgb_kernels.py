"""Tests for synthesis/lgb_kernels.py: the compiled LGB loop is the numpy one, bit for bit.

The compiled loop must give exactly the numpy ``"cached"`` (= ``"brute"``) output for the
same seed: frames, drawn sources, neighbourhood sizes and cell sizes, compared with
``assert_array_equal`` (no tolerance), on real capture, on closed trajectories full of
duplicate states, on noise that defeats the candidate lists, and on integer data where
distances tie everywhere.
"""

from __future__ import annotations

import numpy as np
import pytest

from synthesis.lgb import lgb_fit, lgb_generate, lgb_resample
from synthesis.transitions import close_trajectories, transition_frames


@pytest.fixture
def seed() -> int:
    return 20180501


def _assert_same(a, b) -> None:
    np.testing.assert_array_equal(a.frames, b.frames)
    np.testing.assert_array_equal(a.source, b.source)
    np.testing.assert_array_equal(a.neighbours, b.neighbours)
    np.testing.assert_array_equal(a.cell_sizes, b.cell_sizes)


def _both(model, n_frames, seed, **kwargs):
    compiled = lgb_generate(model, n_frames, rng=seed, backend="numba", **kwargs)
    reference = lgb_generate(model, n_frames, rng=seed, backend="numpy", **kwargs)
    return compiled, reference


def test_compiled_equals_numpy_on_each_process_of_real_capture(bandai_motions, seed):
    from synthesis.resample import PROCESSES, close_emotion, emotion_trajectories

    motions = [m for name, m in sorted(bandai_motions.items()) if "_happy_" in name]
    closed = close_emotion(emotion_trajectories(motions))
    for process in PROCESSES:
        model = lgb_fit(closed.frames[:, process.columns], closed.paths, order=process.order)
        compiled, reference = _both(model, 3000, seed, observed_columns=process.observed_columns)
        _assert_same(compiled, reference)


@pytest.mark.parametrize(("dims", "order", "observed"), [(3, 3, ()), (6, 1, ()), (9, 1, (6, 7, 8))])
def test_compiled_equals_numpy_on_closed_200_fps_trajectories(dims, order, observed, seed):
    rng = np.random.default_rng(dims)
    t = np.arange(800) / 200.0
    sequences = []
    for _ in range(3):
        freq, phase = rng.uniform(0.3, 2.0, (3, dims)), rng.uniform(0, 2 * np.pi, (3, dims))
        sequences.append(10 * np.sin(2 * np.pi * freq * t[:, None, None] + phase).sum(1))
    closed = close_trajectories(sequences, transition_frames=transition_frames(200.0))
    model = lgb_fit(closed.frames, list(closed.paths), order=order)
    assert len(np.unique(model.states, axis=0)) < model.n_states  # duplicate states: ties
    compiled, reference = _both(model, 4000, seed, observed_columns=observed)
    _assert_same(compiled, reference)
    assert compiled.fallbacks < 0.5 * compiled.searches


@pytest.mark.parametrize(("dims", "order"), [(1, 1), (3, 1), (6, 1), (3, 2), (5, 3)])
def test_compiled_equals_numpy_where_the_lists_cannot_certify(dims, order, seed):
    # Gaussian noise: the candidate lists certify few searches, which scan every state
    frames = np.random.default_rng(dims + order).normal(size=(1200, dims))
    model = lgb_fit(frames, order=order, k_min=20, k_max=40, n_candidates=0)
    compiled, reference = _both(model, 1500, seed)
    _assert_same(compiled, reference)
    if order == 1 and dims >= 6:
        assert compiled.fallbacks > 0.05 * compiled.searches  # the full scan ran
    _assert_same(compiled, lgb_generate(model, 1500, rng=seed, neighbour_search="brute", backend="numpy"))


def test_compiled_orders_exact_ties_by_row(seed):
    # integer positions: distinct states at exactly equal distances everywhere
    frames = np.random.default_rng(1).integers(0, 6, size=(400, 2)).astype(float)
    model = lgb_fit(frames, k_min=8, k_max=15, n_candidates=0)
    compiled, reference = _both(model, 1000, seed)
    _assert_same(compiled, reference)


def test_compiled_handles_constant_tiny_and_short_outputs(seed):
    for backend in ("numba", "numpy"):
        constant = lgb_resample(np.ones((80, 2)), 50, rng=seed, backend=backend)
        np.testing.assert_array_equal(constant.frames, np.ones((50, 2)))
    tiny = [lgb_resample(np.arange(12.0).reshape(6, 2), 40, rng=seed, backend=b) for b in ("numba", "numpy")]
    _assert_same(*tiny)
    model = lgb_fit(np.random.default_rng(0).normal(size=(300, 3)), order=3)
    for n_frames in (1, 3, 4):
        _assert_same(*_both(model, n_frames, seed))


def test_unknown_backend_is_rejected():
    model = lgb_fit(np.random.default_rng(0).normal(size=(100, 2)))
    with pytest.raises(ValueError, match="`backend`"):
        lgb_generate(model, 10, rng=0, backend="cuda")


@pytest.mark.parametrize(("dims", "order"), [(3, 3), (9, 1)])
def test_compiled_through_the_grid_equals_numpy(dims, order, seed, monkeypatch):
    # small models scan every state; force the grid of large ones on closed trajectories
    import synthesis.lgb

    monkeypatch.setattr(synthesis.lgb, "GRID_MIN_STATES", 0)
    rng = np.random.default_rng(dims)
    t = np.arange(800) / 200.0
    sequences = []
    for _ in range(3):
        freq, phase = rng.uniform(0.3, 2.0, (3, dims)), rng.uniform(0, 2 * np.pi, (3, dims))
        sequences.append(10 * np.sin(2 * np.pi * freq * t[:, None, None] + phase).sum(1))
    closed = close_trajectories(sequences, transition_frames=transition_frames(200.0))
    model = lgb_fit(closed.frames, list(closed.paths), order=order, n_candidates=0)
    compiled, reference = _both(model, 3000, seed)
    _assert_same(compiled, reference)
    noise = lgb_fit(rng.normal(size=(1500, dims)), order=order, k_min=20, k_max=40, n_candidates=0)
    _assert_same(*_both(noise, 1500, seed))
