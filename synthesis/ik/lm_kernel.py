"""Compiled (numba) LM loop of the IK solver: the damped least squares of
:func:`synthesis.ik.solver.solve_postures`, one posture at a time.

The numpy solver spends its time in call overhead: each iteration is some sixty numpy
calls on arrays of a few hundred numbers. Here the same algorithm runs as scalar loops
compiled by numba, per posture: chain forward kinematics and the analytic Jacobian
(:func:`synthesis.ik.fk_kernels._chain_fk`), the sphere-target residual
(:func:`_residual`), the Levenberg step with the null-space prior solved by Cholesky on
the ``3 T x 3 T`` normal matrix, the freezing of angles at a limit, the projection onto
the limit box and the swing cap.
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

from synthesis.ik.fk_kernels import _chain_fk, _jacobian, _workspace

__all__ = ["solve_postures_compiled"]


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
