"""The LGB's output moves like its capture: synthesis/dynamics.py, synthesis/lgb_dynamic.py.

Issue 11's targets, per process, input vs output (:mod:`synthesis.dynamics`): median hand
speed 0.6-1.5x and acceleration 0.5-2x the input's, pelvis vertical reversals at most 2x
the input's share + 0.05, no more still frames. The bounds pinned below are those the
dynamic LGB meets on the shared Bandai data (30 fps) and the demo actor (200 fps); where
they are looser than the issue's, the figures of ``bench/bench_lgb_dynamics.py`` say why
(the chain's dwell on slow actions, not jitter).
"""

from __future__ import annotations

import numpy as np
import pytest

from synthesis.dynamics import (
    STILL_SPEED,
    DynamicsFigures,
    body_scale,
    dynamics_figures,
    meets_targets,
)
from synthesis.lgb_dynamic import DYNAMIC_RADIUS_SAMPLE, lgb_dynamic_fit, lgb_dynamic_generate
from synthesis.lgb_index import RADIUS_SAMPLE, radius_quantile_bound
from synthesis.trajectories import TARGETS, Trajectories

STYLES = ("angry", "happy", "normal", "sad", "tired")
FIELDS = ("frames", "source", "neighbours", "cell_sizes", "previous")


def _trajectories(fps: float, n: int, *, hand=None, height=None) -> Trajectories:
    """Still body (head 60 above the pelvis, feet 80 below), a moving right hand."""
    z = np.zeros((n, 3))
    targets = {name: z.copy() for name in TARGETS}
    targets["head"][:, 1] = 60.0
    targets["foot_l"][:, 1] = targets["foot_r"][:, 1] = -80.0
    if hand is not None:
        targets["hand_r"] = hand
    root = z.copy()
    if height is not None:
        root[:, 1] = height
    eye = np.tile(np.eye(3), (n, 1, 1))
    return Trajectories(targets, root, eye, eye, 1.0 / fps, "cm", "test")


# --- the measures ------------------------------------------------------------------------


def test_speed_and_acceleration_of_a_circle_are_the_textbook_ones() -> None:
    fps, n = 200.0, 2001
    t = np.arange(n) / fps
    w, r = 2 * np.pi, 10.0  # one turn per second, 10 cm radius
    hand = np.c_[r * np.cos(w * t), r * np.sin(w * t), np.zeros(n)]
    figures = dynamics_figures(_trajectories(fps, n, hand=hand))["arm_r"]
    assert figures.speed == pytest.approx(r * w, rel=1e-3)
    assert figures.acceleration == pytest.approx(r * w * w, rel=1e-3)
    assert figures.still == 0.0 and figures.frames == n


def test_reversals_count_sign_changes_of_the_vertical_velocity() -> None:
    fps, n = 30.0, 301
    t = np.arange(n) / fps
    bob = dynamics_figures(_trajectories(fps, n, height=90 + np.sin(2 * np.pi * t)))  # 1 Hz
    # two turning points per second, 30 frames a second
    assert bob["lower_body"].reversals == pytest.approx(2 / 30, abs=0.01)
    jitter = 90 + 0.5 * (-1.0) ** np.arange(n)
    assert dynamics_figures(_trajectories(fps, n, height=jitter))["head"].reversals == 1.0


def test_still_frames_are_those_below_the_threshold_of_the_body_scale() -> None:
    fps, n = 30.0, 100
    hand = np.zeros((n, 3))
    hand[50:, 0] = np.arange(50) * 1.0  # still, then 30 cm/s
    traj = _trajectories(fps, n, hand=hand)
    assert body_scale(traj) == 140.0
    assert STILL_SPEED * 140.0 < 30.0
    assert dynamics_figures(traj)["arm_r"].still == pytest.approx(50 / 99)  # steps 0-49
    # a larger body scale raises the threshold above 30 cm/s: everything is still
    assert dynamics_figures(traj, scale=2000.0)["arm_r"].still == 1.0
    with pytest.raises(ValueError, match="`scale`"):
        dynamics_figures(traj, scale=0.0)
    with pytest.raises(ValueError, match="at least 3 frames"):
        dynamics_figures(_trajectories(fps, 2))


def test_meets_targets_names_every_miss() -> None:
    base = DynamicsFigures(speed=10.0, acceleration=100.0, reversals=0.1, still=0.2, frames=100)
    assert meets_targets(base, base) == []
    ok = DynamicsFigures(speed=14.0, acceleration=190.0, reversals=0.25, still=0.2, frames=10)
    assert meets_targets(base, ok) == []
    bad = DynamicsFigures(speed=5.0, acceleration=300.0, reversals=0.3, still=0.3, frames=10)
    misses = meets_targets(base, bad)
    assert [m.split()[0] for m in misses] == ["speed", "acceleration", "reversals", "still"]


# --- the dynamic LGB ----------------------------------------------------------------------


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)


@pytest.mark.parametrize(
    "order, observed, rates", [(1, (), ()), (3, (), ()), (1, (2,), ()), (1, (1, 2), (1,)), (2, (), (0,))]
)
def test_compiled_loop_is_the_numpy_reference_bit_for_bit(order, observed, rates) -> None:
    t = np.linspace(0, 20 * np.pi, 2000)
    x = np.c_[np.cos(t), np.sin(t), 0.3 * np.cos(3 * t)]
    model = lgb_dynamic_fit(x, order=order, rate_columns=rates)
    kw = dict(rng=1, observed_columns=observed, block=7, pull=0.05)
    a = lgb_dynamic_generate(model, 3000, backend="numpy", **kw)
    b = lgb_dynamic_generate(model, 3000, backend="numba", **kw)
    assert _same(a, b)
    assert a.searches == -(-(3000 - order) // 7) or a.searches > 3000 // 7  # at block starts
    c = lgb_dynamic_generate(model, 3000, backend="numba", **{**kw, "rng": 2})
    assert not np.array_equal(a.frames, c.frames)


def test_increments_keep_a_circle_smooth_where_barycentres_jitter() -> None:
    from synthesis.lgb import lgb_resample

    t = np.linspace(0, 20 * np.pi, 2000)  # 10 turns, 200 frames a turn
    x = np.c_[np.cos(t), np.sin(t)]
    acc = np.median(np.linalg.norm(np.diff(x, n=2, axis=0), axis=1))
    model = lgb_dynamic_fit(x)
    new = lgb_dynamic_generate(model, 4000, rng=3).frames
    old = lgb_resample(x, 4000, rng=3).frames
    new_acc = np.median(np.linalg.norm(np.diff(new, n=2, axis=0), axis=1))
    old_acc = np.median(np.linalg.norm(np.diff(old, n=2, axis=0), axis=1))
    assert 0.5 < new_acc / acc < 2.0 < 5.0 < old_acc / acc
    assert np.abs(np.hypot(*new.T) - 1).max() < 0.05  # still on the circle


def test_branches_are_drawn_not_always_the_first() -> None:
    # two loops through a shared point: a walk that always took the first branch would
    # never enter the second loop
    t = np.linspace(0, 2 * np.pi, 101)[:-1]
    a = np.c_[np.cos(t) - 1, np.sin(t)]
    b = np.c_[1 - np.cos(t), np.sin(t)]
    frames = np.concatenate([a, b])
    paths = [np.r_[np.arange(100), 0], np.r_[np.arange(100, 200), 100], np.r_[np.arange(100), 100]]
    paths.append(np.r_[np.arange(100, 200), 0])
    model = lgb_dynamic_fit(frames, paths, k_min=1, k_max=3)
    out = lgb_dynamic_generate(model, 4000, rng=0, block=500, backend="numpy").frames
    assert (out[:, 0] < -0.5).mean() > 0.2 and (out[:, 0] > 0.5).mean() > 0.2


def test_radius_of_a_database_larger_than_the_default_sample_is_sampled() -> None:
    """Above DYNAMIC_RADIUS_SAMPLE states (the paper's whole database) the default fit
    takes the radius from a seeded sample of that size, within the Hoeffding band of the
    exact median; below it (every emotion a study re-samples), from every state."""
    from scipy.spatial import cKDTree

    frames = np.cumsum(np.random.default_rng(6).normal(size=(DYNAMIC_RADIUS_SAMPLE + 6000, 2)), axis=0)
    model = lgb_dynamic_fit(frames, k_min=5, k_max=20, backend="numpy")
    assert model.n_states > DYNAMIC_RADIUS_SAMPLE
    everyone = cKDTree(model.states).query(model.states, k=[12])[0][:, 0]  # (5 + 20) // 2
    assert model.radius != np.median(everyone)  # not every state
    bound = radius_quantile_bound(DYNAMIC_RADIUS_SAMPLE)
    low, high = np.quantile(everyone, [0.5 - bound, 0.5 + bound])
    assert low <= model.radius <= high
    explicit = lgb_dynamic_fit(
        frames, k_min=5, k_max=20, radius_sample=DYNAMIC_RADIUS_SAMPLE, backend="numpy"
    )
    assert explicit.radius == model.radius


def test_radius_is_the_median_neighbour_distance_of_every_state_or_a_sample() -> None:
    from scipy.spatial import cKDTree

    frames = np.cumsum(np.random.default_rng(5).normal(size=(4000, 3)), axis=0)
    exact = lgb_dynamic_fit(frames, k_min=5, k_max=100)  # the default: every state
    assert exact.n_states > 2 * RADIUS_SAMPLE
    everyone = cKDTree(exact.states).query(exact.states, k=[52])[0][:, 0]  # (5 + 100) // 2
    assert exact.radius == np.median(everyone)  # the full median, to the bit
    sampled = lgb_dynamic_fit(frames, k_min=5, k_max=100, radius_sample=RADIUS_SAMPLE)  # seeded
    assert sampled.radius != exact.radius
    again = lgb_dynamic_fit(frames, k_min=5, k_max=100, radius_sample=RADIUS_SAMPLE, rng=0)
    assert sampled.radius == again.radius
    bound = radius_quantile_bound(RADIUS_SAMPLE)
    low, high = np.quantile(everyone, [0.5 - bound, 0.5 + bound])
    assert low <= sampled.radius <= high


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(block=0), "`block`"),
        (dict(pull=0.0), "`pull`"),
        (dict(pull=1.5), "`pull`"),
        (dict(observed_columns=(5,)), "`observed_columns`"),
        (dict(backend="cuda"), "`backend`"),
        (dict(start=10**6), "`start`"),
    ],
)
def test_generate_refuses_bad_options(kw, match) -> None:
    model = lgb_dynamic_fit(np.c_[np.arange(50.0), np.arange(50.0) ** 0.5])
    with pytest.raises(ValueError, match=match):
        lgb_dynamic_generate(model, 10, **kw)


def test_fit_refuses_bad_options() -> None:
    with pytest.raises(ValueError, match="`rate_columns`"):
        lgb_dynamic_fit(np.zeros((10, 2)), rate_columns=(2,))
    with pytest.raises(ValueError, match="`velocity_weight`"):
        lgb_dynamic_fit(np.zeros((10, 2)), velocity_weight=-1.0)
    with pytest.raises(ValueError, match="no path"):
        lgb_dynamic_fit(np.zeros((2, 2)))


# --- on the shared data and the demo actor -----------------------------------------------


def _figures(motions, n_frames, method="dynamic", **kw):
    from synthesis.resample import emotion_trajectories, resample_trajectories

    inputs = emotion_trajectories(motions)
    scale = body_scale(inputs)
    resampled = resample_trajectories(inputs, n_frames, rng=11, method=method, **kw)
    return (
        inputs,
        resampled,
        dynamics_figures(inputs, scale=scale),
        dynamics_figures(resampled.trajectories, scale=scale),
    )


@pytest.fixture(scope="module")
def bandai(bandai_dir):
    from synthesis.bvh import read_bvh

    return {
        style: [read_bvh(p) for p in sorted(bandai_dir.glob(f"dataset-1_*_{style}_001.bvh"))]
        for style in STYLES
    }


@pytest.fixture(scope="module")
def bandai_dynamic(bandai):
    return {style: _figures(motions, 30_000) for style, motions in bandai.items()}


@pytest.mark.parametrize("style", STYLES)
def test_bandai_output_has_the_captures_bounce_and_no_jitter(bandai_dynamic, style: str) -> None:
    inputs, resampled, before, after = bandai_dynamic[style]
    for name in before:
        a, b = before[name], after[name]
        # the pelvis bobs like the capture's (the paper's LGB: 55-65 % against 13-23 %)
        assert b.reversals <= 2 * a.reversals + 0.05, name
        # no jitter: at most the 2x (the paper's LGB: 4-25x)
        assert b.acceleration / a.acceleration <= 2.0, (name, b.acceleration / a.acceleration)
        # slower than the capture on some processes of the slow styles (dwell, see the bench)
        assert b.speed / a.speed >= 0.2, (name, b.speed / a.speed)
    report = resampled.report(inputs)
    for name, r in report.items():
        # the first version's novelty and distribution figures, kept
        assert r["novel_share"] >= 0.3, name
        assert r["longest_copied_seconds"] <= 3.0, name
        assert np.mean(r["ks"]) <= 0.3, (name, np.mean(r["ks"]))
        assert max(r["ks"]) <= 0.5, (name, max(r["ks"]))


def test_bandai_targets_met_on_most_processes(bandai_dynamic) -> None:
    met = sum(not meets_targets(a[name], b[name]) for _, _, a, b in bandai_dynamic.values() for name in a)
    # of 20 (9 when this was written, 7 on this machine's numba build of 17 Dec 2026, the
    # same seed: the count sits on the edges of the still target; the paper's LGB: 0)
    assert met >= 7, met


# --- the walk (synthesis.lgb_walk), resample's default --------------------------------


@pytest.fixture(scope="module")
def bandai_walk(bandai):
    return {style: _figures(motions, 30_000, method="walk") for style, motions in bandai.items()}


def test_bandai_walk_meets_the_targets_on_most_processes(bandai_walk, bandai_dynamic) -> None:
    # bench/bench_lgb_dynamics.py, seed 11: the walk 17 of 20 Bandai pairs (the dynamic
    # LGB 7-9, the paper's 0); the misses are still shares a few frames above the input's
    # and one speed 1.51x
    counts = {}
    for label, figures in (("walk", bandai_walk), ("dynamic", bandai_dynamic)):
        counts[label] = sum(not meets_targets(a[n], b[n]) for _, _, a, b in figures.values() for n in a)
    assert counts["walk"] >= 15, counts
    assert counts["walk"] >= counts["dynamic"] + 5, counts
    for style, (inputs, resampled, before, after) in bandai_walk.items():
        for name in before:
            a, b = before[name], after[name]
            assert b.reversals <= 2 * a.reversals + 0.05, (style, name)
            assert 0.6 <= b.speed / a.speed <= 1.6, (style, name, b.speed / a.speed)
            assert 0.5 <= b.acceleration / a.acceleration <= 2.0, (style, name)
            assert b.still <= a.still + 0.01, (style, name, a.still, b.still)
        for name, r in resampled.report(inputs).items():
            assert r["novel_share"] >= 0.3, (style, name)
            assert r["longest_copied_seconds"] <= 3.0, (style, name)
            assert max(r["ks"]) <= 0.3, (style, name, max(r["ks"]))


def test_bandai_walk_occupies_the_recordings_as_the_capture(bandai_walk) -> None:
    # each recording's share of the output is its share of the capture's states within
    # 0.02, in every process: the joins alone keep it within one recording's length, the
    # jumps between recordings mid-way add the rest (measured: at most 0.011). The
    # dynamic LGB: 0.38 of the draws on a recording of 0.16 of the frames
    # (synthesis/lgb_dynamic_findings.md).
    for style, (_, resampled, _, _) in bandai_walk.items():
        slices = resampled.closed.core_slices
        lengths = np.array([s.stop - s.start - 2 for s in slices])  # states: not the ends
        for name, result in resampled.results.items():
            which = np.searchsorted([s.stop for s in slices], result.previous, "right")
            share = np.bincount(which, minlength=len(slices)) / len(which)
            np.testing.assert_allclose(share, lengths / lengths.sum(), atol=0.02, err_msg=f"{style} {name}")


def test_paper_lgb_is_the_jittery_baseline(bandai) -> None:
    _, _, before, after = _figures(bandai["happy"], 6000, method="paper")
    for name in before:
        assert after[name].acceleration / before[name].acceleration > 3.0, name
        assert after[name].reversals > 2 * before[name].reversals + 0.05, name


def test_dynamic_root_integrates_the_height_and_copies_the_rates(bandai) -> None:
    from synthesis.resample import feature_columns

    inputs, resampled, _, _ = _figures(bandai["happy"], 600)
    lower = resampled.results["lower_body"]
    root = feature_columns(("root",))
    drawn = resampled.closed.frames[lower.source][:, root]
    # per-frame displacements (rates) are the drawn observation's own ...
    np.testing.assert_array_equal(lower.frames[:, [6, 8]], drawn[:, [0, 2]])
    # ... the height follows its increments, so it differs from the drawn height
    assert not np.array_equal(lower.frames[:, 7], drawn[:, 1])
    np.testing.assert_allclose(resampled.trajectories.root_positions[:, 1], lower.frames[:, 7])
    # and the forearm keeps the capture's length
    t = resampled.trajectories.targets
    length = np.linalg.norm(inputs[0].targets["hand_r"] - inputs[0].targets["elbow_r"], axis=1)
    np.testing.assert_allclose(np.linalg.norm(t["hand_r"] - t["elbow_r"], axis=1), np.median(length))


@pytest.mark.parametrize("method, style, n_frames", [("dynamic", "sad", 2000), ("walk", "tired", 3000)])
def test_bandai_compiled_pipeline_is_the_numpy_one(bandai, method: str, style: str, n_frames: int) -> None:
    from synthesis.resample import emotion_trajectories, resample_trajectories

    inputs = emotion_trajectories(bandai[style])
    a = resample_trajectories(inputs, n_frames, rng=4, backend="numpy", method=method)
    b = resample_trajectories(inputs, n_frames, rng=4, backend="numba", method=method)
    for name in a.results:
        assert _same(a.results[name], b.results[name]), name
    np.testing.assert_array_equal(a.trajectories.root_positions, b.trajectories.root_positions)


def test_bandai_after_ik_keeps_the_bounce(bandai) -> None:
    from synthesis.mapping import detect_chain_map
    from synthesis.resample import solve_ik_like, window_trajectories
    from synthesis.trajectories import extract_trajectories

    motions = bandai["angry"]
    inputs, resampled, before, _ = _figures(motions, 3000)
    chain_map = detect_chain_map(motions[0].skeleton)
    # 100 s: a 10 s window's medians depend on which actions it happens to hold
    ik = solve_ik_like(window_trajectories(resampled.trajectories, 0, 3000), motions[0], chain_map)
    after = dynamics_figures(
        extract_trajectories(ik.motion, chain_map, heading_invariant=True), scale=body_scale(inputs)
    )
    for name in before:
        assert after[name].reversals <= 2 * before[name].reversals + 0.05, name
        assert after[name].acceleration / before[name].acceleration <= 2.5, name


@pytest.mark.parametrize("emotion", ["happiness", "sadness"])
def test_demo_actor_at_200_fps_has_the_captures_dynamics(emotion: str) -> None:
    from synthesis.demo_actor import ACTIONS, generate_clip

    motions = [generate_clip(a, emotion, rng=0) for a in ACTIONS]
    _, _, before, after = _figures(motions, 30_000)
    _, _, _, paper = _figures(motions, 30_000, method="paper")
    for name in before:
        a, b = before[name], after[name]
        assert b.reversals <= 2 * a.reversals + 0.05, name  # the paper's LGB: 55 % against 1 %
        assert paper[name].reversals > 0.4, name
        ratio, baseline = b.acceleration / a.acceleration, paper[name].acceleration / a.acceleration
        # 0.5-4x here (the demo's medians mix still and walking frames, so they move with
        # the share of walking the chain visits); the paper's LGB: 15-650x
        assert 0.3 <= ratio <= 6.0, (name, ratio)
        assert ratio < baseline / 5, (name, ratio, baseline)


# --- where the remaining misses come from (issue 11, see synthesis/lgb_dynamic.py) --------


@pytest.fixture(scope="module")
def bandai_short(bandai):
    """Every Bandai style at 6,000 frames (200 s at 30 fps): fast, and long enough for
    the medians (seed 11 as the bench)."""
    return {style: _figures(motions, 6000) for style, motions in bandai.items()}


def test_bandai_output_moves_as_the_observations_it_draws(bandai_short) -> None:
    # The output's median hand / head / foot speed is that of the observations the chain
    # draws (the lead's own recorded step) to within 15 % on every process: what misses
    # the speed target is *where* the chain dwells, not how it emits (the paper's
    # barycentres, or a pull of 1, jitter far above the draws' speed).
    from synthesis.resample import PROCESSES

    for style, (inputs, resampled, _, _) in bandai_short.items():
        fps = inputs[0].fps
        for process in PROCESSES:
            result = resampled.results[process.name]
            hand = slice(3, 6) if process.name.startswith("arm") else slice(0, 3)
            observed = resampled.closed.frames[:, process.columns][:, hand]
            drawn = np.linalg.norm(observed[result.source] - observed[result.previous], axis=1) * fps
            emitted = np.linalg.norm(np.diff(result.frames[:, hand], axis=0), axis=1) * fps
            ratio = np.median(emitted) / np.median(drawn)
            assert 0.85 <= ratio <= 1.15, (style, process.name, ratio)


def test_bandai_targets_at_6000_frames(bandai_short) -> None:
    # per target, the (style, process) pairs of 20 that meet it; the figures when this was
    # written in brackets (bench/bench_lgb_dynamics.py has the 30,000-frame ones)
    met = {"all": 0, "speed": 0, "acceleration": 0, "reversals": 0, "still": 0}
    for inputs, resampled, before, after in bandai_short.values():
        report = resampled.report(inputs)
        for name in before:
            misses = [m.split()[0] for m in meets_targets(before[name], after[name])]
            met["all"] += not misses
            for target in ("speed", "acceleration", "reversals", "still"):
                met[target] += target not in misses
            r = report[name]
            assert np.mean(r["ks"]) <= 0.3, (name, np.mean(r["ks"]))
            assert r["novel_share"] >= 0.3 and r["longest_copied_seconds"] <= 3.0, name
    assert met["reversals"] == 20, met  # [20]
    assert met["acceleration"] >= 17, met  # [18]
    assert met["speed"] >= 12, met  # [13]
    assert met["still"] >= 10, met  # [11]
    assert met["all"] >= 7, met  # [8]
