"""Compiled (numba) inner loop of the IK solver: the damped least squares of
:func:`synthesis.ik.solver.solve_postures`, one posture at a time.

The numpy solver spends its time in call overhead: each iteration is some sixty numpy
calls on arrays of a few hundred numbers. Here the same algorithm runs as scalar loops
compiled by numba, per posture: chain forward kinematics and the analytic Jacobian
(:func:`_chain_fk`), the sphere-target residual (:func:`_residual`), the Levenberg step
with the null-space prior solved by Cholesky on the ``3 T x 3 T`` normal matrix, the
freezing of angles at a limit, the projection onto the limit box and the swing cap.
The batch's schedule is kept: iteration ``it`` advances every posture still active, and
the batch stops early on the same straggler rule, so both paths make the same decisions
and agree to rounding (``tests/synthesis/test_ik_kernels.py`` states the tolerance).

This module imports numba; :mod:`synthesis.ik.solver` imports it only when the compiled
path is asked for, so importing the library or starting the CLI does not load the
compiler. ``cache=True`` writes the machine code beside this file (or in numba's user
cache when that folder is read-only), so a worker compiles once.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["solve_postures_compiled"]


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
    ``want_jac`` the Jacobian ``jac_out`` (T, 3, n): as ``solver._chain_fk`` for B = 1.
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
def _residual(pos, goal, radius, sphere, weights, slack_near, slack_far, res, unit, outside):
    """Weighted residual ``res`` (3 T,) as ``solver._residual``; for sphere targets the
    radial ``unit`` (T, 3) and whether the miss is ``outside`` the dead zone (T,)."""
    n_targets = pos.shape[0]
    for t in range(n_targets):
        d0, d1, d2 = goal[t, 0] - pos[t, 0], goal[t, 1] - pos[t, 1], goal[t, 2] - pos[t, 2]
        if sphere[t]:
            a0, a1, a2 = -d0, -d1, -d2
            norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            inv = max(norm, 1e-12)
            u0, u1, u2 = a0 / inv, a1 / inv, a2 / inv
            short = radius[t] - norm
            slack = (slack_near if short > 0 else slack_far) * radius[t]
            out = abs(short) > slack
            if out:
                short = short - (1.0 if short > 0 else -1.0 if short < 0 else 0.0) * slack
            else:
                short = 0.0
            d0, d1, d2 = short * u0, short * u1, short * u2
            unit[t, 0], unit[t, 1], unit[t, 2] = u0, u1, u2
            outside[t] = out
        w = weights[t]
        res[3 * t], res[3 * t + 1], res[3 * t + 2] = d0 * w, d1 * w, d2 * w


@njit(cache=True)
def _weighted_jacobian(jac, sphere, unit, outside, weights, out):
    """``out`` (3 T, n): the Jacobian projected for sphere targets and weighted."""
    n_targets, _, n = jac.shape
    for t in range(n_targets):
        w = weights[t]
        if sphere[t]:
            if not outside[t]:
                for r in range(3):
                    for c in range(n):
                        out[3 * t + r, c] = 0.0
                continue
            for c in range(n):
                dot = unit[t, 0] * jac[t, 0, c] + unit[t, 1] * jac[t, 1, c] + unit[t, 2] * jac[t, 2, c]
                for r in range(3):
                    out[3 * t + r, c] = unit[t, r] * dot * w
        else:
            for r in range(3):
                for c in range(n):
                    out[3 * t + r, c] = jac[t, r, c] * w


@njit(cache=True)
def _cholesky_solve(a, b, out):
    """Solve ``a x = b`` for a symmetric positive definite ``a`` (m, m) (overwritten)."""
    m = a.shape[0]
    for j in range(m):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        d = math.sqrt(max(d, 1e-300))
        a[j, j] = d
        for i in range(j + 1, m):
            v = a[i, j]
            for k in range(j):
                v -= a[i, k] * a[j, k]
            a[i, j] = v / d
    for i in range(m):
        v = b[i]
        for k in range(i):
            v -= a[i, k] * out[k]
        out[i] = v / a[i, i]
    for i in range(m - 1, -1, -1):
        v = out[i]
        for k in range(i + 1, m):
            v -= a[k, i] * out[k]
        out[i] = v / a[i, i]


@njit(cache=True)
def _cap_swing(theta, cap_cols, max_swing):
    for q in range(cap_cols.shape[0]):
        i, j = cap_cols[q, 0], cap_cols[q, 1]
        norm = math.sqrt(theta[i] * theta[i] + theta[j] * theta[j])
        f = min(1.0, max_swing / max(norm, 1e-12))
        theta[i] *= f
        theta[j] *= f


@njit(cache=True)
def solve_postures_compiled(
    theta0,
    group,
    base_r,
    base_p,
    goal,
    fixed,
    lower,
    upper,
    toward,
    pulled,
    radius,
    sphere,
    weights,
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
    cap_cols,
    max_iter,
    accept,
    scale,
    damping,
    step_tol,
    min_damping,
    max_swing,
    slack_near,
    slack_far,
    straggler_iter,
    stragglers,
    stall_tol,
    stall_steps,
):
    """The compiled :func:`synthesis.ik.solver.solve_postures`; arrays per posture (B, ...)
    already gathered by group (``offsets`` (B, P, 3) too), ``pulled`` already times the
    prior's gain.

    A posture also stops after ``stall_steps`` kept steps in a row that lower a cost
    still above ``accept`` by at most ``stall_tol`` of it (a target out of reach).

    Returns ``theta`` (B, n), ``error`` (B, T) and ``iterations`` (B,).
    """
    b_total, n = theta0.shape
    n_targets = target_path.shape[0]
    m = 3 * n_targets
    theta = np.empty((b_total, n))
    cache_pos = np.empty((b_total, n_targets, 3))
    cache_jac = np.empty((b_total, n_targets, 3, n))
    cost = np.empty(b_total)
    lam = np.full(b_total, damping * scale)
    gain = np.ones(b_total)
    iterations = np.zeros(b_total, dtype=np.int64)
    streak = np.zeros(b_total, dtype=np.int64)
    active = np.ones(b_total, dtype=np.bool_)
    res = np.empty(m)
    unit = np.zeros((n_targets, 3))
    outside = np.zeros(n_targets, dtype=np.bool_)
    jw = np.empty((m, n))
    grad = np.empty(n)
    pull_to = np.empty(n)
    normal = np.empty((m, m))
    work = np.empty((m, m))
    rhs = np.empty(m)
    task = np.empty(m)
    pull = np.empty(m)
    trial = np.empty(n)
    pos_t = np.empty((n_targets, 3))
    jac_t = np.empty((n_targets, 3, n))
    fk_work = _workspace(n, swing_cols.shape[0], path_parent.shape[0])
    for q in range(b_total):
        for c in range(n):
            theta[q, c] = min(max(theta0[q, c], lower[q, c]), upper[q, c])
        _cap_swing(theta[q], cap_cols, max_swing)
        g = group[q]
        _chain_fk(
            theta[q],
            g,
            base_r[q],
            base_p[q],
            fixed[q],
            frames,
            axes_t,
            offsets[q],
            path_parent,
            path_spec,
            target_path,
            moves,
            swing_cols,
            twist_cols,
            col_joint,
            col_kind,
            True,
            cache_pos[q],
            cache_jac[q],
            fk_work,
        )
        _residual(
            cache_pos[q], goal[q], radius[q], sphere, weights, slack_near, slack_far, res, unit, outside
        )
        cost[q] = np.dot(res, res)
    n_active = b_total
    for it in range(max_iter):
        if n_active == 0 or (it >= straggler_iter and n_active <= stragglers * b_total):
            break
        for q in range(b_total):
            if not active[q]:
                continue
            g = group[q]
            th = theta[q]
            _residual(
                cache_pos[q], goal[q], radius[q], sphere, weights, slack_near, slack_far, res, unit, outside
            )
            _weighted_jacobian(cache_jac[q], sphere, unit, outside, weights, jw)
            for c in range(n):
                v = 0.0
                for i in range(m):
                    v += jw[i, c] * res[i]
                grad[c] = v
            for c in range(n):
                p = pulled[q, c] * gain[q] * (toward[q, c] - th[c])
                at_low, at_high = th[c] <= lower[q, c] + 1e-12, th[c] >= upper[q, c] - 1e-12
                free = not ((at_low and grad[c] < 0) or (at_high and grad[c] > 0))
                if not free:
                    for i in range(m):
                        jw[i, c] = 0.0
                if (at_low and p < 0) or (at_high and p > 0) or not free:
                    p = 0.0
                pull_to[c] = p
            for i in range(m):
                for j in range(i + 1):
                    v = 0.0
                    for c in range(n):
                        v += jw[i, c] * jw[j, c]
                    normal[i, j] = v
                    normal[j, i] = v
            work[:, :] = normal
            for i in range(m):
                work[i, i] += lam[q]
            _cholesky_solve(work, res, task)
            for i in range(m):
                v = 0.0
                for c in range(n):
                    v += jw[i, c] * pull_to[c]
                rhs[i] = v
            work[:, :] = normal
            for i in range(m):
                work[i, i] += min_damping * scale
            _cholesky_solve(work, rhs, pull)
            moved = 0.0
            for c in range(n):
                v = pull_to[c]
                for i in range(m):
                    v += jw[i, c] * (task[i] - pull[i])
                trial[c] = min(max(th[c] + v, lower[q, c]), upper[q, c])
            _cap_swing(trial, cap_cols, max_swing)
            for c in range(n):
                moved = max(moved, abs(trial[c] - th[c]))
            _chain_fk(
                trial,
                g,
                base_r[q],
                base_p[q],
                fixed[q],
                frames,
                axes_t,
                offsets[q],
                path_parent,
                path_spec,
                target_path,
                moves,
                swing_cols,
                twist_cols,
                col_joint,
                col_kind,
                False,
                pos_t,
                jac_t,
                fk_work,
            )
            _residual(pos_t, goal[q], radius[q], sphere, weights, slack_near, slack_far, res, unit, outside)
            cost_t = np.dot(res, res)
            better = cost_t <= cost[q] or cost_t <= accept
            iterations[q] += 1
            if better:
                if cost_t > accept and cost[q] - cost_t <= stall_tol * cost[q]:
                    streak[q] += 1
                else:
                    streak[q] = 0
                theta[q] = trial
                cost[q] = cost_t
                cache_pos[q] = pos_t
                # the Jacobian of a kept trial only, from the workspace its FK left
                _jacobian(n, moves, col_joint, col_kind, pos_t, cache_jac[q], fk_work)
                lam[q] = max(lam[q] * 0.2, min_damping * scale)
                gain[q] = min(gain[q] * 2.0, 1.0)
            else:
                lam[q] *= 10.0
                gain[q] *= 0.5
            settled = better and moved < step_tol and cost[q] <= accept
            if settled or lam[q] > 1e6 * scale or streak[q] >= stall_steps:
                active[q] = False
                n_active -= 1
    error = np.empty((b_total, n_targets))
    for q in range(b_total):
        _residual(
            cache_pos[q], goal[q], radius[q], sphere, weights, slack_near, slack_far, res, unit, outside
        )
        for t in range(n_targets):
            e = math.sqrt(res[3 * t] ** 2 + res[3 * t + 1] ** 2 + res[3 * t + 2] ** 2)
            error[q, t] = e / weights[t]
    return theta, error, iterations


@njit(cache=True)
def pelvis_frame_fk(local, joints, parents, offsets):
    """Global rotations (B, J, 3, 3) and positions (B, J, 3) in the pelvis frame of
    ``joints`` (pelvis descendants, parents first) from local rotations (B, J, 3, 3) and
    bone offsets (B, J, 3), or (1, J, 3) for all frames; other joints are identity /
    zero: the compiled ``sweep._pelvis_frame_fk``."""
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
