"""Tests for synthesis/euler_kernels.py against their numpy / scipy references, and for the
channel layout :func:`synthesis.kinematics.local_transforms` and
:func:`synthesis.kinematics.motion_from_local_rotations` read and write through."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from synthesis.bvh import parse_bvh
from synthesis.euler_kernels import compose_columns_compiled, tait_bryan_compiled
from synthesis.kinematics import _compose_columns, local_transforms, motion_from_local_rotations
from synthesis.rotations import euler_to_matrix, matrix_to_euler
from synthesis.skeleton import Motion

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]

# Channels of every kind a BVH file may mix: a root with six, a joint with two rotation
# channels only, one with only a Y position and one rotation, one with none at all, and
# orders that complete to the same three-axis order ("ZX" -> "ZXY") or not.
MIXED = """HIERARCHY
ROOT base
{
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT two
  {
    OFFSET 0 10 0
    CHANNELS 2 Zrotation Xrotation
    JOINT slide
    {
      OFFSET 0.5 4 -1
      CHANNELS 2 Yposition Yrotation
      JOINT rigid
      {
        OFFSET 0 3 0
        CHANNELS 0
        JOINT last
        {
          OFFSET 0 2 0
          CHANNELS 3 Xrotation Zrotation Yrotation
          End Site
          {
            OFFSET 0 1 0
          }
        }
      }
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.1
0 0 0 0 0 0 0 0 0 0 0 0 0
"""


def _mixed_motion(n_frames: int = 50) -> Motion:
    skeleton = parse_bvh(MIXED).skeleton
    values = np.random.default_rng(3).uniform(-170, 170, (n_frames, skeleton.n_channels))
    # the two-channel joint's second angle inside the decomposition's middle range, so
    # its rotation's Euler angles are its channels' (the third, dropped, is 0)
    values[:, skeleton.channel_column("two", "Xrotation")] /= 2
    return Motion(skeleton=skeleton, frame_time=0.1, values=values)


@pytest.mark.parametrize("order", ORDERS)
def test_compiled_composition_is_the_numpy_one_to_the_bit(order):
    rng = np.random.default_rng(0)
    for n in (1, 2, 3):
        angles = rng.uniform(-np.pi, np.pi, (40, 7, n))
        axes = np.array(["XYZ".index(a) for a in order[:n]])
        assert np.array_equal(compose_columns_compiled(angles, axes), _compose_columns(angles, order[:n]))


@pytest.mark.parametrize("order", ORDERS)
def test_compiled_euler_angles_are_scipys_to_rounding(order):
    rng = np.random.default_rng(1)
    angles = rng.uniform(-np.pi, np.pi, (2000, 3))
    angles[:, 1] *= 0.499  # away from gimbal lock
    matrices = euler_to_matrix(angles, order).reshape(200, 10, 3, 3)
    got = tait_bryan_compiled(matrices, order)
    assert got.shape == (200, 10, 3)
    np.testing.assert_allclose(got, matrix_to_euler(matrices, order), rtol=0, atol=1e-10)
    np.testing.assert_allclose(got.reshape(-1, 3), angles, rtol=0, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_compiled_euler_angles_at_gimbal_lock_reproduce_the_matrix_as_scipy(order):
    rng = np.random.default_rng(2)
    angles = rng.uniform(-np.pi, np.pi, (300, 3))
    angles[:, 1] = np.where(angles[:, 1] > 0, np.pi / 2, -np.pi / 2)
    matrices = euler_to_matrix(angles, order)
    got = tait_bryan_compiled(matrices, order)
    assert np.all(got[:, 2] == 0.0)  # scipy's convention: the third angle is 0
    np.testing.assert_allclose(euler_to_matrix(got, order), matrices, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got, matrix_to_euler(matrices, order), rtol=0, atol=1e-9)


def test_compiled_euler_refuses_a_repeated_axis():
    with pytest.raises(ValueError, match="three distinct axes"):
        tait_bryan_compiled(np.eye(3)[None], "ZXZ")


def test_local_transforms_read_each_channel_where_the_skeleton_puts_it():
    motion = _mixed_motion()
    skeleton = motion.skeleton
    for backend in ("numpy", "numba"):
        rotations, translations = local_transforms(motion, backend=backend)
        for j, channels in enumerate(skeleton.channels):
            # the reference: each channel looked up by name, one joint at a time
            want_t = np.broadcast_to(skeleton.offsets[j], (motion.n_frames, 3)).copy()
            want_r = np.broadcast_to(np.eye(3), (motion.n_frames, 3, 3)).copy()
            for name in channels:
                column = motion.values[:, skeleton.channel_column(j, name)]
                if name.endswith("position"):
                    want_t[:, "XYZ".index(name[0])] = column
                else:
                    want_r = want_r @ euler_to_matrix(
                        np.stack([np.deg2rad(column), np.zeros_like(column), np.zeros_like(column)], -1),
                        name[0] + "".join(a for a in "XYZ" if a != name[0]),
                    )
            np.testing.assert_array_equal(translations[:, j], want_t)
            np.testing.assert_allclose(rotations[:, j], want_r, rtol=0, atol=1e-14)
    assert all(
        np.array_equal(a, b)
        for a, b in zip(*(local_transforms(motion, backend=b) for b in ("numpy", "numba")), strict=True)
    )


def test_motion_from_local_rotations_writes_every_channel_back_with_both_backends():
    motion = _mixed_motion()
    rotations, translations = local_transforms(motion)
    for backend in ("numpy", "numba"):
        rebuilt = motion_from_local_rotations(
            motion.skeleton,
            rotations,
            translations[:, 0],
            motion.frame_time,
            translations=translations,
            backend=backend,
        )
        # every channel comes back: positions exactly, rotations to rounding (the
        # decomposition's ranges may give a rotation by other angles than the channels')
        back_r, back_t = local_transforms(rebuilt)
        np.testing.assert_array_equal(back_t, translations)
        np.testing.assert_allclose(back_r, rotations, rtol=0, atol=1e-12)
        # joints with one or two rotation channels keep the first angles of the
        # decomposition: their channels' angles
        for j in (1, 2):
            for name in motion.skeleton.channels[j]:
                col = motion.skeleton.channel_column(j, name)
                np.testing.assert_allclose(rebuilt.values[:, col], motion.values[:, col], rtol=0, atol=1e-9)
    numpy_values = motion_from_local_rotations(motion.skeleton, rotations, translations[:, 0], 0.1).values
    numba_values = motion_from_local_rotations(
        motion.skeleton, rotations, translations[:, 0], 0.1, backend="numba"
    ).values
    np.testing.assert_allclose(numba_values, numpy_values, rtol=0, atol=1e-9)


def test_unknown_backend_is_refused():
    motion = _mixed_motion(2)
    with pytest.raises(ValueError, match="backend"):
        local_transforms(motion, backend="cuda")
