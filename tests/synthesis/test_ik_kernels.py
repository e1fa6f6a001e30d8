"""Tests for synthesis/ik/lm_kernel.py and fk_kernels.py: each compiled kernel against numpy.

Tolerances: the compiled loop takes the same decisions as the numpy one (accepted steps,
frozen angles, stops), and the arithmetic differs only in the order of a few sums and
in the linear solve (Cholesky here, LU in numpy), so angles agree to 1e-9 rad and
target errors to 1e-9 cm on real capture; the iteration counts are equal.
"""

from __future__ import annotations

import numpy as np
import pytest

from synthesis.chains import body_model, standing_frame
from synthesis.ik import fk_kernels as compiled
from synthesis.ik import reconstruct, solve_ik
from synthesis.ik.limb_guess import limb_guess
from synthesis.ik.solver import chain_solvers, solve_postures
from synthesis.ik.sweep import _base_ancestry, _descendants, _pelvis_frame_fk, _spec_paths
from synthesis.kinematics import global_from_local, local_transforms
from synthesis.mapping import detect_chain_map
from synthesis.trajectories import extract_trajectories

ANGLE_TOL = 1e-9  # radians
DISTANCE_TOL = 1e-9  # file unit (cm on Bandai)


def _model_and_targets(motion):
    chain_map = detect_chain_map(motion.skeleton)
    rotations = local_transforms(motion)[0]
    reference = rotations[standing_frame(motion.skeleton, chain_map, rotations)]
    try:
        model = body_model(motion.skeleton, chain_map)
    except ValueError:
        model = body_model(motion.skeleton, chain_map, reference=reference)
    traj = extract_trajectories(motion, chain_map)
    to_pelvis = np.swapaxes(traj.root_rotations, -1, -2) @ traj.frame_rotations
    targets = {n: np.einsum("fij,fj->fi", to_pelvis, v) for n, v in traj.targets.items()}
    return model, rotations, targets


def _batch(model, rotations, targets, chain_index):
    """One chain's cold-start batch over every frame, posed on the recording."""
    from synthesis.ik.chain_solver import _SPHERES

    chain = chain_solvers(model)[chain_index]
    local = rotations.copy()
    glob_r, glob_p = _pelvis_frame_fk(model, local, _descendants(model))
    size, groups = len(local), len(chain.names)
    group = np.repeat(np.arange(groups), size)
    base_r = np.concatenate([glob_r[:, chain.bases[g]] for g in range(groups)])
    base_p = np.concatenate([glob_p[:, chain.bases[g]] for g in range(groups)])
    goal = np.concatenate(
        [np.stack([targets[_SPHERES.get(t, t)] for t in chain.targets[g]], 1) for g in range(groups)]
    )
    fixed = np.concatenate([local[:, chain.paths[g]] for g in range(groups)])
    theta0 = limb_guess(chain, group, base_r, base_p, goal, chain.standing[group])
    return chain, theta0, group, base_r, base_p, goal, fixed


@pytest.mark.parametrize("chain_index", [0, 1, 2], ids=["torso", "arms", "legs"])
def test_solve_postures_compiled_matches_numpy_on_bandai(bandai_motion, chain_index):
    model, rotations, targets = _model_and_targets(bandai_motion)
    args = _batch(model, rotations, targets, chain_index)
    options = dict(max_iter=30, tol=0.035, prior=0.5, damping=1e-2)
    theta_n, err_n, its_n = solve_postures(*args, backend="numpy", **options)
    theta_c, err_c, its_c = solve_postures(*args, backend="numba", **options)
    np.testing.assert_array_equal(its_c, its_n)
    np.testing.assert_allclose(theta_c, theta_n, rtol=0, atol=ANGLE_TOL)
    np.testing.assert_allclose(err_c, err_n, rtol=0, atol=DISTANCE_TOL)
    assert its_n.sum() > len(its_n)  # the batch really iterated


def test_solve_postures_compiled_matches_numpy_with_a_pull_and_limits(demo_motion):
    """Warm-start options (a ``toward`` posture, small damping) and postures pushed to
    their limits (goals far out of reach) take the freezing and rejection branches."""
    model, rotations, targets = _model_and_targets(demo_motion)
    chain, theta0, group, base_r, base_p, goal, fixed = _batch(model, rotations, targets, 1)
    rng = np.random.default_rng(3)
    goal = goal * rng.uniform(0.5, 3.0, size=(len(goal), 1, 1))  # many out of reach
    toward = np.clip(theta0 + rng.normal(0, 0.2, theta0.shape), chain.lower[group], chain.upper[group])
    options = dict(max_iter=25, tol=0.05, prior=0.7, damping=1e-4, toward=toward)
    args = (chain, theta0, group, base_r, base_p, goal, fixed)
    theta_n, err_n, its_n = solve_postures(*args, backend="numpy", **options)
    theta_c, err_c, its_c = solve_postures(*args, backend="numba", **options)
    np.testing.assert_array_equal(its_c, its_n)
    np.testing.assert_allclose(theta_c, theta_n, rtol=0, atol=ANGLE_TOL)
    np.testing.assert_allclose(err_c, err_n, rtol=0, atol=DISTANCE_TOL)
    at_limit = np.isclose(theta_n, chain.lower[group]) | np.isclose(theta_n, chain.upper[group])
    assert at_limit.any()  # the limit projection was exercised


def test_pelvis_frame_fk_compiled_matches_numpy(bandai_motion):
    model, rotations, _ = _model_and_targets(bandai_motion)
    below = _descendants(model)
    skeleton = model.skeleton
    rng = np.random.default_rng(5)
    moved = skeleton.offsets + rng.normal(0, 2.0, (len(rotations),) + skeleton.offsets.shape)
    # the rest offsets for every frame (1, J, 3), and per-frame ones (F, J, 3)
    for offsets, reference in ((skeleton.offsets[None], None), (moved, moved)):
        rot_n, pos_n = _pelvis_frame_fk(model, rotations, below, reference)
        rot_c, pos_c = compiled.pelvis_frame_fk(
            rotations,
            np.array(below, dtype=np.int64),
            skeleton.parents.astype(np.int64),
            np.ascontiguousarray(offsets, dtype=np.float64),
        )
        np.testing.assert_allclose(rot_c, rot_n, rtol=0, atol=1e-12)
        np.testing.assert_allclose(pos_c, pos_n, rtol=0, atol=1e-10)
    rest = _pelvis_frame_fk(model, rotations, below)[1]
    assert np.abs(pos_n - rest).max() > 1.0  # the per-frame offsets were used


def test_solve_postures_compiled_matches_numpy_with_per_posture_bones(bandai_motion):
    """Per-posture bone offsets and sphere radii (a file's per-frame translations)."""
    model, rotations, targets = _model_and_targets(bandai_motion)
    chain, theta0, group, base_r, base_p, goal, fixed = _batch(model, rotations, targets, 0)
    rng = np.random.default_rng(4)
    offsets = chain.offsets[group] * rng.uniform(0.9, 1.1, (len(group), 1, 1))
    radius = chain.radius[group] * rng.uniform(0.9, 1.1, (len(group), 1))
    options = dict(max_iter=30, tol=0.035, prior=0.5, damping=1e-2, offsets=offsets, radius=radius)
    args = (chain, theta0, group, base_r, base_p, goal, fixed)
    theta_n, err_n, its_n = solve_postures(*args, backend="numpy", **options)
    theta_c, err_c, its_c = solve_postures(*args, backend="numba", **options)
    np.testing.assert_array_equal(its_c, its_n)
    np.testing.assert_allclose(theta_c, theta_n, rtol=0, atol=ANGLE_TOL)
    np.testing.assert_allclose(err_c, err_n, rtol=0, atol=DISTANCE_TOL)
    at_rest = solve_postures(*args, backend="numba", **{**options, "offsets": None, "radius": None})
    assert np.abs(at_rest[0] - theta_c).max() > 1e-3  # the bones changed the solution


def _unreachable(motion):
    """The legs' batch with every foot target pushed 5-30 % further from the hip than
    recorded: mostly out of reach (a re-sampled clip's effectors drifting apart)."""
    model, rotations, targets = _model_and_targets(motion)
    chain, theta0, group, base_r, base_p, goal, fixed = _batch(model, rotations, targets, 2)
    stretch = np.random.default_rng(6).uniform(1.05, 1.3, size=(len(goal), 1, 1))
    far = base_p[:, None] + (goal - base_p[:, None]) * stretch
    return chain, theta0, group, base_r, base_p, far, fixed


def test_stall_test_compiled_matches_numpy_and_stops_unreachable_postures(bandai_motion):
    """Goals out of reach never pass the convergence test: the stall test stops them
    early, in both implementations alike, where the full run ends up anyway."""
    args = _unreachable(bandai_motion)
    options = dict(max_iter=60, tol=0.035, prior=0.5, damping=1e-2)
    theta_n, err_n, its_n = solve_postures(*args, backend="numpy", **options)
    theta_c, err_c, its_c = solve_postures(*args, backend="numba", **options)
    np.testing.assert_array_equal(its_c, its_n)
    np.testing.assert_allclose(theta_c, theta_n, rtol=0, atol=ANGLE_TOL)
    np.testing.assert_allclose(err_c, err_n, rtol=0, atol=DISTANCE_TOL)
    theta_0, err_0, its_0 = solve_postures(*args, backend="numba", stall_tol=0.0, **options)
    assert its_c.mean() < 0.5 * its_0.mean(), (its_c.mean(), its_0.mean())
    assert err_0.max() > 5.0  # really out of reach (cm)
    # stopped where the cost had stopped falling: the misses are those of the full run
    assert np.abs(err_c - err_0).max() < 1e-3 * err_0.max()


@pytest.mark.parametrize("chain_index", [0, 1, 2], ids=["torso", "arms", "legs"])
def test_stall_test_leaves_reachable_postures_alone(bandai_motion, chain_index):
    model, rotations, targets = _model_and_targets(bandai_motion)
    args = _batch(model, rotations, targets, chain_index)
    options = dict(max_iter=30, tol=0.035, prior=0.5, damping=1e-2, backend="numba")
    theta, err, its = solve_postures(*args, **options)
    theta_0, err_0, its_0 = solve_postures(*args, stall_tol=0.0, **options)
    # most postures are solved to the bit alike; the few that crawl along a joint limit
    # stop a few steps early, within a third of the tolerance (0.035 cm) of the full run
    changed = np.any(theta != theta_0, axis=1)
    assert changed.mean() < 0.1
    assert np.abs(err - err_0).max() < 0.01
    assert err.mean() <= err_0.mean() + 1e-4 and np.percentile(err, 99) <= np.percentile(err_0, 99) + 1e-3


def test_chain_local_rotations_compiled_matches_numpy(bandai_motion):
    from synthesis.ik.chain_fk import deviations_of

    model, _, _ = _model_and_targets(bandai_motion)
    rng = np.random.default_rng(0)
    for chain in chain_solvers(model):
        group = np.repeat(np.arange(len(chain.names)), 50)
        theta = rng.uniform(chain.lower[group], chain.upper[group])
        spec_path = np.array(_spec_paths(chain), dtype=np.int64)
        expected = (
            chain.frames[group][:, spec_path]
            @ deviations_of(chain, theta, group)
            @ chain.axes_t[group][:, spec_path]
        )
        got = compiled.chain_local_rotations(
            theta,
            group.astype(np.int64),
            chain.swing_cols.astype(np.int64),
            chain.twist_cols.astype(np.int64),
            chain.frames,
            chain.axes_t,
            spec_path,
        )
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_reconstruct_compiled_matches_numpy_on_bandai(bandai_motions):
    """The whole pipeline (cold batch, repair, smoothing pass) on 3 real files."""
    for name in (
        "dataset-1_walk_normal_001.bvh",
        "dataset-1_bye_angry_001.bvh",
        "dataset-1_bow_happy_001.bvh",
    ):
        motion = bandai_motions[name]
        rebuilt_n, report_n = reconstruct(motion, backend="numpy")
        rebuilt_c, report_c = reconstruct(motion, backend="numba")
        # BVH channels in degrees (and the root position in cm)
        np.testing.assert_allclose(rebuilt_c.values, rebuilt_n.values, rtol=0, atol=1e-6)
        for target, row in report_c["targets"].items():
            assert row["mean"] < 0.2 and row["p99"] < 1.0, (name, target, row)
            assert abs(row["mean"] - report_n["targets"][target]["mean"]) < 1e-6


def test_solve_ik_rejects_an_unknown_backend(demo_motion):
    chain_map = detect_chain_map(demo_motion.skeleton)
    traj = extract_trajectories(demo_motion, chain_map)
    with pytest.raises(ValueError, match="backend"):
        solve_ik(traj, demo_motion.skeleton, chain_map, backend="cython")


@pytest.fixture(scope="module")
def demo_motion():
    from synthesis.demo_actor import generate_clip

    motion = generate_clip("wave", "stress", rng=0)
    return motion.__class__(skeleton=motion.skeleton, frame_time=motion.frame_time, values=motion.values[::4])


def test_world_transforms_compiled_matches_global_from_local(bandai_motions, demo_motion):
    """numpy's stacked products go through BLAS (fused multiply-adds), so the two agree to
    rounding, not to the bit: 1e-12 cm on positions of a few hundred cm."""
    for motion in [*list(bandai_motions.values())[:5], demo_motion]:
        rotations, translations = local_transforms(motion)
        want_r, want_p = global_from_local(motion.skeleton, rotations, translations)
        got_r, got_p = compiled.world_transforms(
            np.asarray(motion.skeleton.parents, dtype=np.int64), rotations, translations
        )
        np.testing.assert_allclose(got_r, want_r, rtol=0, atol=1e-14)
        np.testing.assert_allclose(got_p, want_p, rtol=0, atol=1e-12)


def test_fk_over_the_bases_ancestry_gives_the_bases_frames_bit_for_bit(bandai_motion):
    """The sweep runs the FK before a chain's solve only down to its base joints."""
    model, rotations, _ = _model_and_targets(bandai_motion)
    below = _descendants(model)
    _, translations = local_transforms(bandai_motion)
    parents = np.asarray(model.skeleton.parents, dtype=np.int64)
    for chain in chain_solvers(model):
        joints = _base_ancestry(model, below, chain)
        assert len(joints) < len(below)
        bases = np.unique(chain.bases)
        full = _pelvis_frame_fk(model, rotations, below, translations)
        part = _pelvis_frame_fk(model, rotations, joints, translations)
        full_c = compiled.pelvis_frame_fk(rotations, np.array(below, dtype=np.int64), parents, translations)
        part_c = compiled.pelvis_frame_fk(rotations, np.array(joints, dtype=np.int64), parents, translations)
        for a, b in ((full, part), (full_c, part_c)):
            np.testing.assert_array_equal(a[0][:, bases], b[0][:, bases])
            np.testing.assert_array_equal(a[1][:, bases], b[1][:, bases])
