"""Forward kinematics of BVH skeletons, vectorised over all frames.

Conventions (those of BVH): column vectors, ``p_parent = R_local @ p_child + t_local``;
a joint's Euler angles are applied in its channel order as *intrinsic* rotations, so
``Zrotation Xrotation Yrotation`` means ``R = Rz @ Rx @ Ry``. Every function takes all
frames at once; the only Python loops are over joints (parents precede children) and over
the (at most three) rotation channels of a joint.

The Euler conversions (:func:`~synthesis.rotations.euler_to_matrix`,
:func:`~synthesis.rotations.matrix_to_euler`) are in :mod:`synthesis.rotations`; with
``backend="numba"`` (what the IK passes) :func:`local_transforms` and
:func:`motion_from_local_rotations` run them compiled (:mod:`synthesis.euler_kernels`,
tested against these numpy references: the same bits reading channels, rounding writing).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from synthesis.rotations import AXES, matrix_to_euler
from synthesis.skeleton import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton

__all__ = [
    "rotation_orders",
    "local_transforms",
    "global_transforms",
    "global_from_local",
    "forward_kinematics",
    "end_site_positions",
    "body_height",
    "motion_from_local_rotations",
]


def rotation_orders(skeleton: Skeleton) -> tuple[str, ...]:
    """Each joint's rotation axes in channel order, e.g. ``"ZXY"`` ("" if none)."""
    return tuple("".join(c[0] for c in chans if c in ROTATION_CHANNELS) for chans in skeleton.channels)


@dataclass(frozen=True)
class _Layout:
    """Where a skeleton's channels sit in ``Motion.values``, as index arrays, so reading
    and writing every channel are a few fancy-indexed copies, not a Python loop over
    joints and channels (that loop was most of :func:`local_transforms`'s time).

    ``position``: (joint, axis, column) rows of every position channel (P, 3);
    ``rotation``: per Euler order of the rotation channels (``"ZXY"``, ``"Z"``, ...),
    its joints (K,) and their columns (K, n), in channel order; ``still``: the joints
    without rotation channels; ``euler``: per completed order (the order and the axes it
    misses, e.g. ``"ZXY"`` for ``"ZX"``), its joints (K,), their columns (K, n) and n.
    """

    position: np.ndarray
    rotation: tuple[tuple[str, np.ndarray, np.ndarray], ...]
    still: np.ndarray
    euler: tuple[tuple[str, np.ndarray, np.ndarray, int], ...]


@functools.lru_cache(maxsize=64)
def _layout(channels: tuple[tuple[str, ...], ...]) -> _Layout:
    """The :class:`_Layout` of a skeleton's ``channels`` (cached: every file of a set
    shares it)."""
    position, still = [], []
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    start = 0
    for j, chans in enumerate(channels):
        columns = {name: start + k for k, name in enumerate(chans)}
        start += len(chans)
        position += [
            (j, axis, columns[name]) for axis, name in enumerate(POSITION_CHANNELS) if name in columns
        ]
        rot = [name for name in chans if name in ROTATION_CHANNELS]
        if rot:
            joints, cols = by_order.setdefault("".join(name[0] for name in rot), ([], []))
            joints.append(j)
            cols.append([columns[name] for name in rot])
        else:
            still.append(j)
    rotation = tuple((order, np.array(j), np.array(c)) for order, (j, c) in by_order.items())
    # orders completed to three axes, joints grouped by completed order (one conversion each)
    euler: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for order, joints, cols in rotation:
        full = order + "".join(a for a in AXES if a not in order)
        euler.setdefault(full, ([], []))
        euler[full][0].append(joints)
        euler[full][1].append(cols)
    return _Layout(
        position=np.array(position, dtype=np.int64).reshape(-1, 3),
        rotation=rotation,
        still=np.array(still, dtype=np.int64),
        euler=tuple(_euler_group(full, j, c) for full, (j, c) in euler.items()),
    )


def _euler_group(full: str, joints: list[np.ndarray], cols: list[np.ndarray]) -> tuple:
    """Joints (K,) of one completed order, their columns (K, n) padded with -1 where a
    joint has fewer rotation channels, and n the most channels."""
    n = max(c.shape[1] for c in cols)
    padded = [np.pad(c, ((0, 0), (0, n - c.shape[1])), constant_values=-1) for c in cols]
    return full, np.concatenate(joints), np.concatenate(padded), n


def _check_backend(backend: str) -> None:
    if backend not in ("numpy", "numba"):
        raise ValueError(f"`backend` must be 'numpy' or 'numba', got {backend!r}")


def local_transforms(motion: Motion, *, backend: str = "numpy") -> tuple[np.ndarray, np.ndarray]:
    """Local rotation and translation of every joint in every frame.

    Parameters
    ----------
    motion : Motion
    backend : {"numpy", "numba"}
        ``"numba"`` composes the rotation channels compiled
        (:func:`synthesis.euler_kernels.compose_columns_compiled`, the same bits as the
        numpy :func:`_compose_columns`, at a fifth of its time; loads numba).

    Returns
    -------
    rotations : array of shape (F, J, 3, 3)
        Composition of the joint's rotation channels in channel order (identity if none).
    translations : array of shape (F, J, 3), file unit
        The joint's position channels where it has them, its rest offset otherwise
        (per axis: a joint with only ``Yposition`` keeps its X and Z offsets).
    """
    _check_backend(backend)
    skeleton = motion.skeleton
    n_frames, n_joints = motion.n_frames, skeleton.n_joints
    rotations = np.empty((n_frames, n_joints, 3, 3))
    translations = np.broadcast_to(skeleton.offsets, (n_frames, n_joints, 3)).copy()
    values = motion.values
    layout = _layout(skeleton.channels)
    position = layout.position
    translations[:, position[:, 0], position[:, 1]] = values[:, position[:, 2]]
    rotations[:, layout.still] = np.eye(3)
    # joints grouped by Euler order: one batched composition per order, not one per joint
    # (the per-joint numpy calls were most of the time of a whole IK reconstruction)
    for order, joints, cols in layout.rotation:
        angles = np.deg2rad(values[:, cols])
        if backend == "numba":
            from synthesis.euler_kernels import compose_columns_compiled  # heavy: loads numba

            rotations[:, joints] = compose_columns_compiled(angles, np.array([AXES.index(a) for a in order]))
        else:
            rotations[:, joints] = _compose_columns(angles, order)
    return rotations, translations


def _compose_columns(angles: np.ndarray, order: str) -> np.ndarray:
    """:func:`~synthesis.rotations.compose_axes` (``R_order[0] @ R_order[1] @ ...`` of the
    angles (..., n), radians) by updating the product's two affected columns per axis.

    Written out because the generic version's stacked 3 x 3 matrix products on (F, J)
    matrices were a quarter of a whole IK reconstruction of a 200 fps clip; here each
    axis is four multiplications and two additions per row, the same sums but for the
    products' zero terms and their order, so the results agree to rounding (a few 1e-16,
    ``tests/synthesis/test_kinematics.py`` checks it) at twice the speed.
    """
    cos, sin = np.cos(angles), np.sin(angles)
    out = np.zeros(angles.shape[:-1] + (3, 3))
    for d in range(3):
        out[..., d, d] = 1.0
    for k, axis in enumerate(order):
        i = AXES.index(axis)
        j, m = (i + 1) % 3, (i + 2) % 3
        c, s = cos[..., k, None], sin[..., k, None]
        col_j, col_m = out[..., :, j].copy(), out[..., :, m].copy()
        # R @ rot_axis: column j <- c col_j + s col_m, column m <- -s col_j + c col_m
        out[..., :, j] = col_j * c + col_m * s
        out[..., :, m] = col_j * -s + col_m * c
    return out


def _accumulate(
    skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    global_rot = np.empty_like(rotations)
    global_pos = np.empty_like(translations)
    for j, parent in enumerate(skeleton.parents):
        if parent < 0:
            global_rot[:, j] = rotations[:, j]
            global_pos[:, j] = translations[:, j]
        else:
            global_rot[:, j] = global_rot[:, parent] @ rotations[:, j]
            global_pos[:, j] = global_pos[:, parent] + np.einsum(
                "fab,fb->fa", global_rot[:, parent], translations[:, j]
            )
    return global_rot, global_pos


def global_from_local(
    skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (F, J, 3, 3) and positions (F, J, 3) from the local transforms that
    :func:`local_transforms` returns (so a caller that has them does not read the channels
    twice); :func:`global_transforms` is ``global_from_local(skeleton, *local_transforms(m))``."""
    return _accumulate(skeleton, rotations, translations)


def global_transforms(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World rotation and position of every joint in every frame.

    Returns
    -------
    rotations : array of shape (F, J, 3, 3)
        ``R_world[j] = R_world[parent] @ R_local[j]``.
    positions : array of shape (F, J, 3), file unit
        ``p_world[j] = p_world[parent] + R_world[parent] @ t_local[j]``.
    """
    return _accumulate(motion.skeleton, *local_transforms(motion))


def forward_kinematics(motion: Motion) -> np.ndarray:
    """World joint positions, array of shape (F, J, 3) in the file unit."""
    return global_transforms(motion)[1]


def end_site_positions(motion: Motion) -> dict[int, np.ndarray]:
    """World position of each End Site: joint index -> array of shape (F, 3), file unit."""
    rotations, positions = global_transforms(motion)
    return {
        j: positions[:, j] + rotations[:, j] @ site
        for j, site in enumerate(motion.skeleton.end_sites)
        if site is not None
    }


def body_height(motion: Motion, *, up_axis: int = 1) -> float:
    """The body's height in a recording: the median over frames of the extent of all
    joints and End Sites along the vertical axis (file unit).

    Parameters
    ----------
    motion : Motion
    up_axis : int
        Index of the world's vertical axis (1: Y up, the BVH habit).

    Returns
    -------
    float
        For a standing or walking capture, floor to the top of the head (the head's End
        Site, if any); a crouching or lying posture counts for less, the median keeps a
        few such frames from mattering.

    Examples
    --------
    >>> from synthesis.bvh import parse_bvh
    >>> text = ("HIERARCHY\\nROOT a\\n{\\nOFFSET 0 0 0\\nCHANNELS 3 Xposition Yposition "
    ...         "Zposition\\nEnd Site\\n{\\nOFFSET 0 -90 0\\n}\\n}\\nMOTION\\nFrames: 1\\n"
    ...         "Frame Time: 0.5\\n0 90 0\\n")
    >>> body_height(parse_bvh(text))
    90.0
    """
    if up_axis not in (0, 1, 2):
        raise ValueError(f"`up_axis` must be 0, 1 or 2, got {up_axis!r}")
    if motion.n_frames == 0:
        raise ValueError("`motion` has no frames")
    rotations, positions = global_transforms(motion)
    points = [positions[:, :, up_axis]]
    for j, site in enumerate(motion.skeleton.end_sites):
        if site is not None:
            points.append((positions[:, j] + rotations[:, j] @ site)[:, None, up_axis])
    heights = np.concatenate(points, axis=1)
    return float(np.median(heights.max(axis=1) - heights.min(axis=1)))


def _check_pose_arrays(
    skeleton: Skeleton, rotations: np.ndarray, root_positions: np.ndarray, translations: np.ndarray | None
) -> int:
    n_joints = skeleton.n_joints
    if rotations.ndim != 4 or rotations.shape[1:] != (n_joints, 3, 3):
        raise ValueError(f"`rotations` must have shape (F, {n_joints}, 3, 3), got {rotations.shape}")
    n_frames = rotations.shape[0]
    if root_positions.shape != (n_frames, 3):
        raise ValueError(f"`root_positions` must have shape ({n_frames}, 3), got {root_positions.shape}")
    if translations is not None and translations.shape != (n_frames, n_joints, 3):
        raise ValueError(
            f"`translations` must have shape ({n_frames}, {n_joints}, 3), got {translations.shape}"
        )
    for name, array in (
        ("rotations", rotations),
        ("root_positions", root_positions),
        ("translations", translations),
    ):
        if array is not None and not np.all(np.isfinite(array)):
            raise ValueError(f"`{name}` contains non-finite values")
    return n_frames


def motion_from_local_rotations(
    skeleton: Skeleton,
    rotations: np.ndarray,
    root_positions: np.ndarray,
    frame_time: float,
    *,
    translations: np.ndarray | None = None,
    backend: str = "numpy",
) -> Motion:
    """Build a Motion (raw BVH channels) from local rotations and the root position.

    Parameters
    ----------
    skeleton : Skeleton
        Its channel layout (count, order, Euler order per joint) is kept.
    rotations : array of shape (F, J, 3, 3)
        Local rotation of every joint.
    root_positions : array of shape (F, 3), file unit
        Written to the root's position channels.
    frame_time : float, seconds
    translations : array of shape (F, J, 3) or None, file unit
        Values for the position channels of the other joints; their rest offsets if None.
    backend : {"numpy", "numba"}
        ``"numba"`` converts the rotations to Euler angles compiled
        (:func:`synthesis.euler_kernels.tait_bryan_compiled`: equal to scipy's
        :func:`~synthesis.rotations.matrix_to_euler` to rounding on rotation matrices, at
        a tenth of its time; loads numba); ``"numpy"`` through scipy.

    Returns
    -------
    Motion
        Rotations in degrees in each joint's own channel order.

    Notes
    -----
    A joint with three rotation channels reproduces any rotation. A joint with fewer
    keeps the first angles of the decomposition in its axes completed to three (exact
    only for rotations that joint can express); one with none ignores its rotation.
    """
    _check_backend(backend)
    rotations = np.asarray(rotations, dtype=np.float64)
    root_positions = np.asarray(root_positions, dtype=np.float64)
    if translations is not None:
        translations = np.asarray(translations, dtype=np.float64)
    n_frames = _check_pose_arrays(skeleton, rotations, root_positions, translations)
    values = np.zeros((n_frames, skeleton.n_channels))
    layout = _layout(skeleton.channels)
    # joints grouped by completed Euler order: one conversion per order, not one per joint
    for full, joints, cols, n in layout.euler:
        if backend == "numba":
            from synthesis.euler_kernels import tait_bryan_compiled  # heavy: loads numba

            angles = np.rad2deg(tait_bryan_compiled(rotations[:, joints], full))
        else:
            angles = np.rad2deg(matrix_to_euler(rotations[:, joints], full))
        for k in range(n):  # a joint with fewer channels keeps the first angles
            has = cols[:, k] >= 0
            values[:, cols[has, k]] = angles[:, has, k]
    position = layout.position
    root = position[:, 0] == 0
    values[:, position[root, 2]] = root_positions[:, position[root, 1]]
    joints, axes, cols = position[~root].T
    if translations is not None:
        values[:, cols] = translations[:, joints, axes]
    else:
        values[:, cols] = skeleton.offsets[joints, axes]
    return Motion(skeleton=skeleton, frame_time=frame_time, values=values)
