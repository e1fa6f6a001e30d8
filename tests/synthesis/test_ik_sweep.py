"""Tests for synthesis/ik/sweep.py: the repair pass stops where the warm start cannot help."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.ndimage import median_filter

from synthesis.ik import sweep
from synthesis.mapping import detect_chain_map
from synthesis.resample import solve_ik_like
from synthesis.trajectories import extract_trajectories


def _count_solves(monkeypatch) -> list[int]:
    calls = [0]
    solve_frames = sweep._solve_frames

    def counted(*args, **kwargs):
        calls[0] += 1
        return solve_frames(*args, **kwargs)

    monkeypatch.setattr(sweep, "_solve_frames", counted)
    return calls


def test_unreachable_targets_cost_a_few_batched_solves_not_one_per_frame(bandai_motion, monkeypatch) -> None:
    chain_map = detect_chain_map(bandai_motion.skeleton)
    own = extract_trajectories(bandai_motion, chain_map)
    targets = dict(own.targets)
    # the right hand two metres out: no posture reaches it, so every frame misses
    targets["hand_r"] = targets["hand_r"] + np.array([200.0, 0.0, 0.0])
    unreachable = dataclasses.replace(own, targets=targets)
    calls = _count_solves(monkeypatch)
    solved = solve_ik_like(own, bandai_motion, chain_map)
    capture_solves = calls[0]
    calls[0] = 0
    missed = solve_ik_like(unreachable, bandai_motion, chain_map)
    assert bandai_motion.n_frames > 100
    assert calls[0] <= capture_solves + 3  # the repair tried the first frame of the run and stopped
    # the other chains still reach their targets as on the capture
    for name in ("head", "hand_l", "foot_l", "foot_r"):
        assert np.mean(missed.errors[name]) < np.mean(solved.errors[name]) + 0.05
    assert np.mean(missed.errors["hand_r"]) > 50.0


@pytest.mark.parametrize(("size", "extra"), [(1, 40), (3, 40), (5, 40), (35, 40), (5, 0), (35, 1)])
def test_median_in_time_is_scipys_median_filter_bit_for_bit(size, extra):
    rng = np.random.default_rng(3)
    theta = rng.normal(size=(size + extra, 2, 7))
    theta[1:4] = theta[1]  # ties
    fast = sweep._median_in_time(theta, size)
    np.testing.assert_array_equal(fast, sweep._median_in_time_reference(theta, size))
    np.testing.assert_array_equal(fast, median_filter(theta, size=(size, 1, 1), mode="nearest"))


@pytest.mark.parametrize(
    ("size", "extra"), [(1, 40), (3, 40), (5, 40), (35, 40), (5, 0), (35, 1), (35, 1200)]
)
def test_compiled_running_median_is_the_numpy_one(size, extra):
    """The sliding sorted window returns the numpy partition's values, ties, a column
    constant over the window and a monotonic one included."""
    from synthesis.ik.median_kernel import median_in_time_compiled

    rng = np.random.default_rng(4)
    theta = rng.normal(size=(size + extra, 3, 5))
    theta[1:4] = theta[1]  # ties
    theta[:, 0, 0] = 0.25  # constant
    theta[:, 1, 1] = np.arange(len(theta))  # monotonic: every new value enters at an end
    theta[:, 2, 2] = np.round(theta[:, 2, 2])  # few distinct values
    np.testing.assert_array_equal(median_in_time_compiled(theta, size), sweep._median_in_time(theta, size))
    with pytest.raises(ValueError, match="odd"):
        median_in_time_compiled(theta, 4)
