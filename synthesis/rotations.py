"""Rotation algebra on batched arrays: SO(3) exponential and left Jacobian, elementary
and Euler rotations, swing-twist angles, angle wrapping.

Every function takes any leading shape (``(..., 3)`` vectors, ``(..., 3, 3)`` matrices)
and works on whole recordings at once; column vectors throughout (``p' = R @ p``).

- **Axis-angle** (rotation vectors ``v``, the axis times the angle): :func:`rotation_exp`
  (Rodrigues' formula), :func:`left_jacobian` (``exp(v + dv) = exp(J(v) dv) exp(v)`` to
  first order) and both in one pass, :func:`exp_and_left_jacobian`, which the IK solver
  needs in its inner loop.
- **Elementary and Euler rotations**: :func:`axis_rotation` about ``X``, ``Y`` or ``Z``,
  :func:`rot_y`, :func:`compose_axes` (intrinsic products, as BVH channels compose),
  :func:`euler_to_matrix` and its inverse :func:`matrix_to_euler`.
- **Swing-twist angles** ``(x, z, twist)`` about a bone along ``y``:
  ``D = exp([x, 0, z]) @ Ry(twist)``, a swing by the rotation vector ``(x, 0, z)`` after a
  twist about the bone (:func:`deviation_from_angles`, :func:`angles_from_deviation`).
  :mod:`synthesis.chains` writes joint postures and limits in these angles.
- :func:`wrap_angle` into ``[-pi, pi)``.

Written by hand: scipy's ``Rotation`` works on flat batches and has no swing-twist
decomposition or left Jacobian. ``euler_to_matrix`` is numpy (elementary rotations
multiplied together): it matches ``Rotation.from_euler`` to 1e-15 and is about 5x faster
on the Bandai shape (7,600 rotations: 5.5 ms against 30 ms); ``matrix_to_euler`` uses
scipy, which handles gimbal lock carefully. The compiled IK kernels
(:mod:`synthesis.ik.fk_kernels`) repeat the exponential in scalar form, with the same series
near zero.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "AXES",
    "DOF_NAMES",
    "hat",
    "rotation_exp",
    "left_jacobian",
    "exp_and_left_jacobian",
    "axis_rotation",
    "rot_y",
    "compose_axes",
    "check_order",
    "euler_to_matrix",
    "matrix_to_euler",
    "deviation_from_angles",
    "angles_from_deviation",
    "wrap_angle",
]

AXES = "XYZ"
# The swing-twist angles, in the order of :func:`angles_from_deviation`'s output.
DOF_NAMES = ("x", "z", "twist")
_EPS = 1e-12


# --------------------------------------------------------------------------- axis-angle
def hat(v: np.ndarray) -> np.ndarray:
    """Skew matrices of vectors ``v`` (..., 3) -> (..., 3, 3): ``hat(v) @ u == v x u``.

    Examples
    --------
    >>> hat(np.array([1.0, 2.0, 3.0])) @ [0.0, 0.0, 1.0]
    array([ 2., -1.,  0.])
    """
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _exp_coefficients(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sin t / t``, ``(1 - cos t) / t^2`` and ``(t - sin t) / t^3``, stable near 0."""
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(t) / t)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(t)) / (t * t))
    c = np.where(small, 1.0 / 6.0 - t2 / 120.0, (t - np.sin(t)) / (t * t * t))
    return a, b, c


def rotation_exp(v: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors (Rodrigues' formula).

    Parameters
    ----------
    v : array of shape (..., 3), radians
        Rotation axis times angle.

    Returns
    -------
    array of shape (..., 3, 3)

    Examples
    --------
    >>> np.round(rotation_exp(np.array([0.0, 0.0, np.pi / 2])) @ [1.0, 0.0, 0.0], 6)
    array([0., 1., 0.])
    """
    v = np.asarray(v, dtype=np.float64)
    a, b, _ = _exp_coefficients(np.linalg.norm(v, axis=-1))
    k = hat(v)
    return np.eye(3) + a[..., None, None] * k + b[..., None, None] * (k @ k)


def left_jacobian(v: np.ndarray) -> np.ndarray:
    """Left Jacobian of SO(3): ``exp(v + dv) = exp(J(v) dv) exp(v)`` to first order.

    Parameters
    ----------
    v : array of shape (..., 3), radians

    Returns
    -------
    array of shape (..., 3, 3)

    Examples
    --------
    >>> left_jacobian(np.zeros(3))  # at the identity, the exponential's derivative is 1
    array([[1., 0., 0.],
           [0., 1., 0.],
           [0., 0., 1.]])
    """
    v = np.asarray(v, dtype=np.float64)
    _, b, c = _exp_coefficients(np.linalg.norm(v, axis=-1))
    k = hat(v)
    return np.eye(3) + b[..., None, None] * k + c[..., None, None] * (k @ k)


def exp_and_left_jacobian(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rotation_exp` and :func:`left_jacobian` of ``v`` (..., 3) in one pass."""
    v = np.asarray(v, dtype=np.float64)
    a, b, c = _exp_coefficients(np.linalg.norm(v, axis=-1))
    k = hat(v)
    k2 = k @ k
    b, k_b = b[..., None, None], b[..., None, None] * k
    return (np.eye(3) + a[..., None, None] * k + b * k2, np.eye(3) + k_b + c[..., None, None] * k2)


# --------------------------------------------------------------------------- Euler
def check_order(order: str, *, exactly_three: bool = True) -> str:
    """An Euler order such as ``"zxy"`` upper-cased; TypeError or ValueError otherwise."""
    if not isinstance(order, str):
        raise TypeError(f"`order` must be a str such as 'ZXY', got {type(order).__name__}")
    upper = order.upper()
    if (exactly_three and len(upper) != 3) or any(a not in AXES for a in upper):
        raise ValueError(f"`order` must be three of 'X', 'Y', 'Z' such as 'ZXY', got {order!r}")
    if any(upper[k] == upper[k + 1] for k in range(len(upper) - 1)):
        raise ValueError(f"`order` must not repeat an axis twice in a row, got {order!r}")
    return upper


def axis_rotation(angles: np.ndarray, axis: str) -> np.ndarray:
    """Rotation matrices about one axis (``"X"``, ``"Y"`` or ``"Z"``), shape angles.shape + (3, 3).

    Examples
    --------
    >>> np.round(axis_rotation(np.array(np.pi / 2), "Z") @ [1.0, 0.0, 0.0], 12).tolist()
    [0.0, 1.0, 0.0]
    """
    i = AXES.index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    c, s = np.cos(angles), np.sin(angles)
    m = np.zeros(angles.shape + (3, 3))
    m[..., i, i] = 1.0
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., j, k] = -s
    m[..., k, j] = s
    return m


def rot_y(t: np.ndarray) -> np.ndarray:
    """Rotations about ``y`` by angles ``t`` (...), shape (..., 3, 3): a bone's twist."""
    return axis_rotation(np.asarray(t, dtype=np.float64), "Y")


def compose_axes(angles: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic composition ``R_order[0] @ R_order[1] @ ...`` of ``len(order)`` angles (..., n).

    Unlike :func:`euler_to_matrix`, any number of axes (a BVH joint may have one or two
    rotation channels) and no checks.
    """
    result = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for k, axis in enumerate(order):
        result = result @ axis_rotation(angles[..., k], axis)
    return result


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices from intrinsic Euler angles.

    Parameters
    ----------
    angles : array of shape (..., 3), radians
        ``angles[..., k]`` is the angle about axis ``order[k]``.
    order : str
        Three axes such as ``"ZXY"``; intrinsic, as in BVH:
        ``R = R_order[0] @ R_order[1] @ R_order[2]`` (vectors as columns).

    Returns
    -------
    array of shape (..., 3, 3)

    Examples
    --------
    >>> R = euler_to_matrix(np.array([np.pi / 2, 0.0, 0.0]), "ZXY")
    >>> np.round(R @ [1.0, 0.0, 0.0], 12).tolist()
    [0.0, 1.0, 0.0]
    """
    order = check_order(order)
    angles = np.asarray(angles, dtype=np.float64)
    if angles.ndim < 1 or angles.shape[-1] != 3:
        raise ValueError(f"`angles` must have shape (..., 3), got {angles.shape}")
    return compose_axes(angles, order)


def matrix_to_euler(matrices: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles (radians) of rotation matrices; inverse of euler_to_matrix.

    Parameters
    ----------
    matrices : array of shape (..., 3, 3)
        Rotation matrices (re-orthonormalised by scipy if slightly off).
    order : str
        As in :func:`euler_to_matrix`.

    Returns
    -------
    array of shape (..., 3), radians
        First and third angles in (-pi, pi]; the middle one in [-pi/2, pi/2] for
        Tait-Bryan orders. At gimbal lock the third angle is set to 0 (scipy's choice),
        which still reproduces the matrix.

    Examples
    --------
    >>> angles = np.array([0.3, -0.2, 1.1])
    >>> np.round(matrix_to_euler(euler_to_matrix(angles, "ZXY"), "ZXY"), 12).tolist()
    [0.3, -0.2, 1.1]
    """
    order = check_order(order)
    matrices = np.asarray(matrices, dtype=np.float64)
    if matrices.ndim < 2 or matrices.shape[-2:] != (3, 3):
        raise ValueError(f"`matrices` must have shape (..., 3, 3), got {matrices.shape}")
    lead = matrices.shape[:-2]
    flat = matrices.reshape(-1, 3, 3)
    if flat.shape[0] == 0:
        return np.zeros(lead + (3,))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        angles = Rotation.from_matrix(flat).as_euler(order)
    return angles.reshape(lead + (3,))


# --------------------------------------------------------------------------- swing-twist
def deviation_from_angles(angles: np.ndarray, dofs: tuple[str, ...]) -> np.ndarray:
    """Rotations ``D = exp([x, 0, z]) @ Ry(twist)`` from swing-twist angles.

    Parameters
    ----------
    angles : array of shape (..., len(dofs)), radians
        The joint's angles in the order of ``dofs``; absent dofs are zero.
    dofs : tuple of str
        A subset of :data:`DOF_NAMES`, ``("x", "z", "twist")``.

    Returns
    -------
    array of shape (..., 3, 3)

    Examples
    --------
    >>> d = deviation_from_angles(np.array([np.pi / 2]), ("x",))  # a swing about x
    >>> np.round(d @ [0.0, 1.0, 0.0], 12).tolist()  # takes the bone y onto z
    [0.0, 0.0, 1.0]
    """
    full = _full_angles(angles, dofs)
    swing = np.stack([full[..., 0], np.zeros_like(full[..., 0]), full[..., 1]], axis=-1)
    return rotation_exp(swing) @ rot_y(full[..., 2])


def _full_angles(angles: np.ndarray, dofs: tuple[str, ...]) -> np.ndarray:
    angles = np.asarray(angles, dtype=np.float64)
    full = np.zeros(angles.shape[:-1] + (3,))
    for k, name in enumerate(dofs):
        full[..., DOF_NAMES.index(name)] = angles[..., k]
    return full


def angles_from_deviation(deviation: np.ndarray) -> np.ndarray:
    """Swing-twist angles ``(x, z, twist)`` of rotations; inverse of :func:`deviation_from_angles`.

    Parameters
    ----------
    deviation : array of shape (..., 3, 3)

    Returns
    -------
    array of shape (..., 3), radians
        The swing rotation vector's ``x`` and ``z`` components (its norm is below pi) and
        the twist about the bone axis ``y``, in ``(-pi, pi]``.

    Notes
    -----
    The swing is the shortest rotation taking ``y`` to ``D y``; the twist what is left,
    ``Ry(twist) = swing.T @ D``. A bone turned exactly backwards (swing of pi) has no
    unique swing; the axis ``x`` is taken there.

    Examples
    --------
    >>> d = deviation_from_angles(np.array([0.4, -0.3, 1.2]), DOF_NAMES)
    >>> np.round(angles_from_deviation(d), 12).tolist()
    [0.4, -0.3, 1.2]
    """
    d = np.asarray(deviation, dtype=np.float64)
    bone = d[..., :, 1]  # D @ e_y
    # e_y x bone = (bone_z, 0, -bone_x)
    axis = np.stack([bone[..., 2], np.zeros_like(bone[..., 0]), -bone[..., 0]], axis=-1)
    sin_swing = np.linalg.norm(axis, axis=-1)
    swing_angle = np.arctan2(sin_swing, np.clip(bone[..., 1], -1.0, 1.0))
    unit = np.where(
        sin_swing[..., None] > _EPS, axis / np.maximum(sin_swing, _EPS)[..., None], [1.0, 0.0, 0.0]
    )
    swing = unit * swing_angle[..., None]
    twist_matrix = np.swapaxes(rotation_exp(swing), -1, -2) @ d
    twist = np.arctan2(twist_matrix[..., 0, 2], twist_matrix[..., 0, 0])
    return np.stack([swing[..., 0], swing[..., 2], twist], axis=-1)


# --------------------------------------------------------------------------- angles
def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles (radians) wrapped into ``[-pi, pi)``.

    Examples
    --------
    >>> np.round(wrap_angle(np.array([3 * np.pi / 2, -np.pi / 2, np.pi])), 12).tolist()
    [-1.570796326795, -1.570796326795, -3.14159265359]
    """
    return (angle + np.pi) % (2 * np.pi) - np.pi
