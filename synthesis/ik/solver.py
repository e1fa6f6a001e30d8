"""The per-chain batched solver of :mod:`synthesis.ik`: damped least squares with a
null-space posture prior, inside the joint limits (the numpy reference, and the dispatch
to the compiled loop of :mod:`synthesis.ik.lm_kernel`).

The chain kinematics and Jacobian are in :mod:`synthesis.ik.chain_fk`, the swing cap in
:mod:`synthesis.ik.swing_cap`, the arms' closed-form start in :mod:`synthesis.ik.limb_guess`.
See the package docstring of :mod:`synthesis.ik` for the method.
"""

from __future__ import annotations

import numpy as np

from synthesis.ik.chain_fk import _chain_fk, deviations_of
from synthesis.ik.chain_solver import (
    TARGET_ROLES,
    TARGET_WEIGHTS,
    ChainSolver,
    chain_solvers,
)
from synthesis.ik.swing_cap import _MAX_SWING, _cap_columns, _cap_swing

__all__ = [
    "BACKENDS",
    "TARGET_ROLES",
    "TARGET_WEIGHTS",
    "ChainSolver",
    "chain_solvers",
    "deviations_of",
    "solve_postures",
]

# Floor of the Levenberg damping, relative to the squared chain length: directions that
# move a target by less than ~1 % of the chain length per radian (the upper arm's twist
# when the elbow is straight) count as free, so the posture prior, not noise, sets them.
_MIN_DAMPING = 1e-4
# Dead zone of a sphere target, as fractions of its radius: misses the clavicle can
# absorb do not pull the torso. It is wider on the near side: a shoulder too close to
# its elbow target is what the clavicle fixes easily (it raises the shoulder), while a
# narrow near side makes a hanging arm's chest turn either way by the same angle (two
# equally good twists, and the solve flips between them from frame to frame).
_SPHERE_SLACK = 0.02
_SPHERE_SLACK_NEAR = 0.08
# A warm-started posture's prior pulls it towards its predecessor (least joint velocity)
# and by this share towards standing, so it cannot drift far from a natural posture.
_STANDING_SHARE = 0.1
_STEP_TOL = 1e-2  # radians: a posture is settled when no angle moves more
_STRAGGLER_ITER, _STRAGGLERS = 8, 0.02
# Stall test: a posture whose cost is still above the acceptance level stops after
# _STALL_STEPS kept steps in a row, each lowering the cost by at most _STALL_TOL of it.
# Targets out of reach (re-sampled effectors that drift apart) never pass the
# convergence test and used all their iterations; reachable ones reach ``accept`` first.
_STALL_TOL, _STALL_STEPS = 1e-3, 5


# --------------------------------------------------------------------------- solver
def _residual(
    chain: ChainSolver, target_pos: np.ndarray, goal: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """Weighted residual (B, 3 T) of target positions (B, T, 3), and for sphere targets
    the projector ``u u^T`` (B, T, 3, 3) onto their radial direction (None if none).

    A sphere target (``radius > 0``, ``goal`` its centre) has the residual
    ``(radius - |p - c|) u``, ``u = (p - c) / |p - c|``: the scalar distance error along
    the one direction in which it counts.
    """
    diff = goal - target_pos
    proj = None
    if np.any(radius > 0):
        sphere = np.any(radius > 0, axis=0)
        away = -diff[:, sphere]
        norm = np.linalg.norm(away, axis=-1, keepdims=True)
        unit = away / np.maximum(norm, 1e-12)
        short = radius[:, sphere, None] - norm
        # a dead zone: the clavicle (solved after the torso) absorbs small misses
        slack = np.where(short > 0, _SPHERE_SLACK_NEAR, _SPHERE_SLACK) * radius[:, sphere, None]
        outside = np.abs(short) > slack
        short = np.where(outside, short - np.sign(short) * slack, 0.0)
        diff = diff.copy()
        diff[:, sphere] = short * unit
        proj = unit[..., :, None] * unit[..., None, :] * outside[..., None]
    return (diff * chain.weights[None, :, None]).reshape(len(goal), -1), proj


def _weighted_jacobian(
    chain: ChainSolver, jac: np.ndarray, proj: np.ndarray | None, radius: np.ndarray
) -> np.ndarray:
    """Jacobian (B, T, 3, n) projected for sphere targets and weighted, as (B, 3 T, n)."""
    if proj is not None:
        sphere = np.any(radius > 0, axis=0)
        jac = jac.copy()
        jac[:, sphere] = proj @ jac[:, sphere]
    jac = jac * chain.weights[None, :, None, None]
    return jac.reshape(len(jac), -1, chain.n)


def solve_postures(
    chain: ChainSolver,
    theta0: np.ndarray,
    group: np.ndarray,
    base_r: np.ndarray,
    base_p: np.ndarray,
    goal: np.ndarray,
    fixed: np.ndarray,
    *,
    max_iter: int,
    tol: float,
    prior: float,
    damping: float,
    toward: np.ndarray | None = None,
    step_tol: float = _STEP_TOL,
    offsets: np.ndarray | None = None,
    radius: np.ndarray | None = None,
    stall_tol: float | None = None,
    backend: str = "numba",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Damped least squares on a batch of postures of one chain, inside the joint limits.

    Each step is the Levenberg step on the weighted target residuals plus ``prior`` times
    the pull towards ``toward`` (default: the standing posture) projected onto the null
    space of the targets, clipped to the limit box. Damping is relative to ``L^2``, ``L``
    the batch's mean base-to-target distance, and never falls below ``_MIN_DAMPING L^2``.

    Parameters
    ----------
    chain : ChainSolver
    theta0 : array of shape (B, n), radians
        Starting angles (the warm start).
    group : int array of shape (B,)
        Which of the chain's groups (sides) each posture belongs to.
    base_r, base_p : arrays of shape (B, 3, 3) and (B, 3)
        Global frame of the chain's base joint (pelvis frame, file unit).
    goal : array of shape (B, T, 3), file unit
        Target positions in the same frame, in the order of the chain's targets.
    fixed : array of shape (B, P, 3, 3)
        Local rotations of the path joints the chain does not move.
    max_iter : int
        Iterations at most.
    tol : float, file unit
        A posture is done when every target is within ``tol`` and no angle moves by more
        than 1e-3 rad (or, for an unreachable target, when no step helps any more).
    prior : float
        Gain (0 to 1) of the posture prior: among the postures reaching the targets it
        moves towards the one closest to ``toward``, on the angles of
        :data:`_PRIOR_PULLED`, so redundant joints (knee swivel, how the spine shares a
        bend, the clavicles) stay natural.
    damping : float
        Initial Levenberg damping, relative to ``L^2``.
    toward : array of shape (B, n), optional, radians
        The prior's reference posture (default: the chain's standing posture).
    step_tol : float, radians
        A posture is settled when no angle moves by more (the prior's pull has settled).
    offsets : array of shape (B, P, 3), optional, file unit
        Each posture's bone offsets along the chain's path (a file's per-frame
        translation channels); default the rest offsets ``chain.offsets[group]``.
    radius : array of shape (B, T), optional, file unit
        Each posture's sphere-target radii (0 for a point target); default
        ``chain.radius[group]``.
    stall_tol : float, optional
        A posture whose targets are still missed stops after :data:`_STALL_STEPS` kept
        steps in a row that each lower its cost by at most this share (0: never;
        default :data:`_STALL_TOL`).
    backend : {"numba", "numpy"}
        ``"numba"`` runs the compiled loop of :mod:`synthesis.ik.lm_kernel` (the same
        algorithm and schedule, equal to rounding); ``"numpy"`` the batched numpy code
        below, the reference the compiled one is tested against.

    Returns
    -------
    theta : array of shape (B, n), radians, inside the limits
    error : array of shape (B, T), file unit
        Distance of each target from its goal.
    iterations : int array of shape (B,)
    """
    _check_backend(backend)
    stall_tol = _STALL_TOL if stall_tol is None else float(stall_tol)
    lower, upper = chain.lower[group], chain.upper[group]
    standing = chain.standing[group] if toward is None else toward
    radius = chain.radius[group] if radius is None else np.asarray(radius, dtype=np.float64)
    offsets = chain.offsets[group] if offsets is None else np.asarray(offsets, dtype=np.float64)
    pulled = chain.pulled[group] * prior
    scale = float(np.mean(np.sum((goal - base_p[:, None, :]) ** 2, axis=-1))) + 1e-12
    if backend == "numba":
        return _solve_compiled(
            chain,
            theta0,
            group,
            base_r,
            base_p,
            goal,
            fixed,
            offsets,
            lower,
            upper,
            standing,
            pulled,
            radius,
            max_iter=max_iter,
            tol=tol,
            scale=scale,
            damping=damping,
            step_tol=step_tol,
            stall_tol=stall_tol,
        )
    theta = _cap_swing(chain, np.clip(theta0, lower, upper))
    b = len(theta)
    lam = np.full(b, damping * scale)
    pos, _, _ = _chain_fk(chain, theta, group, base_r, base_p, fixed, jacobian=False, offsets=offsets)
    res, _ = _residual(chain, pos, goal, radius)
    cost = np.einsum("bi,bi->b", res, res)
    iterations = np.zeros(b, dtype=np.int64)
    streak = np.zeros(b, dtype=np.int64)  # kept steps in a row that barely helped
    m = res.shape[1]
    eye_m = np.eye(m)
    accept = (tol * float(chain.weights.min())) ** 2
    active = np.arange(b)
    # the prior's gain per posture, halved after a rejected step: a pull the linearised
    # null space does not quite contain cannot then block the targets' progress
    gain = np.ones(b)
    # target positions and Jacobian at the current angles, kept from the accepted trial
    cache_pos, cache_jac, _ = _chain_fk(
        chain, theta, group, base_r, base_p, fixed, jacobian=True, offsets=offsets
    )
    for it in range(max_iter):
        # a few slow postures would cost whole iterations of overhead: past a few
        # iterations, stop when at most 2 % of the batch is left (the caller repairs
        # the postures that stay off target)
        if active.size == 0 or (it >= _STRAGGLER_ITER and active.size <= _STRAGGLERS * b):
            break
        th, g = theta[active], group[active]
        pos_a, jac = cache_pos[active], cache_jac[active]
        r, proj = _residual(chain, pos_a, goal[active], radius[active])
        jac = _weighted_jacobian(chain, jac, proj, radius[active])
        grad = np.einsum("bij,bi->bj", jac, r)
        pull_to = (pulled[active] * gain[active, None]) * (standing[active] - th)
        # freeze the angles at a limit that the targets push further out; the prior
        # never pulls an angle into its limit
        at_low, at_high = th <= lower[active] + 1e-12, th >= upper[active] - 1e-12
        free = ~((at_low & (grad < 0)) | (at_high & (grad > 0)))
        jac = jac * free[:, None, :]
        pull_to = np.where((at_low & (pull_to < 0)) | (at_high & (pull_to > 0)) | ~free, 0.0, pull_to)
        jjt = np.einsum("bij,bkj->bik", jac, jac)
        # damped least squares for the targets, plus the prior's pull projected onto
        # the null space of the targets (Liegeois 1977): it never disturbs them
        task = np.linalg.solve(jjt + lam[active, None, None] * eye_m, r[..., None])[..., 0]
        pull = np.einsum("bij,bj->bi", jac, pull_to)
        pull = np.linalg.solve(jjt + _MIN_DAMPING * scale * eye_m, pull[..., None])[..., 0]
        step = np.einsum("bij,bi->bj", jac, task - pull) + pull_to
        trial = _cap_swing(chain, np.clip(th + step, lower[active], upper[active]))
        pos_t, jac_t, _ = _chain_fk(
            chain,
            trial,
            g,
            base_r[active],
            base_p[active],
            fixed[active],
            jacobian=True,
            offsets=offsets[active],
        )
        res_t, _ = _residual(chain, pos_t, goal[active], radius[active])
        cost_t = np.einsum("bi,bi->b", res_t, res_t)
        old = cost[active]
        better = (cost_t <= old) | (cost_t <= accept)
        flat = (cost_t > accept) & (old - cost_t <= stall_tol * old)
        streak[active] = np.where(better, np.where(flat, streak[active] + 1, 0), streak[active])
        iterations[active] += 1
        good = active[better]
        theta[good], res[good], cost[good] = trial[better], res_t[better], cost_t[better]
        cache_pos[good], cache_jac[good] = pos_t[better], jac_t[better]
        lam[good] = np.maximum(lam[good] * 0.2, _MIN_DAMPING * scale)
        lam[active[~better]] *= 10.0
        gain[good] = np.minimum(gain[good] * 2.0, 1.0)
        gain[active[~better]] *= 0.5
        moved = np.max(np.abs(trial - th), axis=1)
        done = (better & (moved < step_tol) & (cost[active] <= accept)) | (lam[active] > 1e6 * scale)
        done |= streak[active] >= _STALL_STEPS
        active = active[~done]
    res, _ = _residual(chain, cache_pos, goal, radius)
    error = np.linalg.norm(res.reshape(cache_pos.shape), axis=-1) / chain.weights
    return theta, error, iterations


BACKENDS = ("numba", "numpy")


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"`backend` must be one of {BACKENDS}, got {backend!r}")


def _solve_compiled(
    chain: ChainSolver,
    theta0: np.ndarray,
    group: np.ndarray,
    base_r: np.ndarray,
    base_p: np.ndarray,
    goal: np.ndarray,
    fixed: np.ndarray,
    offsets: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    toward: np.ndarray,
    pulled: np.ndarray,
    radius: np.ndarray,
    *,
    max_iter: int,
    tol: float,
    scale: float,
    damping: float,
    step_tol: float,
    stall_tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`solve_postures` through the compiled kernel (same arguments, gathered)."""
    from synthesis.ik.lm_kernel import solve_postures_compiled  # heavy: loads numba

    f64 = np.float64

    def c(a, dtype=f64):
        return np.ascontiguousarray(a, dtype=dtype)

    i64 = np.int64
    return solve_postures_compiled(
        c(theta0),
        c(group, i64),
        c(base_r),
        c(base_p),
        c(goal),
        c(fixed),
        c(lower),
        c(upper),
        np.array(np.broadcast_to(toward, lower.shape), dtype=f64),
        c(pulled),
        c(radius),
        c(np.any(radius > 0, axis=0), np.bool_),
        c(chain.weights),
        c(chain.frames),
        c(chain.axes_t),
        c(offsets),
        c(chain.path_parent, i64),
        c(chain.path_spec, i64),
        c(chain.target_path, i64),
        c(chain.moves),
        c(chain.swing_cols, i64),
        c(chain.twist_cols, i64),
        c(chain.col_joint, i64),
        c(chain.col_kind, i64),
        _cap_columns(chain),
        int(max_iter),
        float((tol * float(chain.weights.min())) ** 2),
        float(scale),
        float(damping),
        float(step_tol),
        float(_MIN_DAMPING),
        float(_MAX_SWING),
        float(_SPHERE_SLACK_NEAR),
        float(_SPHERE_SLACK),
        int(_STRAGGLER_ITER),
        float(_STRAGGLERS),
        float(stall_tol),
        int(_STALL_STEPS),
    )
