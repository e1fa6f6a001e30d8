"""Tests for synthesis/ik.py: reconstruction of real Bandai motions and of the demo actor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from synthesis.bvh import read_bvh, write_bvh
from synthesis.chains import body_model, standing_frame
from synthesis.ik import TARGET_ROLES, reconstruct, reconstruction_report, solve_ik
from synthesis.kinematics import forward_kinematics, local_transforms
from synthesis.mapping import detect_chain_map
from synthesis.postures import joint_angles
from synthesis.rotations import DOF_NAMES
from synthesis.trajectories import extract_trajectories

TARGET_NAMES = ("head", "hand_l", "hand_r", "elbow_l", "elbow_r", "foot_l", "foot_r")


@pytest.fixture(scope="module")
def bandai_reconstructions(bandai_motions):
    return {name: reconstruct(motion) for name, motion in bandai_motions.items()}


def _reference(motion):
    skeleton = motion.skeleton
    chain_map = detect_chain_map(skeleton)
    rotations = local_transforms(motion)[0]
    return chain_map, rotations[standing_frame(skeleton, chain_map, rotations)]


def _assert_inside_limits(model, rotations, atol):
    """Every controlled joint of ``rotations`` (F, J, 3, 3) is inside its limits."""
    angles = joint_angles(model, rotations)
    for chain in model.chains.values():
        for spec in chain:
            values = angles[spec.role]
            for k, dof in enumerate(spec.dofs):
                column = values[:, DOF_NAMES.index(dof)]
                assert column.min() >= spec.lower[k] - atol, (spec.role, dof)
                assert column.max() <= spec.upper[k] + atol, (spec.role, dof)
            for dof in set(DOF_NAMES) - set(spec.dofs):  # a hinge moves about x only
                assert np.abs(values[:, DOF_NAMES.index(dof)]).max() < 1e-6 + atol


def test_every_bandai_file_is_reconstructed_within_the_quality_target(bandai_reconstructions):
    """Mean end-effector and elbow error under 0.2 cm, 99th percentile under 1 cm."""
    assert len(bandai_reconstructions) == 20
    for name, (motion, report) in bandai_reconstructions.items():
        assert motion.n_frames == report["n_frames"]
        for target in TARGET_NAMES + ("pelvis",):
            row = report["targets"][target]
            assert row["mean"] < 0.2, (name, target, row)
            assert row["p99"] < 1.0, (name, target, row)
        # the other joints are reported too; the redundant ones (knee swivel, how the
        # spine shares a bend, the clavicles) are not targets, but stay close
        joints = report["joints"]
        for joint in ("LowerLeg_L", "LowerLeg_R", "Spine", "Chest", "Neck", "UpperArm_L"):
            assert joints[joint]["mean"] < 5.0, (name, joint, joints[joint])
        assert report["frames_per_second"] > 0


def test_reconstruction_never_leaves_the_joint_limits(bandai_motions, bandai_reconstructions):
    for name, (motion, _) in bandai_reconstructions.items():
        chain_map, reference = _reference(bandai_motions[name])
        model = body_model(motion.skeleton, chain_map, reference=reference)
        _assert_inside_limits(model, local_transforms(motion)[0], atol=1e-9)


def test_unreachable_targets_are_clamped_to_the_limits_not_beyond(bandai_motion, tmp_path):
    """Hands thrown 80 cm behind the back and feet pulled up to the hips push the arms,
    the knees and the hips into their limits: the output stays inside, also as BVH."""
    chain_map, reference = _reference(bandai_motion)
    traj = extract_trajectories(bandai_motion, chain_map)
    targets = dict(traj.targets)
    n = traj.n_frames
    wild = np.linspace(0.0, 1.0, n)[:, None]
    targets["hand_l"] = targets["hand_l"] + wild * [0.0, 60.0, -80.0]
    targets["hand_r"] = targets["hand_r"] + wild * [40.0, -30.0, -80.0]
    targets["foot_l"] = targets["foot_l"] * (1.0 - 0.9 * wild)
    targets["foot_r"] = targets["foot_r"] + wild * [0.0, 30.0, -60.0]
    pushed = dataclasses.replace(traj, targets=targets)
    result = solve_ik(pushed, bandai_motion.skeleton, chain_map, reference=reference)
    assert np.all(np.isfinite(result.motion.values))
    _assert_inside_limits(result.model, local_transforms(result.motion)[0], atol=1e-9)
    assert result.errors["hand_l"][-1] > 10 and result.errors["foot_l"][-1] > 10
    path = tmp_path / "pushed.bvh"
    write_bvh(result.motion, path)
    # six printed digits: a few 1e-6 rad of rounding
    _assert_inside_limits(result.model, local_transforms(read_bvh(path))[0], atol=1e-4)


def test_output_is_a_bvh_of_the_same_skeleton(bandai_motions, bandai_reconstructions, tmp_path):
    name = "dataset-1_bye_happy_001.bvh"
    motion, _ = bandai_reconstructions[name]
    original = bandai_motions[name]
    assert motion.skeleton is original.skeleton and motion.frame_time == original.frame_time
    path = tmp_path / "out.bvh"
    write_bvh(motion, path)
    again = read_bvh(path)
    assert again.skeleton.names == original.skeleton.names
    np.testing.assert_allclose(forward_kinematics(again), forward_kinematics(motion), atol=2e-3)


def _p99_accelerations(motion):
    """99th percentile over frames of each joint's |second difference|, (J,), cm/frame^2."""
    positions = forward_kinematics(motion)
    return np.percentile(np.linalg.norm(np.diff(positions, 2, axis=0), axis=-1), 99, axis=0)


def test_knee_swivel_is_smooth_in_time(bandai_motions, bandai_reconstructions):
    """The knee is not a target: the closed-form start, the posture prior and the
    smoothing pass place it. Its accelerations stay those of the recording on every
    file (p99 within 1.5 times, plus 0.05 cm per frame squared)."""
    for name, (rebuilt, _) in bandai_reconstructions.items():
        acc_a = _p99_accelerations(bandai_motions[name])
        acc_b = _p99_accelerations(rebuilt)
        for joint in ("LowerLeg_L", "LowerLeg_R"):
            j = rebuilt.skeleton.index(joint)
            assert acc_b[j] < 1.5 * acc_a[j] + 0.05, (name, joint, acc_b[j], acc_a[j])


def test_every_joint_is_as_smooth_as_the_recording(bandai_motions, bandai_reconstructions):
    """Every joint, not only the targets. The goal: the p99 of the reconstructed
    frame-to-frame acceleration within twice the recording's plus 0.05 cm per frame
    squared. Met on 16 of the 20 files (the figure bench/bench_ik.py prints); on the
    others (bye_angry and guide_angry: the right clavicle takes the straight arm's wave
    in two ways; guide_happy: the toes ride on the shin, the ankle is outside the chains;
    bow_happy: the chest) every joint stays within 10 times plus 0.25. (Before the
    one-batch closed-form start, the frame-rate-scaled smoothing and the near-side
    sphere slack, 13 files met the goal; before the closed-form arm starts, guide_normal's
    right upper arm reached 14 cm/frame^2 against 0.12.)"""
    meeting = []
    for name, (rebuilt, _) in bandai_reconstructions.items():
        acc_a = _p99_accelerations(bandai_motions[name])
        acc_b = _p99_accelerations(rebuilt)
        worst = int(np.argmax(acc_b - 10 * acc_a))
        assert np.all(acc_b < 10 * acc_a + 0.25), (
            name,
            rebuilt.skeleton.names[worst],
            acc_b[worst],
            acc_a[worst],
        )
        if np.all(acc_b <= 2 * acc_a + 0.05):
            meeting.append(name)
    assert len(meeting) >= 16, sorted(set(bandai_reconstructions) - set(meeting))


@pytest.mark.parametrize(
    "action, emotions",
    [
        ("walk", ("happiness", "sadness")),
        ("wave", ("sadness", "stress")),
        ("bow", ("stress", "neutral")),
        ("pick", ("neutral", "relaxedness")),
    ],
)
def test_demo_actor_at_200_fps_is_as_smooth_as_its_recording(action, emotions):
    """The demo actor at its own 200 fps: every joint's p99 acceleration within twice
    the clip's plus 0.05 cm per frame squared. (With segment-joined warm starts the chest
    turned +-9 degrees either way between segments with the arms hanging: bow and pick
    reached 20 to 30 times the bound.)"""
    from synthesis.demo_actor import generate_clip

    for emotion in emotions:
        motion = generate_clip(action, emotion, rng=0)
        rebuilt, report = reconstruct(motion)
        for target in TARGET_NAMES:
            assert report["targets"][target]["p99"] < 1.0, (action, emotion, target)
        acc_a, acc_b = _p99_accelerations(motion), _p99_accelerations(rebuilt)
        worst = int(np.argmax(acc_b - 2 * acc_a))
        assert np.all(acc_b <= 2 * acc_a + 0.05), (
            action,
            emotion,
            motion.skeleton.names[worst],
            acc_b[worst],
            acc_a[worst],
        )


def test_demo_actor_is_reconstructed_from_its_own_trajectories():
    from synthesis.demo_actor import generate_clip

    for action, emotion in (
        ("walk", "happiness"),
        ("wave", "stress"),
        ("bow", "sadness"),
        ("pick", "neutral"),
    ):
        motion = generate_clip(action, emotion, rng=3, fps=50.0)
        rebuilt, report = reconstruct(motion)
        assert rebuilt.skeleton is motion.skeleton
        for target in TARGET_NAMES:
            assert report["targets"][target]["mean"] < 0.2, (action, emotion, target)
            assert report["targets"][target]["p99"] < 1.0, (action, emotion, target)
        chain_map = detect_chain_map(motion.skeleton)
        model = body_model(motion.skeleton, chain_map)
        _assert_inside_limits(model, local_transforms(rebuilt)[0], atol=1e-9)


def test_solver_errors_agree_with_forward_kinematics(bandai_motion):
    chain_map, reference = _reference(bandai_motion)
    traj = extract_trajectories(bandai_motion, chain_map)
    result = solve_ik(traj, bandai_motion.skeleton, chain_map, reference=reference)
    positions = forward_kinematics(result.motion)
    for name, role in TARGET_ROLES.items():
        goal = traj.root_positions + np.einsum("fij,fj->fi", traj.frame_rotations, traj.targets[name])
        distance = np.linalg.norm(positions[:, chain_map[role]] - goal, axis=1)
        np.testing.assert_allclose(distance, result.errors[name], atol=1e-6)
    assert result.iterations.min() >= 1 and result.frames_per_second > 0


@pytest.mark.parametrize("option, value", [("segment", 0), ("max_iter", 0), ("tol", -1.0), ("prior", 2.0)])
def test_bad_options_are_rejected_naming_the_parameter(bandai_motion, option, value):
    chain_map, reference = _reference(bandai_motion)
    traj = extract_trajectories(bandai_motion, chain_map)
    with pytest.raises(ValueError, match=f"`{option}`"):
        solve_ik(traj, bandai_motion.skeleton, chain_map, reference=reference, **{option: value})


def test_a_skeleton_without_a_standing_rest_pose_needs_a_reference(bandai_motion):
    traj = extract_trajectories(bandai_motion)
    with pytest.raises(ValueError, match="reference"):
        solve_ik(traj, bandai_motion.skeleton)


def test_reconstruct_report_equals_the_reference_path_bit_for_bit(bandai_motions, bandai_reconstructions):
    """``reconstruct`` computes the capture's forward kinematics once and hands it to the
    trajectories and the report; the reference path runs each on its own. The motion is
    the same to the bit, the report to rounding."""
    for name in list(bandai_motions)[:4]:
        motion = bandai_motions[name]
        rebuilt, report = bandai_reconstructions[name]
        chain_map = detect_chain_map(motion.skeleton)
        model = body_model(motion.skeleton, chain_map, reference=_reference(motion)[1])
        rotations, translations = local_transforms(motion)
        result = solve_ik(
            extract_trajectories(motion, chain_map),
            motion.skeleton,
            chain_map,
            model=model,
            translations=translations,
            habitual=rotations,
        )
        np.testing.assert_array_equal(rebuilt.values, result.motion.values)
        # the report's FK of the rebuilt motion is compiled: equal to rounding
        expected = reconstruction_report(motion, rebuilt, chain_map)
        for kind in ("targets", "joints"):
            assert expected[kind].keys() == report[kind].keys()
            for joint, figures in expected[kind].items():
                for stat, value in figures.items():
                    assert report[kind][joint][stat] == pytest.approx(value, rel=1e-9, abs=1e-12), (
                        joint,
                        stat,
                    )
