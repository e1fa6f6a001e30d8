"""Inverse kinematics: a full-body motion from end-effector, elbow and pelvis trajectories.

Section 6 of Carreno-Medrano, Gibet & Marteau (2018) maps the representation back to a
body with one IK controller per chain of Figure 3 (:mod:`synthesis.chains`). Here:

- the **pelvis** (root) takes its position and orientation from the pelvis trajectory;
- the **head-torso** chain (spine, chest, neck) reaches the head target; the **arms**
  (clavicle, shoulder, elbow) then reach their hand target and, as a second task with a
  lower weight, their elbow target, from the chest the torso controller left; the
  **legs** (hip, knee) reach the foot target. Joints outside the chains keep their
  neutral posture (or that of ``initial``).
- every controller solves posture by posture a damped least-squares (Levenberg-Marquardt)
  problem on the joints' swing-twist angles with analytic Jacobians (the angular velocity
  of a swing ``s`` is ``F J_l(s) ds``, ``J_l`` the SO(3) left Jacobian; of a twist, the
  bone axis), projected onto the joint-limit box after every step, so the output never
  leaves the limits. A step is accepted only if it lowers the residual; the damping then
  falls, otherwise it grows (Nocedal & Wright 2006, ch. 10). Parameters at a limit that
  the gradient pushes outwards are frozen for that step, so the others take over.
- **Warm start, vectorised across frames**: frames are solved in blocks of ``batch``
  consecutive postures. Every frame of a block starts from the last solved posture of the
  previous block, and the whole block is refined jointly with batched numpy algebra (a
  frame leaves the loop once its residual is below ``tol``). The first frame starts from a
  standing guess and may use many more iterations. Redundancy (the knee's swivel, how the
  spine shares a bend) is resolved by the damping, which keeps the solution near the warm
  start, hence smooth in time.

Written by hand: scipy's ``least_squares`` solves one small problem per call, about a
hundred times slower here (``bench/bench_ik.py`` measures both), and no maintained
numpy/scipy IK library handles BVH skeletons with joint limits.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from synthesis.chains import (
    DOF_NAMES,
    BodyModel,
    JointSpec,
    body_model,
    exp_and_left_jacobian,
    joint_angles,
    rotation_exp,
    standing_frame,
)
from synthesis.kinematics import forward_kinematics, local_transforms, motion_from_local_rotations
from synthesis.mapping import ChainMap, detect_chain_map
from synthesis.skeleton import Motion, Skeleton
from synthesis.trajectories import Trajectories, extract_trajectories

__all__ = ["TARGET_ROLES", "TARGET_WEIGHTS", "ChainSolver", "IKResult", "PostureSolution",
           "chain_solvers", "reconstruct", "reconstruction_report", "solve_ik",
           "solve_in_pelvis_frame", "solve_postures"]

# Targets of each chain and their weights: the hand is the arm's primary task, the elbow
# a secondary one (both are reached exactly when they are consistent, as in a recording).
TARGET_WEIGHTS = {
    "torso": {"head": 1.0, "shoulder_l": 0.3, "shoulder_r": 0.3},
    "leg_l": {"foot_l": 1.0},
    "leg_r": {"foot_r": 1.0},
    "arm_l": {"hand_l": 1.0, "elbow_l": 0.5},
    "arm_r": {"hand_r": 1.0, "elbow_r": 0.5},
}
# The role whose joint position each target is.
TARGET_ROLES = {"head": "head", "hand_l": "hand_l", "hand_r": "hand_r", "elbow_l": "elbow_l",
                "elbow_r": "elbow_r", "foot_l": "ankle_l", "foot_r": "ankle_r"}
# The torso also carries each shoulder joint to an upper arm's length from its elbow
# target: the head alone leaves the chest's turn free, and a chest turned away puts the
# elbow out of the clavicle's short reach. Such a *sphere* target is met anywhere on the
# sphere of that radius around the given centre target.
_SPHERES = {"shoulder_l": "elbow_l", "shoulder_r": "elbow_r"}
# Floor of the Levenberg damping, relative to the squared chain length: directions that
# move a target by less than ~1 % of the chain length per radian (the upper arm's twist
# when the elbow is straight) count as free, so the posture prior, not noise, sets them.
_MIN_DAMPING = 1e-4
# Dead zone of a sphere target, as a fraction of its radius: misses the clavicle can
# absorb do not pull the torso.
_SPHERE_SLACK = 0.02
# A warm-started posture's prior pulls it towards its predecessor (least joint velocity)
# and by this share towards standing, so it cannot drift far from a natural posture.
_STANDING_SHARE = 0.1
_STEP_TOL = 1e-2  # radians: a posture is settled when no angle moves more
_MAX_SWING = np.radians(170.0)  # longest swing of a joint, whatever its box allows
_JOINT_ROLES = {**TARGET_ROLES, "shoulder_l": "shoulder_l", "shoulder_r": "shoulder_r"}
# Starting angles of the first frame (degrees, left side): standing with the arms down,
# knees and elbows slightly bent so the first steps bend them the right way.
_STANDING_GUESS = {"shoulder": {"z": -75.0}, "elbow": {"x": 15.0}, "knee": {"x": -10.0},
                   "hip": {"x": 5.0}}
# Which angles the posture prior pulls back to neutral (weight 1), in the null space of
# the targets: the torso's share of a bend, the clavicles (the arm's redundancy is how
# clavicle and shoulder share the reach) and the thigh's twist (the knee's swivel). The
# shoulders, elbows, knees and the thigh's swing are fixed by the targets.
# Kinds absent from the table have all their angles pulled.
_PRIOR_PULLED = {"shoulder": ("twist",), "elbow": (), "knee": (), "hip": ("twist",)}


@dataclass(frozen=True, eq=False)
class ChainSolver:
    """The kinematics of one chain, or of the two sides of a limb solved as one batch.

    All per-joint constants carry a leading *group* axis ``G`` (1, or 2 for a left and a
    right limb of the same topology), so a batch mixes postures of both sides.

    Parameters
    ----------
    names : tuple of str, length G
        Chain names (``torso``; ``arm_l, arm_r``; ``leg_l, leg_r``).
    specs : tuple of tuple of JointSpec, (G, S)
        Controlled joints, root to tip.
    bases : int array of shape (G,)
        Skeleton joint whose global frame carries each chain.
    paths : int array of shape (G, P)
        Skeleton joints from the base's child to the targets, parents first.
    path_parent : int array of shape (P,)
        Position in the path of each joint's parent, ``-1`` for the base.
    path_spec : int array of shape (P,)
        Position in ``specs`` of each path joint, ``-1`` for a joint the chain does not move.
    targets : tuple of tuple of str, (G, T)
        Target names; ``target_path`` (T,) their positions in the path, ``weights`` (T,).
    dof_axes : tuple of tuple of int, length S
        For each controlled joint, the index of each angle in ``(x, z, twist)``.
    slices : tuple of slice, length S
        Columns of each controlled joint in the angle vector (length ``n``).
    pulled : array of shape (G, n)
        1.0 for the angles the posture prior pulls (:data:`_PRIOR_PULLED`).
    radius : array of shape (G, T), file unit
        Radius of each sphere target (:data:`_SPHERES`), 0 for a point target.
    lower, upper, standing : arrays of shape (G, n), radians
        Limits, and the standing posture that starts the first frame and that the
        posture prior pulls towards.
    frames, axes_t, offsets : arrays (G, P, 3, 3), (G, P, 3, 3), (G, P, 3)
        ``N_j A_j``, ``A_j^T`` and the rest offset of each path joint.
    moves : array of shape (S, T)
        1.0 where a controlled joint moves a target.
    """

    names: tuple[str, ...]
    specs: tuple[tuple[JointSpec, ...], ...]
    bases: np.ndarray
    paths: np.ndarray
    path_parent: np.ndarray
    path_spec: np.ndarray
    targets: tuple[tuple[str, ...], ...]
    target_path: np.ndarray
    weights: np.ndarray
    radius: np.ndarray
    dof_axes: tuple[tuple[int, ...], ...]
    slices: tuple[slice, ...]
    lower: np.ndarray
    upper: np.ndarray
    standing: np.ndarray
    pulled: np.ndarray
    frames: np.ndarray
    axes_t: np.ndarray
    offsets: np.ndarray
    moves: np.ndarray

    @property
    def n(self) -> int:
        return int(self.lower.shape[1])


def _prior_weights(specs: tuple[JointSpec, ...]) -> np.ndarray:
    """1.0 for each angle the posture prior pulls, 0.0 for the others, shape (n,)."""
    return np.array([1.0 if dof in _PRIOR_PULLED.get(spec.kind, spec.dofs) else 0.0
                     for spec in specs for dof in spec.dofs])


def _standing(specs: tuple[JointSpec, ...], lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    theta = []
    for spec in specs:
        guess = _STANDING_GUESS.get(spec.kind, {})
        for dof in spec.dofs:
            value = np.radians(guess.get(dof, 0.0))
            theta.append(-value if spec.role.endswith("_r") and dof != "x" else value)
    return np.clip(np.array(theta), lower, upper)


def _single_solver(model: BodyModel, name: str) -> dict:
    """The fields of a one-chain :class:`ChainSolver`, per-joint arrays without group axis."""
    skeleton = model.skeleton
    specs = model.chains[name]
    target_joints = [model.roles[_JOINT_ROLES[t]] for t in TARGET_WEIGHTS[name]]
    base = int(skeleton.parents[specs[0].joint])
    members: set[int] = set()
    for t in target_joints:
        j = t
        while j != base:
            if j < 0:
                raise ValueError(f"target joint {skeleton.names[t]!r} is not below chain {name!r}")
            members.add(j)
            j = int(skeleton.parents[j])
    path = tuple(sorted(members))  # parents precede children in a skeleton
    pos = {j: i for i, j in enumerate(path)}
    spec_pos = {spec.joint: i for i, spec in enumerate(specs)}
    path_parent = np.array([pos.get(int(skeleton.parents[j]), -1) for j in path])
    target_path = np.array([pos[t] for t in target_joints])
    sizes = np.array([len(spec.dofs) for spec in specs])
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    lower = np.concatenate([sp.lower for sp in specs])
    upper = np.concatenate([sp.upper for sp in specs])
    return dict(
        specs=specs, base=base, path=np.array(path), path_parent=path_parent,
        path_spec=np.array([spec_pos.get(j, -1) for j in path]),
        targets=tuple(TARGET_WEIGHTS[name]), target_path=target_path,
        weights=np.array(list(TARGET_WEIGHTS[name].values())),
        radius=np.array([_sphere_radius(model, t) for t in TARGET_WEIGHTS[name]]),
        dof_axes=tuple(tuple(DOF_NAMES.index(d) for d in sp.dofs) for sp in specs),
        slices=tuple(slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:], strict=True)),
        lower=lower, upper=upper, standing=_standing(specs, lower, upper),
        pulled=_prior_weights(specs),
        frames=model.neutral[list(path)] @ model.axes[list(path)],
        axes_t=np.swapaxes(model.axes[list(path)], -1, -2),
        offsets=model.skeleton.offsets[list(path)],
        moves=np.array([_moves(path, path_parent, target_path, sp.joint) for sp in specs]),
    )


def _sphere_radius(model: BodyModel, target: str) -> float:
    """Upper-arm length for a sphere target (rest distance shoulder to elbow), else 0."""
    if target not in _SPHERES:
        return 0.0
    skeleton = model.skeleton
    joint, end = model.roles[_JOINT_ROLES[target]], model.roles[_JOINT_ROLES[_SPHERES[target]]]
    length = np.zeros(3)
    while end != joint:
        length, end = length + skeleton.offsets[end], int(skeleton.parents[end])
    return float(np.linalg.norm(length))


def _group(parts: list[tuple[str, dict]]) -> ChainSolver:
    first = parts[0][1]
    for _, other in parts[1:]:
        same = (len(other["path"]) == len(first["path"])
                and np.array_equal(other["path_parent"], first["path_parent"])
                and np.array_equal(other["path_spec"], first["path_spec"])
                and np.array_equal(other["target_path"], first["target_path"])
                and other["dof_axes"] == first["dof_axes"])
        if not same:
            raise ValueError("the two sides differ in topology")
    stack = {key: np.stack([p[key] for _, p in parts])
             for key in ("lower", "upper", "standing", "pulled", "frames", "axes_t", "offsets",
                         "radius")}
    return ChainSolver(
        names=tuple(name for name, _ in parts), specs=tuple(p["specs"] for _, p in parts),
        bases=np.array([p["base"] for _, p in parts]), paths=np.stack([p["path"] for _, p in parts]),
        path_parent=first["path_parent"], path_spec=first["path_spec"],
        targets=tuple(p["targets"] for _, p in parts), target_path=first["target_path"],
        weights=first["weights"], dof_axes=first["dof_axes"], slices=first["slices"],
        moves=first["moves"], **stack)


def chain_solvers(model: BodyModel) -> list[ChainSolver]:
    """The chains of ``model`` as solvers, in solving order (the torso before the arms).

    The left and right arm (and leg) share one solver when their topology matches, so
    both sides go through the same batched algebra.
    """
    singles = {name: _single_solver(model, name) for name in TARGET_WEIGHTS}
    solvers = [_group([("torso", singles["torso"])])]
    for limb in ("arm", "leg"):
        pair = [(f"{limb}_l", singles[f"{limb}_l"]), (f"{limb}_r", singles[f"{limb}_r"])]
        try:
            solvers.append(_group(pair))
        except ValueError:
            solvers.extend(_group([part]) for part in pair)
    return solvers


def _moves(path: tuple[int, ...], parents: np.ndarray, target_path: np.ndarray,
           joint: int) -> np.ndarray:
    """1.0 for each target that ``joint`` moves (a proper ancestor of it on the path)."""
    out = np.zeros(len(target_path))
    for t, tp in enumerate(target_path):
        k = int(parents[tp])
        while k >= 0:
            if path[k] == joint:
                out[t] = 1.0
                break
            k = int(parents[k])
    return out


# --------------------------------------------------------------------------- kinematics
def _rot_y(t: np.ndarray) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    out = np.zeros(t.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 2], out[..., 1, 1], out[..., 2, 0], out[..., 2, 2] = c, s, 1, -s, c
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` over the last axis without its axis bookkeeping (it dominates here)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _chain_fk(chain: ChainSolver, theta: np.ndarray, group: np.ndarray, base_r: np.ndarray,
              base_p: np.ndarray, fixed: np.ndarray, *, jacobian: bool):
    """Target positions (B, T, 3) of a batch of chain postures, and their Jacobian.

    theta (B, n) angles, group (B,) index into the chain's groups, base_r (B, 3, 3) and
    base_p (B, 3) the base frame, fixed (B, P, 3, 3) local rotations of the path joints the
    chain does not move. The Jacobian has shape (B, T, 3, n); the deviations
    (B, S, 3, 3) come third.
    """
    b = len(theta)
    frames, axes_t, offsets = chain.frames[group], chain.axes_t[group], chain.offsets[group]
    rot = [None] * len(chain.path_parent)
    pos = [None] * len(chain.path_parent)
    saved = []
    devs = np.empty((b, len(chain.slices), 3, 3))
    for i, k in enumerate(chain.path_parent):
        parent_r = base_r if k < 0 else rot[k]
        parent_p = base_p if k < 0 else pos[k]
        pos[i] = parent_p + np.einsum("bij,bj->bi", parent_r, offsets[:, i])
        s = chain.path_spec[i]
        if s < 0:
            rot[i] = parent_r @ fixed[:, i]
            continue
        full = np.zeros((b, 3))
        full[:, list(chain.dof_axes[s])] = theta[:, chain.slices[s]]
        swing_vec = np.zeros((b, 3))  # (x, 0, z)
        swing_vec[:, 0], swing_vec[:, 2] = full[:, 0], full[:, 1]
        if jacobian:
            swing, jl = exp_and_left_jacobian(swing_vec)
        else:
            swing, jl = rotation_exp(swing_vec), None
        dev = swing @ _rot_y(full[:, 2]) if 2 in chain.dof_axes[s] else swing
        frame = parent_r @ frames[:, i]
        rot[i] = frame @ dev @ axes_t[:, i]
        devs[:, s] = dev
        saved.append((s, i, frame, swing, jl))
    target_pos = np.stack([pos[t] for t in chain.target_path], axis=1)
    if not jacobian:
        return target_pos, None, devs
    jac = np.zeros((b, len(chain.target_path), 3, chain.n))
    for s, i, frame, swing, jl in saved:
        axes = chain.dof_axes[s]
        omegas = []
        if 0 in axes or 1 in axes:
            jl = frame @ jl
            omegas += [jl[:, :, 0 if a == 0 else 2] for a in axes if a != 2]
        if 2 in axes:
            omegas.append((frame @ swing)[:, :, 1])
        lever = (target_pos - pos[i][:, None, :]) * chain.moves[s][None, :, None]
        for c, omega in enumerate(omegas):
            jac[:, :, :, chain.slices[s].start + c] = _cross(omega[:, None, :], lever)
    return target_pos, jac, devs


# --------------------------------------------------------------------------- solver
def _residual(chain: ChainSolver, target_pos: np.ndarray, goal: np.ndarray,
              radius: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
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
        slack = _SPHERE_SLACK * radius[:, sphere, None]
        outside = np.abs(short) > slack
        short = np.where(outside, short - np.sign(short) * slack, 0.0)
        diff = diff.copy()
        diff[:, sphere] = short * unit
        proj = unit[..., :, None] * unit[..., None, :] * outside[..., None]
    return (diff * chain.weights[None, :, None]).reshape(len(goal), -1), proj


def _weighted_jacobian(chain: ChainSolver, jac: np.ndarray, proj: np.ndarray | None,
                       radius: np.ndarray) -> np.ndarray:
    """Jacobian (B, T, 3, n) projected for sphere targets and weighted, as (B, 3 T, n)."""
    if proj is not None:
        sphere = np.any(radius > 0, axis=0)
        jac = jac.copy()
        jac[:, sphere] = proj @ jac[:, sphere]
    jac = jac * chain.weights[None, :, None, None]
    return jac.reshape(len(jac), -1, chain.n)


def solve_postures(chain: ChainSolver, theta0: np.ndarray, group: np.ndarray,
                   base_r: np.ndarray, base_p: np.ndarray, goal: np.ndarray,
                   fixed: np.ndarray, *, max_iter: int, tol: float, prior: float,
                   damping: float, toward: np.ndarray | None = None,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on a batch of postures of one chain, inside the joint limits.

    Minimises ``sum_t w_t^2 |goal_t - p_t(theta)|^2 + mu |theta - standing|^2`` over the
    limit box, ``mu = prior * L^2`` with ``L`` the batch's mean base-to-target distance.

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
        Weight of the posture prior: it picks, among the postures reaching the targets,
        the one closest to standing, so the answer hardly depends on the starting point
        and redundant joints (knee swivel, how the spine shares a bend) stay natural.
    damping : float
        Initial Levenberg damping, relative to ``L^2``.

    Returns
    -------
    theta : array of shape (B, n), radians, inside the limits
    error : array of shape (B, T), file unit
        Distance of each target from its goal.
    iterations : int array of shape (B,)
    """
    lower, upper = chain.lower[group], chain.upper[group]
    standing = chain.standing[group] if toward is None else toward
    radius, pulled = chain.radius[group], chain.pulled[group] * prior
    theta = _cap_swing(chain, np.clip(theta0, lower, upper))
    b = len(theta)
    scale = float(np.mean(np.sum((goal - base_p[:, None, :]) ** 2, axis=-1))) + 1e-12
    lam = np.full(b, damping * scale)
    pos, _, _ = _chain_fk(chain, theta, group, base_r, base_p, fixed, jacobian=False)
    res, _ = _residual(chain, pos, goal, radius)
    cost = np.einsum("bi,bi->b", res, res)
    iterations = np.zeros(b, dtype=np.int64)
    m = res.shape[1]
    eye_m = np.eye(m)
    step_tol = _STEP_TOL  # radians: the prior's pull has settled
    accept = (tol * float(chain.weights.min())) ** 2
    active = np.arange(b)
    # target positions and Jacobian at the current angles, kept from the accepted trial
    cache_pos, cache_jac, _ = _chain_fk(chain, theta, group, base_r, base_p, fixed,
                                        jacobian=True)
    for _ in range(max_iter):
        if active.size == 0:
            break
        th, g = theta[active], group[active]
        pos_a, jac = cache_pos[active], cache_jac[active]
        r, proj = _residual(chain, pos_a, goal[active], radius[active])
        jac = _weighted_jacobian(chain, jac, proj, radius[active])
        grad = np.einsum("bij,bi->bj", jac, r)
        pull_to = pulled[active] * (standing[active] - th)
        # freeze the angles at a limit that the targets push further out; the prior
        # never pulls an angle into its limit
        at_low, at_high = th <= lower[active] + 1e-12, th >= upper[active] - 1e-12
        free = ~((at_low & (grad < 0)) | (at_high & (grad > 0)))
        jac = jac * free[:, None, :]
        pull_to = np.where((at_low & (pull_to < 0)) | (at_high & (pull_to > 0)) | ~free, 0.0,
                           pull_to)
        jjt = np.einsum("bij,bkj->bik", jac, jac)
        # damped least squares for the targets, plus the prior's pull projected onto
        # the null space of the targets (Liegeois 1977): it never disturbs them
        task = np.linalg.solve(jjt + lam[active, None, None] * eye_m, r[..., None])[..., 0]
        pull = np.einsum("bij,bj->bi", jac, pull_to)
        pull = np.linalg.solve(jjt + _MIN_DAMPING * scale * eye_m, pull[..., None])[..., 0]
        step = np.einsum("bij,bi->bj", jac, task - pull) + pull_to
        trial = _cap_swing(chain, np.clip(th + step, lower[active], upper[active]))
        pos_t, jac_t, _ = _chain_fk(chain, trial, g, base_r[active], base_p[active],
                                    fixed[active], jacobian=True)
        res_t, _ = _residual(chain, pos_t, goal[active], radius[active])
        cost_t = np.einsum("bi,bi->b", res_t, res_t)
        better = (cost_t <= cost[active]) | (cost_t <= accept)
        iterations[active] += 1
        good = active[better]
        theta[good], res[good], cost[good] = trial[better], res_t[better], cost_t[better]
        cache_pos[good], cache_jac[good] = pos_t[better], jac_t[better]
        lam[good] = np.maximum(lam[good] * 0.2, _MIN_DAMPING * scale)
        lam[active[~better]] *= 10.0
        moved = np.max(np.abs(trial - th), axis=1)
        done = ((better & (moved < step_tol) & (cost[active] <= accept))
                | (lam[active] > 1e6 * scale))
        active = active[~done]
    res, _ = _residual(chain, cache_pos, goal, radius)
    error = np.linalg.norm(res.reshape(cache_pos.shape), axis=-1) / chain.weights
    return theta, error, iterations


def _cap_swing(chain: ChainSolver, theta: np.ndarray) -> np.ndarray:
    """Shorten swings longer than :data:`_MAX_SWING` (in place; returns ``theta``).

    The limit box on ``(x, z)`` has corners beyond a half turn, where the swing-twist
    angles of a rotation stop being unique; capping the swing keeps every output
    posture's angles the ones the box checked. The cap moves the swing towards zero
    along its own direction, so it never leaves the box (which contains zero).
    """
    for s, axes in enumerate(chain.dof_axes):
        if 0 in axes and 1 in axes:
            cols = [chain.slices[s].start + axes.index(0), chain.slices[s].start + axes.index(1)]
            swing = theta[:, cols]
            norm = np.linalg.norm(swing, axis=1, keepdims=True)
            theta[:, cols] = swing * np.minimum(1.0, _MAX_SWING / np.maximum(norm, 1e-12))
    return theta


def deviations_of(chain: ChainSolver, theta: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Deviation rotations (B, S, 3, 3) of a chain's angles (B, n)."""
    out = np.empty((len(theta), len(chain.slices), 3, 3))
    for s, sl in enumerate(chain.slices):
        full = np.zeros((len(theta), 3))
        full[:, list(chain.dof_axes[s])] = theta[:, sl]
        swing = rotation_exp(np.stack([full[:, 0], np.zeros(len(full)), full[:, 1]], axis=-1))
        out[:, s] = swing @ _rot_y(full[:, 2])
    del group
    return out


def _pelvis_frame_fk(model: BodyModel, local: np.ndarray,
                     joints: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations and positions (B, J, ...) in the pelvis frame of ``joints``
    (pelvis descendants, parents first); other entries are left as identity / zero."""
    b = local.shape[0]
    n = model.skeleton.n_joints
    rot = np.tile(np.eye(3), (b, n, 1, 1))
    pos = np.zeros((b, n, 3))
    parents, offsets = model.skeleton.parents, model.skeleton.offsets
    for j in joints:
        p = parents[j]
        pos[:, j] = pos[:, p] + rot[:, p] @ offsets[j]
        rot[:, j] = rot[:, p] @ local[:, j]
    return rot, pos


def _descendants(model: BodyModel) -> tuple[int, ...]:
    parents = model.skeleton.parents
    inside = np.zeros(model.skeleton.n_joints, dtype=bool)
    inside[model.pelvis] = True
    for j in range(model.pelvis + 1, model.skeleton.n_joints):
        inside[j] = inside[parents[j]]
    inside[model.pelvis] = False
    return tuple(int(j) for j in np.flatnonzero(inside))


@dataclass(frozen=True)
class PostureSolution:
    """Output of :func:`solve_in_pelvis_frame`.

    Parameters
    ----------
    local : array of shape (F, J, 3, 3)
        BVH local rotations of every joint below the pelvis (the pelvis and its ancestors
        keep ``fixed``: the caller places the pelvis).
    errors : dict of str to array of shape (F,), file unit
        Distance of each target from its goal.
    iterations : int array of shape (F,)
        LM iterations, summed over the chains.
    angles : dict of str to array of shape (F, n), radians
        The swing-twist angles of each chain, inside its limits.
    """

    local: np.ndarray
    errors: dict[str, np.ndarray]
    iterations: np.ndarray
    angles: dict[str, np.ndarray]


def _spec_paths(chain: ChainSolver) -> list[int]:
    return [int(np.flatnonzero(chain.path_spec == s)[0]) for s in range(len(chain.slices))]


@dataclass(eq=False)
class _State:
    """Arrays that the segment sweeps and the repair pass fill in."""

    model: BodyModel
    solvers: list[ChainSolver]
    below: tuple[int, ...]
    targets: dict[str, np.ndarray]
    local: np.ndarray
    theta: list[np.ndarray]
    errors: dict[str, np.ndarray]
    iterations: np.ndarray
    initial: dict[str, np.ndarray] | None
    options: dict


def _solve_frames(state: _State, frames: np.ndarray, *, cold: bool, max_iter: int,
                  chains: tuple[int, ...] | None = None) -> None:
    """Solve the given chains (indices into ``state.solvers``; default all) for a batch of
    frames, warm-started from each frame's predecessor unless ``cold``."""
    model = state.model
    chains = tuple(range(len(state.solvers))) if chains is None else chains
    block = state.local[frames]
    if not cold:  # the joints solved here (and so the torso's clavicles) start as before
        moved = _controlled_mask(state, chains)
        block[:, moved] = state.local[frames - 1][:, moved]
    size = len(frames)
    for c, chain in enumerate(state.solvers):
        if c not in chains:
            continue
        glob_r, glob_p = _pelvis_frame_fk(model, block, state.below)
        groups = len(chain.names)
        group = np.repeat(np.arange(groups), size)
        base_r = np.concatenate([glob_r[:, chain.bases[g]] for g in range(groups)])
        base_p = np.concatenate([glob_p[:, chain.bases[g]] for g in range(groups)])
        goal = np.concatenate([np.stack([state.targets[_SPHERES.get(t, t)][frames]
                                         for t in chain.targets[g]], 1)
                               for g in range(groups)])
        path_fixed = np.concatenate([block[:, chain.paths[g]] for g in range(groups)])
        if cold and state.initial is not None:
            theta0 = np.concatenate([np.repeat(state.initial[name][None], size, axis=0)
                                     for name in chain.names])
        elif cold:
            theta0 = chain.standing[group]
        else:
            theta0 = np.concatenate([state.theta[c][frames - 1, g] for g in range(groups)])
        # the prior pulls a warm-started posture mostly towards its predecessor (least
        # joint velocity, so redundant joints do not jitter), a little towards standing
        toward = None if cold else theta0 + _STANDING_SHARE * (chain.standing[group] - theta0)
        th, err, its = solve_postures(chain, theta0, group, base_r, base_p, goal, path_fixed,
                                      max_iter=max_iter, damping=1e-2 if cold else 1e-4,
                                      toward=toward, **state.options)
        dev = deviations_of(chain, th, group)
        for g in range(groups):
            rows = slice(g * size, (g + 1) * size)
            state.theta[c][frames, g] = th[rows]
            for t, name in enumerate(chain.targets[g]):
                state.errors[name][frames] = err[rows, t]
            state.iterations[frames] += its[rows]
            for s, i in enumerate(_spec_paths(chain)):
                block[:, chain.paths[g, i]] = (chain.frames[g, i] @ dev[rows, s]
                                               @ chain.axes_t[g, i])
    state.local[frames] = block


def _controlled_mask(state: _State, chains: tuple[int, ...]) -> np.ndarray:
    """True for the joints the given chains move, shape (J,)."""
    mask = np.zeros(state.model.skeleton.n_joints, dtype=bool)
    for c in chains:
        chain = state.solvers[c]
        for g in range(len(chain.names)):
            mask[chain.paths[g, _spec_paths(chain)]] = True
    return mask


def _repair(state: _State, threshold: float, *, max_iter: int) -> None:
    """Re-solve, in time order, every frame a chain missed by more than ``threshold``,
    warm-started from the frame before.

    A segment's first frame starts from the standing guess, and for a posture far from
    standing LM can settle in a wrong branch (an upper arm twisted the other way round,
    pinned at its limits) that the rest of the segment inherits. The frame before the
    segment is (nearly always) right and close, so starting from it finds the right
    branch; a repaired frame then warm-starts the next one. A new solution is kept only
    where it lowers the error.
    """
    for c, chain in enumerate(state.solvers):
        names = [t for names in chain.targets for t in names]
        worst = np.max([state.errors[t] for t in names], axis=0)
        for f in np.flatnonzero(worst > threshold):
            if f == 0:
                continue
            saved = (state.local[f].copy(), [th[f].copy() for th in state.theta],
                     {t: e[f] for t, e in state.errors.items()})
            later = tuple(range(c, len(state.solvers)) if c == 0 else (c,))
            _solve_frames(state, np.array([f]), cold=False, max_iter=max_iter, chains=later)
            if max(state.errors[t][f] for t in names) >= worst[f]:
                state.local[f] = saved[0]
                for th, old in zip(state.theta, saved[1], strict=True):
                    th[f] = old
                for t, value in saved[2].items():
                    state.errors[t][f] = value


def solve_in_pelvis_frame(model: BodyModel, targets: dict[str, np.ndarray], *,
                          fixed: np.ndarray, segment: int, max_iter: int, first_iter: int,
                          tol: float, prior: float, repair: float,
                          initial: dict[str, np.ndarray] | None = None) -> PostureSolution:
    """Solve every chain over all frames, each posture warm-started from the previous one.

    Parameters
    ----------
    model : BodyModel
    targets : dict of str to array of shape (F, 3), file unit
        Every target of :data:`TARGET_WEIGHTS`, in the pelvis's local frame.
    fixed : array of shape (J, 3, 3)
        Local rotations of the joints no chain moves.
    segment : int
        Frames per segment (see Notes).
    max_iter, first_iter : int
        LM iterations at most for a warm-started posture, and for a segment's first one.
    tol : float, file unit
        Target distance and step size at which a posture is done.
    prior : float
        Gain of the standing-posture prior (:func:`solve_postures`).
    repair : float, file unit
        Frames a chain misses by more than this are solved again, in time order,
        warm-started from the frame before (:func:`_repair`).
    initial : dict of str to array of shape (n,), optional
        Angles of each chain that start every segment (default: the standing guess).

    Notes
    -----
    The recording is cut into segments of ``segment`` frames, solved side by side: first
    the first frame of every segment, from the standing posture, then the second frame of
    every segment, each warm-started from the solution of the frame before it, and so on.
    That is ``segment`` batched solves of ``F / segment`` postures each, every posture
    but a segment's first started from its predecessor. Thanks to the posture prior a
    segment's first frame converges to (nearly) the same posture a warm start would have
    given, so segment joins do not show.
    """
    solvers = chain_solvers(model)
    n_frames = len(next(iter(targets.values())))
    state = _State(
        model=model, solvers=solvers, below=_descendants(model), targets=targets,
        local=np.broadcast_to(fixed, (n_frames,) + fixed.shape).copy(),
        theta=[np.empty((n_frames, len(c.names), c.n)) for c in solvers],
        errors={t: np.empty(n_frames) for c in solvers for names in c.targets for t in names},
        iterations=np.zeros(n_frames, dtype=np.int64), initial=initial,
        options=dict(tol=tol, prior=prior))
    starts = np.arange(0, n_frames, max(1, segment))
    for step in range(max(1, segment)):
        frames = starts + step
        frames = frames[frames < n_frames]
        if frames.size:
            _solve_frames(state, frames, cold=step == 0,
                          max_iter=first_iter if step == 0 else max_iter)
    _repair(state, repair, max_iter=first_iter)
    errors = {t: e for t, e in state.errors.items() if t in TARGET_ROLES}
    angles = {name: state.theta[c][:, g] for c, chain in enumerate(solvers)
              for g, name in enumerate(chain.names)}
    local, iterations = state.local, state.iterations
    return PostureSolution(local=local, errors=errors, iterations=iterations, angles=angles)


# --------------------------------------------------------------------------- public API
@dataclass(frozen=True, eq=False)
class IKResult:
    """A full-body motion solved from trajectories.

    Parameters
    ----------
    motion : Motion
        On the input skeleton, writable as BVH.
    errors : dict of str to array of shape (F,), file unit
        Per frame, the distance of each target (``head``, ``hand_*``, ``elbow_*``,
        ``foot_*``) from its goal.
    iterations : int array of shape (F,)
        LM iterations per frame, summed over the chains.
    angles : dict of str to array of shape (F, n), radians
        Each chain's swing-twist angles, inside the joint limits.
    model : BodyModel
        Frames, neutral posture and limits used.
    seconds : float
        Wall time of the solve.
    """

    motion: Motion
    errors: dict[str, np.ndarray]
    iterations: np.ndarray
    angles: dict[str, np.ndarray]
    model: BodyModel
    seconds: float

    @property
    def frames_per_second(self) -> float:
        return self.motion.n_frames / max(self.seconds, 1e-12)


def _check_solver_options(segment: int | None, max_iter: int, first_iter: int,
                          tol: float | None, prior: float) -> None:
    if segment is not None and (not isinstance(segment, int | np.integer) or segment < 1):
        raise ValueError(f"`segment` must be a positive integer or None, got {segment!r}")
    for name, value in (("max_iter", max_iter), ("first_iter", first_iter)):
        if not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"`{name}` must be a positive integer, got {value!r}")
    if tol is not None and not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"`tol` must be a positive number or None, got {tol!r}")
    if not (np.isfinite(prior) and 0 <= prior <= 1):
        raise ValueError(f"`prior` must be in [0, 1], got {prior!r}")


def _leg_length(model: BodyModel) -> float:
    offsets = model.skeleton.offsets
    return float(sum(np.linalg.norm(offsets[model.roles[r]]) for r in ("knee_l", "ankle_l")))


def _place_pelvis(model: BodyModel, local: np.ndarray, positions: np.ndarray,
                  rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Set the pelvis's local rotation in ``local`` (in place) so its world frame is
    ``rotations`` (F, 3, 3) at ``positions`` (F, 3); return the root positions and the
    translations for :func:`motion_from_local_rotations`."""
    skeleton, pelvis = model.skeleton, model.pelvis
    chain = [pelvis]
    while skeleton.parents[chain[-1]] >= 0:
        chain.append(int(skeleton.parents[chain[-1]]))
    above = chain[1:][::-1]  # the pelvis's ancestors, root first: kept at rest
    rest = np.zeros(3)
    parent_rot = np.eye(3)
    for j in above:
        rest = rest + parent_rot @ skeleton.offsets[j]
        parent_rot = parent_rot @ local[0, j]
    n_frames = len(positions)
    local[:, pelvis] = parent_rot.T @ rotations
    if pelvis == 0:
        return positions, None
    translations = np.broadcast_to(skeleton.offsets, (n_frames,) + skeleton.offsets.shape).copy()
    root = np.broadcast_to(skeleton.offsets[0], (n_frames, 3)).copy()
    if any(c.endswith("position") for c in skeleton.channels[pelvis]):
        translations[:, pelvis] = (positions - rest) @ parent_rot
    else:  # move the whole skeleton by its root instead
        root = root + positions - (rest + parent_rot @ skeleton.offsets[pelvis])
    return root, translations


def solve_ik(trajectories: Trajectories, skeleton: Skeleton, chain_map: ChainMap | None = None,
             *, limits: dict | str | None = None, reference: np.ndarray | None = None,
             initial: np.ndarray | None = None, segment: int | None = None,
             max_iter: int = 30, first_iter: int = 100, tol: float | None = None,
             prior: float = 0.5) -> IKResult:
    """Full-body motion from target trajectories, one IK controller per chain.

    Parameters
    ----------
    trajectories : Trajectories
        Head, hand, elbow and foot targets and the pelvis's world position and
        orientation (:func:`synthesis.trajectories.extract_trajectories`, or generated).
    skeleton : Skeleton
        The body to animate; its rest offsets fix the bone lengths.
    chain_map : ChainMap, optional
        Detected from the joint names if None.
    limits : dict or path, optional
        Joint degrees of freedom and limits (default: the packaged data file).
    reference : array of shape (J, 3, 3), optional
        Local rotations of a standing posture that fixes the twist zeros
        (:func:`synthesis.chains.body_model`); needed when the rest pose is not standing.
    initial : array of shape (J, 3, 3), optional
        Local rotations of a starting posture: its joints outside the chains are kept in
        every frame (default: the neutral posture) and its chain angles, clipped to the
        limits, start each segment instead of the standing guess.
    segment : int, optional
        Frames per warm-started run (:func:`solve_in_pelvis_frame`); default
        ``clip(F // 64, 2, 16)``, so each batched solve holds at least ~64 postures.
    max_iter, first_iter : int
        LM iterations at most per warm-started posture and per segment start.
    tol : float, optional, file unit
        Target distance at which a posture is done; default 1e-4 leg lengths.
    prior : float
        Gain of the standing-posture prior in the null space of the targets (0 to 1).

    Returns
    -------
    IKResult
    """
    if not isinstance(trajectories, Trajectories):
        raise TypeError(f"`trajectories` must be Trajectories, got {type(trajectories).__name__}")
    _check_solver_options(segment, max_iter, first_iter, tol, prior)
    chain_map = detect_chain_map(skeleton) if chain_map is None else chain_map
    model = body_model(skeleton, chain_map, limits=limits, reference=reference)
    n_frames = trajectories.n_frames
    if initial is not None:
        initial = np.asarray(initial, dtype=np.float64)
        if initial.shape != (skeleton.n_joints, 3, 3):
            raise ValueError(f"`initial` must have shape ({skeleton.n_joints}, 3, 3), "
                             f"got {initial.shape}")
    fixed = model.neutral.copy() if initial is None else initial.copy()
    start = time.perf_counter()
    root_r = np.asarray(trajectories.root_rotations, dtype=np.float64)
    frame_r = np.asarray(trajectories.frame_rotations, dtype=np.float64)
    to_pelvis = np.swapaxes(root_r, -1, -2) @ frame_r  # pelvis <- target frame
    targets = {name: np.einsum("fij,fj->fi", to_pelvis, trajectories.targets[name])
               for name in TARGET_ROLES}
    if segment is None:
        segment = int(np.clip(n_frames // 64, 2, 16))
    solution = solve_in_pelvis_frame(
        model, targets, fixed=fixed, segment=segment, max_iter=max_iter,
        first_iter=first_iter, tol=1e-4 * _leg_length(model) if tol is None else tol,
        prior=prior, repair=5e-3 * _leg_length(model),
        initial=None if initial is None else _chain_angles(model, initial))
    local = solution.local
    root, translations = _place_pelvis(model, local, trajectories.root_positions, root_r)
    motion = motion_from_local_rotations(skeleton, local, root, trajectories.frame_time,
                                         translations=translations)
    seconds = time.perf_counter() - start
    return IKResult(motion=motion, errors=solution.errors, iterations=solution.iterations,
                    angles=solution.angles, model=model, seconds=seconds)


def _chain_angles(model: BodyModel, rotations: np.ndarray) -> dict[str, np.ndarray]:
    """Angles (n,) of each chain in a posture (J, 3, 3), in the solvers' layout."""
    angles = joint_angles(model, rotations[None])
    out = {}
    for name, specs in model.chains.items():
        out[name] = np.concatenate([angles[s.role][0, [DOF_NAMES.index(d) for d in s.dofs]]
                                    for s in specs])
    return out


def _summary(errors: np.ndarray) -> dict[str, float]:
    return {"mean": float(np.mean(errors)), "p99": float(np.percentile(errors, 99)),
            "max": float(np.max(errors))}


def reconstruction_report(original: Motion, reconstructed: Motion,
                          chain_map: ChainMap) -> dict:
    """Joint-position errors of a reconstruction against the original motion.

    Parameters
    ----------
    original, reconstructed : Motion
        Same skeleton and frame count.
    chain_map : ChainMap

    Returns
    -------
    dict
        ``targets``: ``{name: {mean, p99, max}}`` world distance in the file unit for
        ``pelvis`` and every IK target; ``joints``: the same for every joint by name.
    """
    if original.n_frames != reconstructed.n_frames:
        raise ValueError("`original` and `reconstructed` differ in frame count")
    a, b = forward_kinematics(original), forward_kinematics(reconstructed)
    dist = np.linalg.norm(a - b, axis=-1)
    targets = {"pelvis": _summary(dist[:, chain_map["pelvis"]])}
    targets.update({name: _summary(dist[:, chain_map[role]])
                    for name, role in TARGET_ROLES.items()})
    joints = {name: _summary(dist[:, j]) for j, name in enumerate(original.skeleton.names)}
    return {"targets": targets, "joints": joints}


def reconstruct(motion: Motion, *, chain_map: ChainMap | None = None,
                limits: dict | str | None = None, **options) -> tuple[Motion, dict]:
    """IK reconstruction of a motion from its own trajectories, with the error report.

    The twist zeros come from the motion's most upright frame
    (:func:`synthesis.chains.standing_frame`) when the rest pose is not standing.

    Parameters
    ----------
    motion : Motion
    chain_map : ChainMap, optional
    limits : dict or path, optional
    **options
        Passed to :func:`solve_ik` (``segment``, ``max_iter``, ``tol``, ...).

    Returns
    -------
    motion : Motion
        The reconstruction, same skeleton.
    report : dict
        :func:`reconstruction_report` plus ``n_frames``, ``frames_per_second`` (of the
        IK solve), ``seconds``, ``iterations_mean``, ``segment_starts_cold``.
    """
    if not isinstance(motion, Motion):
        raise TypeError(f"`motion` must be a Motion, got {type(motion).__name__}")
    chain_map = detect_chain_map(motion.skeleton) if chain_map is None else chain_map
    trajectories = extract_trajectories(motion, chain_map)
    rotations = local_transforms(motion)[0]
    try:
        body_model(motion.skeleton, chain_map, limits=limits)
        reference = None
    except ValueError:  # a rest pose that is not standing: use the recording's own
        reference = rotations[standing_frame(motion.skeleton, chain_map, rotations)]
    result = solve_ik(trajectories, motion.skeleton, chain_map, limits=limits,
                      reference=reference, **options)
    report = reconstruction_report(motion, result.motion, chain_map)
    report.update(n_frames=motion.n_frames, frames_per_second=result.frames_per_second,
                  seconds=result.seconds, iterations_mean=float(result.iterations.mean()))
    return result.motion, report
