"""Compiled (numba) Euler-angle conversions of BVH channels, for :mod:`synthesis.kinematics`.

- :func:`compose_columns_compiled`: ``R_order[0] @ R_order[1] @ ...`` of a joint's rotation
  channels, the loop of :func:`synthesis.kinematics._compose_columns` (its numpy
  reference) in scalar form: the same operations in the same order on the same cosines
  and sines (computed by numpy, passed in), so the same bits.
- :func:`tait_bryan_compiled`: intrinsic Tait-Bryan angles of rotation matrices, the
  inverse :func:`synthesis.rotations.matrix_to_euler` (scipy, its reference) computes;
  closed form on the matrix entries, equal to scipy to rounding (~1e-15 rad) away from
  gimbal lock and, at it, the same convention (third angle 0).

Written because the numpy/scipy versions were a tenth of a whole IK reconstruction
(:func:`synthesis.ik.reconstruct` reads the capture's channels, writes the output's and
reads them back for its report). Imports numba: :mod:`synthesis.kinematics` imports this
module only when a conversion runs, so importing the library does not load numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["GIMBAL_EPS", "compose_columns_compiled", "tait_bryan_compiled"]

# |cos(middle angle)| below which a rotation counts as in gimbal lock: scipy's threshold
# (1e-7 rad from +-pi/2 on the middle angle) expressed on its cosine.
GIMBAL_EPS = 1e-7


@njit(cache=True)
def _compose(cos, sin, axes, out):  # pragma: no cover - compiled
    n, k_axes = cos.shape
    for r in range(n):
        m = out[r]  # a view: the product is built in place (no allocation per rotation)
        for i in range(3):
            for j in range(3):
                m[i, j] = 1.0 if i == j else 0.0
        for k in range(k_axes):
            i = axes[k]
            j, q = (i + 1) % 3, (i + 2) % 3
            c, s = cos[r, k], sin[r, k]
            for row in range(3):
                col_j, col_q = m[row, j], m[row, q]
                # R @ rot_axis: column j <- c col_j + s col_q, column q <- -s col_j + c col_q
                m[row, j] = col_j * c + col_q * s
                m[row, q] = col_j * -s + col_q * c


def compose_columns_compiled(angles: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of the angles (..., n), radians, about ``axes`` (n,)
    (0, 1, 2 for X, Y, Z) in order, intrinsic: bit-identical to
    :func:`synthesis.kinematics._compose_columns` (same cosines, same sums)."""
    lead, n = angles.shape[:-1], angles.shape[-1]
    flat = np.ascontiguousarray(angles.reshape(-1, n), dtype=np.float64)
    out = np.empty((flat.shape[0], 3, 3))
    _compose(np.cos(flat), np.sin(flat), np.ascontiguousarray(axes, dtype=np.int64), out)
    return out.reshape(lead + (3, 3))


@njit(cache=True)
def _tait_bryan(m, i, j, k, sign, eps, out):  # pragma: no cover - compiled
    # R = R_i(a) R_j(b) R_k(c), (i, j, k) a permutation of the axes, sign +1 if cyclic:
    # R[i, k] = sign sin b, R[i, i] = cos b cos c, R[i, j] = -sign cos b sin c,
    # R[k, k] = cos a cos b, R[j, k] = -sign sin a cos b
    for r in range(m.shape[0]):
        cos_b = math.sqrt(m[r, i, i] * m[r, i, i] + m[r, i, j] * m[r, i, j])
        b = math.atan2(sign * m[r, i, k], cos_b)  # better conditioned than asin near +-pi/2
        if cos_b > eps:
            a = math.atan2(-sign * m[r, j, k], m[r, k, k])
            c = math.atan2(-sign * m[r, i, j], m[r, i, i])
        else:  # gimbal lock: only a combination of a and c is defined; c = 0 as scipy,
            # then R = R_i(a) R_j(b), whose column j is R_i(a) e_j = cos a e_j + sign sin a e_k
            a = math.atan2(sign * m[r, k, j], m[r, j, j])
            c = 0.0
        out[r, 0] = a
        out[r, 1] = b
        out[r, 2] = c


def tait_bryan_compiled(matrices: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles (..., 3), radians, of rotation matrices (..., 3, 3) about
    the three distinct axes of ``order`` (e.g. ``"ZXY"``): first and third in
    [-pi, pi], middle in [-pi/2, pi/2]; at gimbal lock the third is 0. Equal to
    :func:`synthesis.rotations.matrix_to_euler` to rounding on orthonormal matrices
    (scipy also re-orthonormalises slightly-off ones; this reads the entries as given)."""
    i, j, k = ("XYZ".index(a) for a in order)
    if len({i, j, k}) != 3:
        raise ValueError(f"`order` must name three distinct axes, got {order!r}")
    lead = matrices.shape[:-2]
    flat = np.ascontiguousarray(matrices.reshape(-1, 3, 3), dtype=np.float64)
    out = np.empty((flat.shape[0], 3))
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    _tait_bryan(flat, i, j, k, sign, GIMBAL_EPS, out)
    return out.reshape(lead + (3,))
