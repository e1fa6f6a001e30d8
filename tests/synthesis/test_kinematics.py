"""Tests for synthesis/kinematics.py against scipy, hand geometry and real Bandai data."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis.bvh import parse_bvh
from synthesis.kinematics import (
    end_site_positions,
    forward_kinematics,
    global_transforms,
    local_transforms,
    motion_from_local_rotations,
    rotation_orders,
)
from synthesis.rotations import matrix_to_euler
from synthesis.skeleton import Motion

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]

# Root (6 channels, ZXY) -> child 10 units up (3 channels, XYZ) -> End Site 5 further up.
CHAIN = """HIERARCHY
ROOT base
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT elbow
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 4
Frame Time: 0.1
0 0 0 0 0 0 0 0 0
0 0 0 90 0 0 0 0 0
1 2 3 0 0 0 90 0 0
0 0 0 90 0 0 0 0 -90
"""


def test_two_joint_chain_geometry():
    motion = parse_bvh(CHAIN)
    positions = forward_kinematics(motion)
    sites = end_site_positions(motion)
    assert list(sites) == [1]
    # frame 0: rest pose; 1: base turned 90 deg about Z (y -> -x);
    # 2: base moved to (1, 2, 3), elbow turned 90 deg about X (y -> z);
    # 3: base +90 about Z and elbow -90 about Z cancel for the site direction.
    np.testing.assert_allclose(
        positions[:, 1], [[0, 10, 0], [-10, 0, 0], [1, 12, 3], [-10, 0, 0]], atol=1e-12
    )
    np.testing.assert_allclose(sites[1], [[0, 15, 0], [-15, 0, 0], [1, 12, 8], [-10, 5, 0]], atol=1e-12)
    np.testing.assert_allclose(positions[:, 0], [[0, 0, 0], [0, 0, 0], [1, 2, 3], [0, 0, 0]])
    rotations, _ = global_transforms(motion)
    np.testing.assert_allclose(rotations[3, 1], np.eye(3), atol=1e-12)


def test_rotation_orders_and_local_transforms(small_bvh_text):
    motion = parse_bvh(small_bvh_text)
    assert rotation_orders(motion.skeleton) == ("XYZ", "YXZ", "ZYX", "")
    rotations, translations = local_transforms(motion)
    assert rotations.shape == (3, 4, 3, 3) and translations.shape == (3, 4, 3)
    np.testing.assert_array_equal(translations[1, 0], [1.5, 2, 3])  # position channels
    np.testing.assert_array_equal(translations[:, 1], [[0, 10, 0]] * 3)  # offsets
    expected = Rotation.from_euler("YXZ", np.deg2rad([-40, 50, 60])).as_matrix()
    np.testing.assert_allclose(rotations[1, 1], expected, atol=1e-12)
    np.testing.assert_array_equal(rotations[:, 3], np.broadcast_to(np.eye(3), (3, 3, 3)))


def test_bandai_bones_keep_their_lengths_and_bodies_stand_upright(bandai_motions):
    for name, motion in bandai_motions.items():
        sk = motion.skeleton
        _, translations = local_transforms(motion)
        positions = forward_kinematics(motion)
        assert positions.shape == (motion.n_frames, 22, 3)
        bones = np.linalg.norm(positions[:, 1:] - positions[:, sk.parents[1:]], axis=-1)
        np.testing.assert_allclose(
            bones, np.linalg.norm(translations[:, 1:], axis=-1), rtol=1e-9, atol=1e-9, err_msg=name
        )
        # Below the Hips (whose channels carry the world trajectory), the position
        # channels equal the rest offsets, so every bone keeps its rest length.
        np.testing.assert_allclose(
            bones[:, 1:],
            np.broadcast_to(np.linalg.norm(sk.offsets[2:], axis=-1), bones[:, 1:].shape),
            atol=1e-3,
        )
        y = {
            joint: positions[:, sk.index(joint), 1]
            for joint in ("Head", "Hips", "LowerLeg_L", "LowerLeg_R", "Foot_L", "Foot_R")
        }
        for side in "LR":  # Y is up; these actors never lie down or kneel
            assert np.all(y["Head"] > y["Hips"]), name
            assert np.all(y["Hips"] > y[f"LowerLeg_{side}"]), name
            assert np.all(y[f"LowerLeg_{side}"] > y[f"Foot_{side}"]), name
        # Standing adults in cm: feet near the floor, head well above a metre.
        assert 0 < min(y["Foot_L"].min(), y["Foot_R"].min()) < 20, name
        assert 110 < y["Head"].max() < 190, name


def test_motion_from_local_rotations_reproduces_bandai_motions(bandai_motions):
    for name, motion in bandai_motions.items():
        rotations, translations = local_transforms(motion)
        rebuilt = motion_from_local_rotations(
            motion.skeleton, rotations, translations[:, 0], motion.frame_time, translations=translations
        )
        np.testing.assert_allclose(
            forward_kinematics(rebuilt), forward_kinematics(motion), atol=1e-9, err_msg=name
        )
        # Euler angles are unique away from gimbal lock: the channels come back too.
        np.testing.assert_allclose(local_transforms(rebuilt)[0], rotations, atol=1e-12)


def test_motion_from_local_rotations_mixed_orders_and_offsets(small_bvh_text):
    motion = parse_bvh(small_bvh_text)
    rotations, translations = local_transforms(motion)
    rebuilt = motion_from_local_rotations(motion.skeleton, rotations, translations[:, 0], motion.frame_time)
    np.testing.assert_allclose(forward_kinematics(rebuilt), forward_kinematics(motion), atol=1e-12)
    np.testing.assert_allclose(rebuilt.values, motion.values, atol=1e-10)
    assert rebuilt.frame_time == motion.frame_time


def test_motion_from_local_rotations_validates_shapes(small_bvh_text):
    motion = parse_bvh(small_bvh_text)
    rotations, translations = local_transforms(motion)
    with pytest.raises(ValueError, match="`rotations` must have shape"):
        motion_from_local_rotations(motion.skeleton, rotations[:, :2], translations[:, 0], 0.1)
    with pytest.raises(ValueError, match="`root_positions` must have shape"):
        motion_from_local_rotations(motion.skeleton, rotations, translations[:2, 0], 0.1)
    with pytest.raises(ValueError, match="`translations` must have shape"):
        motion_from_local_rotations(
            motion.skeleton, rotations, translations[:, 0], 0.1, translations=translations[:, :2]
        )
    bad = rotations.copy()
    bad[0, 0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="`rotations` contains non-finite"):
        motion_from_local_rotations(motion.skeleton, bad, translations[:, 0], 0.1)


def test_empty_motion_has_empty_kinematics(small_bvh_text):
    motion = parse_bvh(small_bvh_text)
    empty = Motion(skeleton=motion.skeleton, frame_time=0.1, values=np.zeros((0, motion.skeleton.n_channels)))
    assert forward_kinematics(empty).shape == (0, 4, 3)
    assert matrix_to_euler(np.zeros((0, 3, 3)), "XYZ").shape == (0, 3)


@pytest.mark.parametrize("order", ["ZXY", "ZYX", "XYZ", "YXZ", "ZX", "Y"])
def test_local_transforms_composition_matches_compose_axes(order):
    """The column-update composition of ``local_transforms`` against the generic one."""
    from synthesis.kinematics import _compose_columns
    from synthesis.rotations import compose_axes

    angles = np.random.default_rng(2).uniform(-4.0, 4.0, (300, 7, len(order)))
    np.testing.assert_allclose(
        _compose_columns(angles, order), compose_axes(angles, order), rtol=0, atol=1e-15
    )


def test_global_from_local_is_global_transforms(bandai_motions):
    from synthesis.kinematics import global_from_local

    motion = bandai_motions["dataset-1_bye_angry_001.bvh"]
    rot, pos = global_from_local(motion.skeleton, *local_transforms(motion))
    rot_ref, pos_ref = global_transforms(motion)
    np.testing.assert_array_equal(rot, rot_ref)
    np.testing.assert_array_equal(pos, pos_ref)
