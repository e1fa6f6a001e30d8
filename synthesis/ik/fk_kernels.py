"""Compiled (numba) kinematics of the IK: one chain posture's forward kinematics and
analytic Jacobian (the scalar form of :func:`synthesis.ik.chain_fk._chain_fk`, used by the
LM loop of :mod:`synthesis.ik.lm_kernel`), and the batched pelvis-frame FK and chain local
rotations of the frame sweep (:mod:`synthesis.ik.sweep`).

Imports numba: the numpy modules import it only when the compiled path is asked for.
``cache=True`` writes the machine code beside this file (or in numba's user cache).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["chain_local_rotations", "pelvis_frame_fk", "world_transforms"]


@njit(cache=True)
def _exp_coefficients(t: float) -> tuple[float, float, float]:
    # as synthesis.rotations._exp_coefficients: a series below 1e-4
    if t < 1e-4:
        t2 = t * t
        return 1.0 - t2 / 6.0, 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    s, c = math.sin(t), math.cos(t)
    return s / t, (1.0 - c) / (t * t), (t - s) / (t * t * t)


@njit(cache=True)
def _matmul3(a, b, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit(cache=True)
def _deviation(vx, vy, vz, twist, dev, swing, jl):
    """Swing ``exp(v)``, its left Jacobian and ``dev = swing @ Ry(twist)`` (3, 3) each."""
    a, b, c = _exp_coefficients(math.sqrt(vx * vx + vy * vy + vz * vz))
    # K = hat(v); K @ K = v v^T - |v|^2 I
    sq = vx * vx + vy * vy + vz * vz
    k01, k02, k12 = -vz, vy, -vx
    v = (vx, vy, vz)
    for i in range(3):
        for j in range(3):
            k2 = v[i] * v[j] - (sq if i == j else 0.0)
            if i == j:
                kij = 0.0
            elif i == 0:
                kij = k01 if j == 1 else k02
            elif i == 1:
                kij = -k01 if j == 0 else k12
            else:
                kij = -k02 if j == 0 else -k12
            eye = 1.0 if i == j else 0.0
            swing[i, j] = eye + a * kij + b * k2
            jl[i, j] = eye + b * kij + c * k2
    ct, st = math.cos(twist), math.sin(twist)
    for i in range(3):  # swing @ [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        dev[i, 0] = swing[i, 0] * ct - swing[i, 2] * st
        dev[i, 1] = swing[i, 1]
        dev[i, 2] = swing[i, 0] * st + swing[i, 2] * ct


@njit(cache=True)
def _workspace(n, n_spec, n_path):
    """Scratch arrays of :func:`_chain_fk`, allocated once per batch."""
    return (
        np.zeros(n + 1),
        np.empty((n_spec, 3, 3)),
        np.empty((n_spec, 3, 3)),
        np.empty((n_spec, 3, 3)),
        np.empty((n_path, 3, 3)),
        np.empty((n_path, 3)),
        np.empty((n_spec, 3)),
        np.empty((n_spec, 3, 3)),
        np.empty((3, 3)),
        np.empty((n_spec, 3, 3)),
        np.empty((n_spec, 3, 3)),
    )


@njit(cache=True)
def _chain_fk(
    theta,
    g,
    base_r,
    base_p,
    fixed,
    frames,
    axes_t,
    offsets,
    path_parent,
    path_spec,
    target_path,
    moves,
    swing_cols,
    twist_cols,
    col_joint,
    col_kind,
    want_jac,
    pos_out,
    jac_out,
    work,
):
    """Target positions ``pos_out`` (T, 3) of one posture ``theta`` (n,), and with
    ``want_jac`` the Jacobian ``jac_out`` (T, 3, n): as ``chain_fk._chain_fk`` for B = 1.
    ``offsets`` (P, 3) are the posture's own bone offsets (per-frame translations);
    ``work`` is :func:`_workspace`."""
    padded, devs, swings, jls, rot, pos, joint_pos, joint_frame, tmp, with_jl, with_swing = work
    n = theta.shape[0]
    n_spec = swing_cols.shape[0]
    n_path = path_parent.shape[0]
    padded[:n] = theta
    for s in range(n_spec):
        _deviation(
            padded[swing_cols[s, 0]],
            padded[swing_cols[s, 1]],
            padded[swing_cols[s, 2]],
            padded[twist_cols[s]],
            devs[s],
            swings[s],
            jls[s],
        )
    for i in range(n_path):
        k = path_parent[i]
        parent_r = base_r if k < 0 else rot[k]
        parent_p = base_p if k < 0 else pos[k]
        off = offsets[i]
        for r in range(3):
            pos[i, r] = parent_p[r] + (
                parent_r[r, 0] * off[0] + parent_r[r, 1] * off[1] + parent_r[r, 2] * off[2]
            )
        s = path_spec[i]
        if s < 0:
            _matmul3(parent_r, fixed[i], rot[i])
            continue
        _matmul3(parent_r, frames[g, i], joint_frame[s])
        _matmul3(joint_frame[s], devs[s], tmp)
        _matmul3(tmp, axes_t[g, i], rot[i])
        for r in range(3):
            joint_pos[s, r] = pos[i, r]
    n_targets = target_path.shape[0]
    for t in range(n_targets):
        for r in range(3):
            pos_out[t, r] = pos[target_path[t], r]
    if want_jac:
        _jacobian(n, moves, col_joint, col_kind, pos_out, jac_out, work)


@njit(cache=True)
def _jacobian(n, moves, col_joint, col_kind, pos_out, jac_out, work):
    """The Jacobian ``jac_out`` (T, 3, n) of the posture whose :func:`_chain_fk` last
    filled ``work`` and ``pos_out``: computed only for the trials a step keeps."""
    _, _, swings, jls, _, _, joint_pos, joint_frame, _, with_jl, with_swing = work
    n_spec = swings.shape[0]
    n_targets = pos_out.shape[0]
    for s in range(n_spec):
        _matmul3(joint_frame[s], jls[s], with_jl[s])
        _matmul3(joint_frame[s], swings[s], with_swing[s])
    for c in range(n):
        j, kind = col_joint[c], col_kind[c]
        if kind == 0:
            o0, o1, o2 = with_jl[j, 0, 0], with_jl[j, 1, 0], with_jl[j, 2, 0]
        elif kind == 1:
            o0, o1, o2 = with_jl[j, 0, 2], with_jl[j, 1, 2], with_jl[j, 2, 2]
        else:
            o0, o1, o2 = with_swing[j, 0, 1], with_swing[j, 1, 1], with_swing[j, 2, 1]
        for t in range(n_targets):
            mv = moves[j, t]
            l0 = (pos_out[t, 0] - joint_pos[j, 0]) * mv
            l1 = (pos_out[t, 1] - joint_pos[j, 1]) * mv
            l2 = (pos_out[t, 2] - joint_pos[j, 2]) * mv
            jac_out[t, 0, c] = o1 * l2 - o2 * l1
            jac_out[t, 1, c] = o2 * l0 - o0 * l2
            jac_out[t, 2, c] = o0 * l1 - o1 * l0


@njit(cache=True)
def pelvis_frame_fk(local, joints, parents, offsets):
    """Global rotations (B, J, 3, 3) and positions (B, J, 3) in the pelvis frame of
    ``joints`` (pelvis descendants, parents first; each one's parent is the pelvis or
    listed before it, e.g. only the way down to a chain's base) from local rotations
    (B, J, 3, 3) and bone offsets (B, J, 3), or (1, J, 3) for all frames; other joints are
    identity / zero: the compiled ``sweep._pelvis_frame_fk``."""
    b, n_joints = local.shape[0], local.shape[1]
    rot = np.zeros((b, n_joints, 3, 3))
    pos = np.zeros((b, n_joints, 3))
    for f in range(b):
        off = offsets[f if offsets.shape[0] > 1 else 0]
        for j in range(n_joints):
            rot[f, j, 0, 0] = rot[f, j, 1, 1] = rot[f, j, 2, 2] = 1.0
        for q in range(joints.shape[0]):
            j = joints[q]
            p = parents[j]
            for r in range(3):
                pos[f, j, r] = pos[f, p, r] + (
                    rot[f, p, r, 0] * off[j, 0] + rot[f, p, r, 1] * off[j, 1] + rot[f, p, r, 2] * off[j, 2]
                )
            _matmul3(rot[f, p], local[f, j], rot[f, j])
    return rot, pos


@njit(cache=True)
def chain_local_rotations(theta, group, swing_cols, twist_cols, frames, axes_t, spec_path):
    """Local rotations (B, S, 3, 3) ``N A D(theta) A^T`` of a chain's controlled joints
    from its angles (B, n): ``frames[g, i] @ deviation @ axes_t[g, i]``, ``i`` the path
    position of each controlled joint (``spec_path``)."""
    b, n = theta.shape
    n_spec = swing_cols.shape[0]
    out = np.empty((b, n_spec, 3, 3))
    padded = np.zeros(n + 1)
    dev, swing, jl, tmp = (np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)))
    for f in range(b):
        padded[:n] = theta[f]
        g = group[f]
        for s in range(n_spec):
            _deviation(
                padded[swing_cols[s, 0]],
                padded[swing_cols[s, 1]],
                padded[swing_cols[s, 2]],
                padded[twist_cols[s]],
                dev,
                swing,
                jl,
            )
            i = spec_path[s]
            _matmul3(frames[g, i], dev, tmp)
            _matmul3(tmp, axes_t[g, i], out[f, s])
    return out


@njit(cache=True)
def world_transforms(parents, rotations, translations):
    """World rotations (F, J, 3, 3) and positions (F, J, 3) from local rotations
    (F, J, 3, 3) and translations (F, J, 3) of a skeleton whose ``parents`` (J,) precede
    their children: the compiled :func:`synthesis.kinematics.global_from_local` (its
    per-joint stacked products were a twentieth of a reconstruction; the sums are the
    same, ``tests/synthesis/test_ik_kernels.py`` states the agreement)."""
    n_frames, n_joints = rotations.shape[0], rotations.shape[1]
    rot = np.empty_like(rotations)
    pos = np.empty_like(translations)
    for f in range(n_frames):
        for j in range(n_joints):
            p = parents[j]
            if p < 0:
                rot[f, j] = rotations[f, j]
                pos[f, j] = translations[f, j]
                continue
            _matmul3(rot[f, p], rotations[f, j], rot[f, j])
            t = translations[f, j]
            for r in range(3):
                pos[f, j, r] = pos[f, p, r] + (
                    rot[f, p, r, 0] * t[0] + rot[f, p, r, 1] * t[1] + rot[f, p, r, 2] * t[2]
                )
    return rot, pos
