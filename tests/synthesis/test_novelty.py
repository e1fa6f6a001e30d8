"""Tests for synthesis/novelty.py: does the re-sampled output keep the data's statistics
while being new?"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from synthesis.lgb import lgb_resample
from synthesis.novelty import (
    accelerations,
    default_tolerance,
    ks_statistics,
    longest_copied_run,
    nearest_observed_distances,
    novel_share,
    novelty_report,
    speeds,
    wasserstein_relative,
)


def _loops(n_frames: int = 1500, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 12 * np.pi, n_frames)
    base = np.c_[np.cos(t), np.sin(t), 0.3 * np.sin(3 * t)]
    return [base + 0.01 * rng.normal(size=base.shape), 1.2 * base[::-1]]


def test_ks_matches_scipy_and_is_zero_or_one_at_the_extremes() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(300, 2)), rng.normal(0.3, 1.0, size=(200, 2))
    expected = [stats.ks_2samp(a[:, d], b[:, d]).statistic for d in range(2)]
    np.testing.assert_allclose(ks_statistics(a, b), expected)
    assert ks_statistics(a, a).tolist() == [0.0, 0.0]
    assert ks_statistics(a, a + 100).tolist() == [1.0, 1.0]


def test_wasserstein_is_relative_to_the_observed_spread() -> None:
    x = np.random.default_rng(2).normal(0, 4.0, size=(1000, 1))
    assert wasserstein_relative(x, x + 2.0)[0] == pytest.approx(2.0 / x.std())
    assert wasserstein_relative(np.ones((5, 1)), np.ones((3, 1))).tolist() == [0.0]


def test_speed_and_acceleration_of_a_known_motion() -> None:
    t = np.arange(11) * 0.1  # seconds
    uniform = np.c_[3 * t, 4 * t]  # 5 units/s
    np.testing.assert_allclose(speeds(uniform, frame_time=0.1), 5.0)
    np.testing.assert_allclose(accelerations(uniform, frame_time=0.1), 0.0, atol=1e-9)
    falling = np.c_[0.5 * 9.81 * t**2]
    np.testing.assert_allclose(accelerations(falling, frame_time=0.1), 9.81)


def test_nearest_distance_and_novel_share() -> None:
    observed = np.array([[0.0, 0.0], [10.0, 0.0]])
    generated = np.array([[0.0, 0.05], [5.0, 0.0], [10.0, 3.0]])
    np.testing.assert_allclose(nearest_observed_distances(generated, observed), [0.05, 5.0, 3.0])
    assert novel_share(generated, observed, tolerance=0.1) == pytest.approx(2 / 3)


def test_longest_copied_run_follows_observed_successions_only() -> None:
    a, b = np.arange(0.0, 50.0)[:, None], np.arange(100.0, 150.0)[:, None]
    copy = a[10:30]
    assert longest_copied_run(copy, [a, b], tolerance=0.01) == 20
    # replaying the end of one sequence then the start of another is two runs, not one
    across = np.concatenate([a[-5:], b[:7]])
    assert longest_copied_run(across, [a, b], tolerance=0.01) == 7
    # the same frames in a shuffled order copy nothing longer than one frame
    shuffled = a[np.random.default_rng(0).permutation(50)]
    assert longest_copied_run(shuffled, [a], tolerance=0.01) <= 2
    # nothing within the tolerance: no run at all
    assert longest_copied_run(a + 0.5, [a], tolerance=0.1) == 0
    # a frame seen in two walks may continue either of them
    walks = [np.array([[0.0], [1.0], [2.0]]), np.array([[5.0], [1.0], [7.0], [8.0]])]
    assert longest_copied_run(np.array([[5.0], [1.0], [2.0]]), walks, tolerance=0.1) == 2
    assert longest_copied_run(np.array([[1.0], [7.0], [8.0]]), walks, tolerance=0.1) == 3


def test_default_tolerance_is_a_tenth_of_the_median_step() -> None:
    line = np.c_[np.arange(20.0) * 0.5, np.zeros(20)]
    assert default_tolerance([line, 2 * line[:5]]) == pytest.approx(0.05)


def test_replaying_the_data_is_faithful_but_not_new() -> None:
    inputs = _loops()
    replay = np.concatenate([inputs[0][200:900], inputs[1][:300]])
    report = novelty_report(inputs, replay, frame_time=0.01)
    assert max(report.ks) < 0.2 and report.speed_ks < 0.2
    assert report.novel_share < 0.01
    assert report.longest_copied_run == 700


def test_lgb_output_is_faithful_and_new() -> None:
    inputs = _loops()
    frames = np.concatenate(inputs)
    paths = [np.arange(1500), np.arange(1500, 3000)]
    out = lgb_resample(frames, 3000, paths=paths, order=1, rng=7).frames
    report = novelty_report(inputs, out, frame_time=0.01)
    assert max(report.ks) < 0.15 and max(report.wasserstein) < 0.25
    assert report.novel_share > 0.5
    assert report.longest_copied_seconds < 0.2
    as_dict = report.as_dict()
    assert set(as_dict) >= {"ks", "novel_share", "longest_copied_run", "speed_ks"}


def test_noise_is_new_but_unfaithful() -> None:
    inputs = _loops()
    noise = np.random.default_rng(3).normal(0, 1, size=(2000, 3))
    report = novelty_report(inputs, noise, frame_time=0.01)
    assert report.novel_share > 0.99 and report.longest_copied_run == 0
    assert report.speed_ks > 0.9  # jumping about is nothing like the data's speeds


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: ks_statistics(np.zeros((4, 2)), np.zeros((4, 3))), "same D"),
        (lambda: speeds(np.zeros((1, 2)), frame_time=0.1), "at least 2 frames"),
        (lambda: speeds(np.zeros((4, 2)), frame_time=0.0), "`frame_time`"),
        (lambda: novel_share(np.zeros((4, 2)), np.zeros((4, 2)), tolerance=-1), "`tolerance`"),
        (lambda: longest_copied_run(np.zeros((4, 2)), [], tolerance=1.0), "at least one"),
        (lambda: novelty_report([], np.zeros((4, 2)), frame_time=0.1), "at least one"),
    ],
)
def test_rejects_bad_input(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


# --- on the real Bandai data: one emotion = the four actions of one style -----------------

STYLES = ("angry", "happy", "normal", "sad", "tired")


@pytest.fixture(scope="module")
def bandai_lgb(bandai_dir):
    """Per style: the input trajectories, 6,000 LGB frames (seeded), their report."""
    from synthesis.bvh import read_bvh
    from synthesis.resample import emotion_trajectories, resample_trajectories

    out = {}
    for style in STYLES:
        files = sorted(bandai_dir.glob(f"dataset-1_*_{style}_001.bvh"))
        inputs = emotion_trajectories([read_bvh(p) for p in files])
        resampled = resample_trajectories(inputs, 6000, rng=11)
        out[style] = (inputs, resampled, resampled.report(inputs))
    return out


@pytest.mark.parametrize("style", STYLES)
def test_lgb_output_is_new_on_real_data(bandai_lgb, style: str) -> None:
    for name, report in bandai_lgb[style][2].items():
        # a third or more of the frames lie off every observed (or transition) frame by
        # more than a tenth of a typical frame-to-frame step ...
        assert report["novel_share"] > 0.3, name
        # ... and nothing replays the data for more than 1.5 s (45 frames; the issue's
        # limit is 3 s). The walk (resample's default) follows recorded steps between
        # jumps, so its copied runs are longer than the dynamic LGB's (up to 10 frames):
        # 0.3-1.3 s at 30,000 frames (bench/bench_lgb_dynamics.py)
        assert report["longest_copied_run"] <= 45, (name, report["longest_copied_run"])


def test_lgb_output_keeps_the_statistics_of_its_emotion(bandai_lgb) -> None:
    from synthesis.resample import PROCESSES, trajectory_features

    features = {
        style: np.concatenate([trajectory_features(t) for t in bandai_lgb[style][0]]) for style in STYLES
    }

    def position_ks(style: str, of: str) -> float:
        """Mean per-dimension KS of style's output against of's input, summed over
        the four processes."""
        results = bandai_lgb[style][1].results
        return sum(
            float(np.mean(ks_statistics(features[of][:, p.columns], results[p.name].frames)))
            for p in PROCESSES
        )

    for style in STYLES:
        own = position_ks(style, style)
        others = {other: position_ks(style, other) for other in STYLES if other != style}
        # the output's postures are distributed like its own emotion's, more than like
        # any other emotion's (the emotion survives the resampling)
        assert own < min(others.values()), (style, own, others)
        assert own / 4 < 0.6
        # Absolute distances stay bounded, though far from zero: an emotion here is 20 s of
        # four unlike actions, and the chain dwells on some of them longer than the data
        # does within 6,000 frames (figures in the lead's note).
        for name, report in bandai_lgb[style][2].items():
            assert report["speed_ks"] < 0.65, (style, name)
            assert max(report["wasserstein"]) < 2.0, (style, name)


def test_lowpass_brings_the_acceleration_closer_to_the_data(bandai_lgb) -> None:
    from synthesis.resample import resample_trajectories

    inputs, _, dynamic = bandai_lgb["happy"]
    before = resample_trajectories(inputs, 6000, rng=11, method="paper").report(inputs)
    after = resample_trajectories(inputs, 6000, rng=11, lowpass_hz=6.0, method="paper").report(inputs)
    for name in before:
        # the paper's LGB jumps from cell to cell at every frame, which is jitter:
        # filtering it out brings the acceleration distribution nearer the actor's, and
        # keeps the output new ...
        assert after[name]["acceleration_ks"] < before[name]["acceleration_ks"], name
        assert after[name]["acceleration_ks"] < 0.6, name
        assert after[name]["novel_share"] >= before[name]["novel_share"] - 0.05, name
        # ... while the dynamic LGB (the default) has no such jitter to begin with
        assert dynamic[name]["acceleration_ks"] < before[name]["acceleration_ks"], name
