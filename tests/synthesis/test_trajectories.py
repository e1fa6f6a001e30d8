"""Tests for synthesis/trajectories.py on the 20 real Bandai motions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis.kinematics import forward_kinematics, global_transforms
from synthesis.mapping import detect_chain_map
from synthesis.skeleton import Motion
from synthesis.trajectories import TARGETS, Trajectories, extract_trajectories


def _moved(motion: Motion, shift, yaw_degrees: float) -> Motion:
    """Move the whole actor: translate and turn joint_Root (the parent of Hips) about Y."""
    values = motion.values.copy()
    sk = motion.skeleton
    for axis, channel in enumerate(("Xposition", "Yposition", "Zposition")):
        values[:, sk.channel_column("joint_Root", channel)] += shift[axis]
    # joint_Root's rotation is 0 in every Bandai frame, so setting its Y angle is a turn.
    values[:, sk.channel_column("joint_Root", "Yrotation")] += yaw_degrees
    return Motion(skeleton=sk, frame_time=motion.frame_time, values=values)


def test_targets_match_forward_kinematics_on_all_bandai_files(bandai_motions):
    for name, motion in bandai_motions.items():
        traj = extract_trajectories(motion, unit="cm")
        sk = motion.skeleton
        positions = forward_kinematics(motion)
        hips = positions[:, sk.index("Hips")]
        assert set(traj.targets) == set(TARGETS) and traj.n_frames == motion.n_frames
        for target, joint in (
            ("head", "Head"),
            ("hand_l", "Hand_L"),
            ("elbow_r", "LowerArm_R"),
            ("foot_l", "Foot_L"),
            ("foot_r", "Foot_R"),
        ):
            np.testing.assert_allclose(
                traj.targets[target],
                positions[:, sk.index(joint)] - hips,
                atol=1e-9,
                err_msg=f"{name} {target}",
            )
        np.testing.assert_allclose(traj.targets["pelvis"], hips - hips[0], atol=1e-9)
        np.testing.assert_allclose(traj.root_positions, hips)
        assert traj.fps == pytest.approx(30, rel=1e-5) and traj.unit == "cm"
        assert traj.convention == "bandai"
        # Physical sanity in cm: head above the pelvis, feet below, hands within reach.
        assert np.all(traj.targets["head"][:, 1] > 20), name
        assert np.all(traj.targets["foot_l"][:, 1] < -50), name
        assert np.all(np.linalg.norm(traj.targets["hand_r"], axis=1) < 120), name


@pytest.mark.parametrize("heading_invariant", [False, True])
def test_targets_are_invariant_to_the_actor_position(bandai_motions, heading_invariant):
    for name, motion in bandai_motions.items():
        reference = extract_trajectories(motion, heading_invariant=heading_invariant)
        moved = extract_trajectories(
            _moved(motion, (321.0, -12.5, -987.0), 0.0), heading_invariant=heading_invariant
        )
        for target in TARGETS:
            np.testing.assert_allclose(
                moved.targets[target], reference.targets[target], atol=1e-8, err_msg=f"{name} {target}"
            )
        assert not np.allclose(moved.root_positions, reference.root_positions)


def test_heading_invariant_targets_ignore_a_turn_and_world_ones_follow_it(bandai_motions):
    turn = Rotation.from_euler("y", 73.0, degrees=True).as_matrix()
    for name, motion in bandai_motions.items():
        turned_motion = _moved(motion, (50.0, 0.0, 20.0), 73.0)
        invariant = extract_trajectories(motion, heading_invariant=True)
        turned = extract_trajectories(turned_motion, heading_invariant=True)
        world = extract_trajectories(motion)
        turned_world = extract_trajectories(turned_motion)
        for target in TARGETS:
            np.testing.assert_allclose(
                turned.targets[target], invariant.targets[target], atol=1e-8, err_msg=f"{name} {target}"
            )
            np.testing.assert_allclose(
                turned_world.targets[target], world.targets[target] @ turn.T, atol=1e-8
            )


def test_heading_frame_points_forward_on_walks(bandai_motions):
    for name, motion in bandai_motions.items():
        if "_walk_" not in name:
            continue
        traj = extract_trajectories(motion, heading_invariant=True)
        frames = traj.frame_rotations
        np.testing.assert_allclose(
            frames @ frames.transpose(0, 2, 1), np.broadcast_to(np.eye(3), frames.shape), atol=1e-12
        )
        # The actor walks forward (+z of the heading frame) and the left foot is on +x.
        travel = traj.targets["pelvis"][-1]
        assert travel[2] > 0.95 * np.linalg.norm(travel), name
        assert np.mean(traj.targets["foot_l"][:, 0] > traj.targets["foot_r"][:, 0]) > 0.95
        # world = root + frame @ target reproduces the world positions.
        world_head = traj.root_positions + np.einsum("fab,fb->fa", frames, traj.targets["head"])
        np.testing.assert_allclose(
            world_head, forward_kinematics(motion)[:, motion.skeleton.index("Head")], atol=1e-9
        )


def test_stack_and_npz_round_trip(bandai_motion, tmp_path):
    traj = extract_trajectories(bandai_motion, heading_invariant=True, unit="cm")
    stacked = traj.stack(["elbow_r", "hand_r"])
    assert stacked.shape == (traj.n_frames, 6)
    np.testing.assert_array_equal(stacked[:, 3:], traj.targets["hand_r"])
    path = tmp_path / "walk.npz"
    traj.save_npz(path)
    loaded = Trajectories.load_npz(path)
    for target in TARGETS:
        np.testing.assert_array_equal(loaded.targets[target], traj.targets[target])
    np.testing.assert_array_equal(loaded.root_rotations, traj.root_rotations)
    np.testing.assert_array_equal(loaded.frame_rotations, traj.frame_rotations)
    assert (loaded.frame_time, loaded.unit, loaded.convention, loaded.heading_invariant) == (
        traj.frame_time,
        "cm",
        "bandai",
        True,
    )
    assert [p.name for p in tmp_path.iterdir()] == ["walk.npz"]
    with pytest.raises(ValueError, match="`names` must be a non-empty list"):
        traj.stack(["hand_x"])
    with pytest.raises(TypeError):
        traj.stack("head")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a trajectories file"):
        Trajectories.load_npz(tmp_path / "other.npz")


def test_validation(bandai_motion, bandai_motions):
    other = next(m for n, m in bandai_motions.items() if "bow" in n)
    chain_map = detect_chain_map(other.skeleton)
    # Same joint names: the map is reusable across the Bandai files.
    extract_trajectories(bandai_motion, chain_map)
    empty = Motion(
        skeleton=bandai_motion.skeleton, frame_time=bandai_motion.frame_time, values=bandai_motion.values[:0]
    )
    with pytest.raises(ValueError, match="`motion` has no frames"):
        extract_trajectories(empty)


@pytest.mark.parametrize("heading_invariant", [False, True])
def test_precomputed_transforms_give_the_same_trajectories_bit_for_bit(bandai_motions, heading_invariant):
    for motion in list(bandai_motions.values())[:3]:
        own = extract_trajectories(motion, heading_invariant=heading_invariant)
        given = extract_trajectories(
            motion, heading_invariant=heading_invariant, transforms=global_transforms(motion)
        )
        for name in TARGETS:
            np.testing.assert_array_equal(given.targets[name], own.targets[name])
        np.testing.assert_array_equal(given.root_positions, own.root_positions)
        np.testing.assert_array_equal(given.root_rotations, own.root_rotations)
        np.testing.assert_array_equal(given.frame_rotations, own.frame_rotations)


def test_precomputed_transforms_of_the_wrong_shape_are_rejected(bandai_motion):
    rotations, positions = global_transforms(bandai_motion)
    with pytest.raises(ValueError, match="`transforms` must have shapes"):
        extract_trajectories(bandai_motion, transforms=(rotations[1:], positions[1:]))
