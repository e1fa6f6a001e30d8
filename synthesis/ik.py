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

from dataclasses import dataclass

import numpy as np

from synthesis.chains import (
    DOF_NAMES,
    BodyModel,
    JointSpec,
    deviation_from_angles,
    left_jacobian,
    rotation_exp,
)

__all__ = ["TARGET_WEIGHTS", "ChainSolver", "PostureSolution", "chain_solvers", "solve_postures",
           "solve_in_pelvis_frame"]

# Targets of each chain and their weights: the hand is the arm's primary task, the elbow
# a secondary one (both are reached exactly when they are consistent, as in a recording).
TARGET_WEIGHTS = {
    "torso": {"head": 1.0},
    "leg_l": {"foot_l": 1.0},
    "leg_r": {"foot_r": 1.0},
    "arm_l": {"hand_l": 1.0, "elbow_l": 0.5},
    "arm_r": {"hand_r": 1.0, "elbow_r": 0.5},
}
# Starting angles of the first frame (degrees, left side): standing with the arms down,
# knees and elbows slightly bent so the first steps bend them the right way.
_STANDING_GUESS = {"shoulder": {"z": -75.0}, "elbow": {"x": 15.0}, "knee": {"x": -10.0},
                   "hip": {"x": 5.0}}


@dataclass(frozen=True, eq=False)
class ChainSolver:
    """The kinematics of one chain, precomputed for batched solving.

    Parameters
    ----------
    name : str
        One of ``torso, leg_l, leg_r, arm_l, arm_r``.
    specs : tuple of JointSpec
        Controlled joints, root to tip.
    base : int
        Skeleton joint whose global frame carries the chain (parent of the first path
        joint).
    path : tuple of int
        Skeleton joints from the base's child to the targets, parents first.
    path_parent : int array of shape (P,)
        Position in ``path`` of each joint's parent, ``-1`` for the base.
    path_spec : int array of shape (P,)
        Position in ``specs`` of each path joint, ``-1`` for a joint the chain does not move.
    targets : tuple of str
        Target names; ``target_path`` their joints' positions in ``path``, ``weights`` (T,).
    slices : tuple of slice
        Columns of each spec in the chain's angle vector (length ``n``).
    lower, upper : arrays of shape (n,), radians
    moves : array of shape (len(specs), T)
        1.0 where a controlled joint moves a target.
    """

    name: str
    specs: tuple[JointSpec, ...]
    base: int
    path: tuple[int, ...]
    path_parent: np.ndarray
    path_spec: np.ndarray
    targets: tuple[str, ...]
    target_path: np.ndarray
    weights: np.ndarray
    slices: tuple[slice, ...]
    lower: np.ndarray
    upper: np.ndarray
    moves: np.ndarray

    @property
    def n(self) -> int:
        return int(self.lower.size)

    def start(self) -> np.ndarray:
        """Standing guess for the first frame, shape (n,), radians, inside the limits."""
        theta = np.zeros(self.n)
        for spec, sl in zip(self.specs, self.slices, strict=True):
            guess = _STANDING_GUESS.get(spec.kind, {})
            for k, dof in enumerate(spec.dofs):
                value = np.radians(guess.get(dof, 0.0))
                theta[sl.start + k] = -value if spec.role.endswith("_r") and dof != "x" else value
        return np.clip(theta, self.lower, self.upper)


def chain_solvers(model: BodyModel) -> dict[str, ChainSolver]:
    """Precompute the :class:`ChainSolver` of each chain of ``model``."""
    skeleton = model.skeleton
    out = {}
    for name, specs in model.chains.items():
        target_joints = [model.roles[t] for t in TARGET_WEIGHTS[name]]
        base = int(skeleton.parents[specs[0].joint])
        members: set[int] = set()
        for t in target_joints:
            j = t
            while j != base:
                if j < 0:
                    raise ValueError(f"target joint {skeleton.names[t]!r} is not below the "
                                     f"chain {name!r}")
                members.add(j)
                j = int(skeleton.parents[j])
        path = tuple(sorted(members))  # parents precede children in a skeleton
        pos = {j: i for i, j in enumerate(path)}
        spec_pos = {spec.joint: i for i, spec in enumerate(specs)}
        path_parent = np.array([pos.get(int(skeleton.parents[j]), -1) for j in path])
        target_path = np.array([pos[t] for t in target_joints])
        sizes = [len(spec.dofs) for spec in specs]
        starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        out[name] = ChainSolver(
            name=name, specs=specs, base=base, path=path,
            path_parent=path_parent,
            path_spec=np.array([spec_pos.get(j, -1) for j in path]),
            targets=tuple(TARGET_WEIGHTS[name]),
            target_path=target_path,
            weights=np.array(list(TARGET_WEIGHTS[name].values())),
            slices=tuple(slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:],
                                                               strict=True)),
            lower=np.concatenate([s.lower for s in specs]),
            upper=np.concatenate([s.upper for s in specs]),
            moves=np.array([_moves(path, path_parent, target_path, spec.joint)
                            for spec in specs]),
        )
    return out


# --------------------------------------------------------------------------- kinematics
def _chain_fk(model: BodyModel, chain: ChainSolver, theta: np.ndarray, base_r: np.ndarray,
              base_p: np.ndarray, fixed: np.ndarray) -> tuple[np.ndarray, list, np.ndarray]:
    """Positions of a chain's path joints and what the Jacobian needs.

    theta (B, n), base_r (B, 3, 3), base_p (B, 3), fixed (B, P, 3, 3) local rotations of the
    path joints the chain does not move. Returns positions (B, P, 3), per spec
    ``(frame F = G_parent N A, swing matrix exp(s), swing vector s)``, and the deviations
    (B, len(specs), 3, 3).
    """
    offsets = model.skeleton.offsets
    n_path = len(chain.path)
    rot = [None] * n_path
    pos = np.empty((theta.shape[0], n_path, 3))
    per_spec: list = [None] * len(chain.specs)
    devs = np.empty((theta.shape[0], len(chain.specs), 3, 3))
    for i, j in enumerate(chain.path):
        k = chain.path_parent[i]
        parent_r = base_r if k < 0 else rot[k]
        parent_p = base_p if k < 0 else pos[:, k]
        pos[:, i] = parent_p + parent_r @ offsets[j]
        s = chain.path_spec[i]
        if s < 0:
            rot[i] = parent_r @ fixed[:, i]
            continue
        spec = chain.specs[s]
        angles = theta[:, chain.slices[s]]
        full = np.zeros((theta.shape[0], 3))
        for c, dof in enumerate(spec.dofs):
            full[:, DOF_NAMES.index(dof)] = angles[:, c]
        swing_vec = np.stack([full[:, 0], np.zeros(len(full)), full[:, 1]], axis=-1)
        swing = rotation_exp(swing_vec)
        dev = swing if "twist" not in spec.dofs else deviation_from_angles(angles, spec.dofs)
        frame = parent_r @ (model.neutral[j] @ model.axes[j])
        rot[i] = frame @ dev @ model.axes[j].T
        per_spec[s] = (frame, swing, swing_vec)
        devs[:, s] = dev
    return pos, per_spec, devs


def _jacobian(chain: ChainSolver, pos: np.ndarray, per_spec: list) -> np.ndarray:
    """Weighted position Jacobian, shape (B, 3 T, n)."""
    b = pos.shape[0]
    target_pos = pos[:, chain.target_path]  # (B, T, 3)
    jac = np.zeros((b, len(chain.targets), 3, chain.n))
    path_index = {j: i for i, j in enumerate(chain.path)}
    for s, spec in enumerate(chain.specs):
        frame, swing, swing_vec = per_spec[s]
        axes = []
        if "x" in spec.dofs or "z" in spec.dofs:
            jl = frame @ left_jacobian(swing_vec)
            axes += [jl[:, :, _SWING_AXIS[d]] for d in spec.dofs if d != "twist"]
        if "twist" in spec.dofs:
            axes.append((frame @ swing)[:, :, 1])
        lever = target_pos - pos[:, path_index[spec.joint]][:, None, :]  # (B, T, 3)
        below = chain.moves[s]
        for c, omega in enumerate(axes):
            col = chain.slices[s].start + c
            jac[:, :, :, col] = np.cross(omega[:, None, :], lever) * below[None, :, None]
    jac *= chain.weights[None, :, None, None]
    return jac.reshape(b, -1, chain.n)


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


# --------------------------------------------------------------------------- solver
def _residual(chain: ChainSolver, pos: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Weighted residual (B, 3 T) of target positions (B, T, 3)."""
    diff = (targets - pos[:, chain.target_path]) * chain.weights[None, :, None]
    return diff.reshape(len(pos), -1)


def solve_postures(model: BodyModel, chain: ChainSolver, theta0: np.ndarray,
                   base_r: np.ndarray, base_p: np.ndarray, targets: np.ndarray,
                   fixed: np.ndarray, *, max_iter: int, tol: float,
                   damping: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on a batch of postures of one chain, inside the joint limits.

    Parameters
    ----------
    model : BodyModel
    chain : ChainSolver
    theta0 : array of shape (B, n), radians
        Starting angles (the warm start), inside the limits.
    base_r, base_p : arrays of shape (B, 3, 3) and (B, 3)
        Global frame of the chain's base joint (pelvis frame, file unit).
    targets : array of shape (B, T, 3), file unit
        Target positions in the same frame, in the order of ``chain.targets``.
    fixed : array of shape (B, P, 3, 3)
        Local rotations of the path joints the chain does not move.
    max_iter : int
        Iterations at most.
    tol : float, file unit
        A posture is done when every target is within ``tol``.
    damping : float
        Initial damping, relative to the squared length scale of the chain.

    Returns
    -------
    theta : array of shape (B, n), radians
    error : array of shape (B, T), file unit
        Distance of each target from its goal.
    iterations : int array of shape (B,)
    """
    theta = np.clip(theta0, chain.lower, chain.upper).copy()
    b = len(theta)
    pos, per_spec, _ = _chain_fk(model, chain, theta, base_r, base_p, fixed)
    res = _residual(chain, pos, targets)
    cost = np.einsum("bi,bi->b", res, res)
    scale = float(np.mean(np.linalg.norm(targets - base_p[:, None, :], axis=-1))) ** 2 + 1e-12
    lam = np.full(b, damping * scale)
    iterations = np.zeros(b, dtype=np.int64)
    goal = (tol * float(chain.weights.min())) ** 2
    active = np.flatnonzero(cost > goal)
    for _ in range(max_iter):
        if active.size == 0:
            break
        th = theta[active]
        pos_a, spec_a, _ = _chain_fk(model, chain, th, base_r[active], base_p[active],
                                     fixed[active])
        jac = _jacobian(chain, pos_a, spec_a)
        grad = np.einsum("bij,bi->bj", jac, res[active])
        # freeze the angles at a limit that the gradient pushes outwards
        free = ~(((th <= chain.lower + 1e-12) & (grad < 0))
                 | ((th >= chain.upper - 1e-12) & (grad > 0)))
        jac = jac * free[:, None, :]
        hess = np.einsum("bij,bik->bjk", jac, jac)
        hess[:, np.arange(chain.n), np.arange(chain.n)] += lam[active, None]
        step = np.linalg.solve(hess, (grad * free)[..., None])[..., 0]
        trial = np.clip(th + step, chain.lower, chain.upper)
        pos_t, _, _ = _chain_fk(model, chain, trial, base_r[active], base_p[active],
                                fixed[active])
        res_t = _residual(chain, pos_t, targets[active])
        cost_t = np.einsum("bi,bi->b", res_t, res_t)
        better = cost_t < cost[active]
        iterations[active] += 1
        good = active[better]
        theta[good], res[good], cost[good] = trial[better], res_t[better], cost_t[better]
        lam[good] *= 0.3
        lam[active[~better]] *= 5.0
        # a posture is done within tol, or once its damping has blown up (no step lowers
        # the residual any more: a limit or an unreachable target)
        active = active[(cost[active] > goal) & (lam[active] < 1e8 * scale)]
    pos, _, _ = _chain_fk(model, chain, theta, base_r, base_p, fixed)
    error = np.linalg.norm(pos[:, chain.target_path] - targets, axis=-1)
    return theta, error, iterations



def deviations_of(chain: ChainSolver, theta: np.ndarray) -> np.ndarray:
    """Deviation rotations (B, len(specs), 3, 3) of a chain's angles (B, n)."""
    return np.stack([deviation_from_angles(theta[:, sl], spec.dofs)
                     for spec, sl in zip(chain.specs, chain.slices, strict=True)], axis=1)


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
        are identity: the caller places the pelvis).
    errors : dict of str to array of shape (F,), file unit
        Distance of each target from its goal.
    iterations : int array of shape (F,)
        LM iterations summed over the chains.
    angles : dict of str to array of shape (F, n), radians
        The swing-twist angles of each chain, inside its limits.
    """

    local: np.ndarray
    errors: dict[str, np.ndarray]
    iterations: np.ndarray
    angles: dict[str, np.ndarray]


_SWING_AXIS = {"x": 0, "z": 2}  # the swing vector is (x, 0, z)
_ORDER = ("torso", "arm_l", "arm_r", "leg_l", "leg_r")  # the arms hang from the torso


def solve_in_pelvis_frame(model: BodyModel, targets: dict[str, np.ndarray], *,
                          fixed: np.ndarray, batch: int, max_iter: int, first_iter: int,
                          tol: float) -> PostureSolution:
    """Solve every chain over all frames, block by block, warm-started.

    Parameters
    ----------
    model : BodyModel
    targets : dict of str to array of shape (F, 3), file unit
        Every target of :data:`TARGET_WEIGHTS`, in the pelvis's local frame.
    fixed : array of shape (J, 3, 3)
        Local rotations of the joints no chain moves.
    batch : int
        Frames per block.
    max_iter, first_iter : int
        LM iterations at most per block, and for the very first frame.
    tol : float, file unit
        Target distance at which a posture is done.
    """
    solvers = chain_solvers(model)
    n_frames = len(next(iter(targets.values())))
    below = _descendants(model)
    theta = {name: np.empty((n_frames, solvers[name].n)) for name in _ORDER}
    errors = {t: np.empty(n_frames) for name in _ORDER for t in solvers[name].targets}
    iterations = np.zeros(n_frames, dtype=np.int64)
    local = np.broadcast_to(fixed, (n_frames,) + fixed.shape).copy()
    warm = {name: solvers[name].start()[None, :] for name in _ORDER}
    starts = [0, 1] + list(range(1 + batch, n_frames, batch)) if n_frames > 1 else [0]
    for k, start in enumerate(starts):
        stop = starts[k + 1] if k + 1 < len(starts) else n_frames
        frames = slice(start, stop)
        size = stop - start
        block_local = local[frames]
        for name in _ORDER:
            chain = solvers[name]
            if name.startswith("arm") or name == "torso" or k == 0:
                glob_r, glob_p = _pelvis_frame_fk(model, block_local, below)
            base_r, base_p = glob_r[:, chain.base], glob_p[:, chain.base]
            goal = np.stack([targets[t][frames] for t in chain.targets], axis=1)
            th, err, its = solve_postures(
                model, chain, np.repeat(warm[name], size, axis=0), base_r, base_p, goal,
                block_local[:, list(chain.path)], max_iter=first_iter if k == 0 else max_iter,
                tol=tol)
            dev = deviations_of(chain, th)
            for s, spec in enumerate(chain.specs):
                j = spec.joint
                block_local[:, j] = (model.neutral[j] @ model.axes[j]) @ dev[:, s] @ model.axes[j].T
            theta[name][frames] = th
            for t, target in enumerate(chain.targets):
                errors[target][frames] = err[:, t]
            iterations[frames] += its
            warm[name] = th[-1:]
        local[frames] = block_local
    return PostureSolution(local=local, errors=errors, iterations=iterations, angles=theta)
