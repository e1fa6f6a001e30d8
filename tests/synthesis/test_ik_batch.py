"""Tests for synthesis/ik/batch.py: IK of many clips over processes is the sequential IK."""

from __future__ import annotations

import numpy as np
import pytest

from synthesis.ik import reconstruct, reconstruct_many
from synthesis.skeleton import Motion

_TIMINGS = ("frames_per_second", "seconds")


def _without_timings(report: dict) -> dict:
    return {key: value for key, value in report.items() if key not in _TIMINGS}


def test_two_processes_give_the_sequential_result_in_order(bandai_motions) -> None:
    motions = [motion for _, motion in sorted(bandai_motions.items())][:3]
    motions = [Motion(m.skeleton, m.frame_time, m.values[:80]) for m in motions]  # short: quick
    expected = [reconstruct(motion) for motion in motions]
    got = list(reconstruct_many(motions, workers=2))
    assert len(got) == len(expected)
    for (motion, report), (motion_ref, report_ref) in zip(got, expected, strict=True):
        np.testing.assert_array_equal(motion.values, motion_ref.values)
        assert _without_timings(report) == _without_timings(report_ref)


def test_one_worker_runs_here_and_bad_workers_are_rejected(bandai_motion) -> None:
    ((motion, report),) = list(reconstruct_many([bandai_motion], workers=1))
    np.testing.assert_array_equal(motion.values, reconstruct(bandai_motion)[0].values)
    with pytest.raises(ValueError, match="`workers`"):
        list(reconstruct_many([bandai_motion], workers=0))
