"""The chains of a body as the batched IK solver sees them (:class:`ChainSolver`).

Each chain of :mod:`synthesis.chains` becomes fixed arrays: the path from its base joint
to its targets, the frames and rest offsets along it, the angle layout (which column
holds which joint's swing or twist), the limits, the standing posture and which angles
the posture prior pulls; the two sides of a limb with the same topology share one
solver with a leading group axis. :mod:`synthesis.ik.solver` solves postures on them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synthesis.chains import BodyModel, JointSpec
from synthesis.rotations import DOF_NAMES

__all__ = ["TARGET_ROLES", "TARGET_WEIGHTS", "ChainSolver", "chain_solvers", "sphere_radii"]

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
TARGET_ROLES = {
    "head": "head",
    "hand_l": "hand_l",
    "hand_r": "hand_r",
    "elbow_l": "elbow_l",
    "elbow_r": "elbow_r",
    "foot_l": "ankle_l",
    "foot_r": "ankle_r",
}
# The torso also carries each shoulder joint to an upper arm's length from its elbow
# target: the head alone leaves the chest's turn free, and a chest turned away puts the
# elbow out of the clavicle's short reach. Such a *sphere* target is met anywhere on the
# sphere of that radius around the given centre target.
_SPHERES = {"shoulder_l": "elbow_l", "shoulder_r": "elbow_r"}
_JOINT_ROLES = {**TARGET_ROLES, "shoulder_l": "shoulder_l", "shoulder_r": "shoulder_r"}

# Starting angles of the first frame (degrees, left side): standing with the arms down,
# knees and elbows slightly bent so the first steps bend them the right way.
_STANDING_GUESS = {"shoulder": {"z": -75.0}, "elbow": {"x": 15.0}, "knee": {"x": -10.0}, "hip": {"x": 5.0}}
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
    swing_cols, twist_cols : int arrays of shape (S, 3) and (S,)
        Column of the angle vector holding each joint's swing ``(x, 0, z)`` and twist,
        ``n`` (a zero column appended) where the joint has no such angle.
    col_joint, col_kind : int arrays of shape (n,)
        The controlled joint of each angle and its kind (0 ``x``, 1 ``z``, 2 twist).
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
    swing_cols: np.ndarray
    twist_cols: np.ndarray
    col_joint: np.ndarray
    col_kind: np.ndarray

    @property
    def n(self) -> int:
        return int(self.lower.shape[1])


def _prior_weights(specs: tuple[JointSpec, ...]) -> np.ndarray:
    """1.0 for each angle the posture prior pulls, 0.0 for the others, shape (n,)."""
    return np.array(
        [
            1.0 if dof in _PRIOR_PULLED.get(spec.kind, spec.dofs) else 0.0
            for spec in specs
            for dof in spec.dofs
        ]
    )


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
        specs=specs,
        base=base,
        path=np.array(path),
        path_parent=path_parent,
        path_spec=np.array([spec_pos.get(j, -1) for j in path]),
        targets=tuple(TARGET_WEIGHTS[name]),
        target_path=target_path,
        weights=np.array(list(TARGET_WEIGHTS[name].values())),
        radius=np.array([_sphere_radius(model, t) for t in TARGET_WEIGHTS[name]]),
        dof_axes=tuple(tuple(DOF_NAMES.index(d) for d in sp.dofs) for sp in specs),
        slices=tuple(slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:], strict=True)),
        lower=lower,
        upper=upper,
        standing=_standing(specs, lower, upper),
        pulled=_prior_weights(specs),
        frames=model.neutral[list(path)] @ model.axes[list(path)],
        axes_t=np.swapaxes(model.axes[list(path)], -1, -2),
        offsets=model.skeleton.offsets[list(path)],
        moves=np.array([_moves(path, path_parent, target_path, sp.joint) for sp in specs]),
    )


def _sphere_radius(model: BodyModel, target: str, offsets: np.ndarray | None = None) -> float | np.ndarray:
    """Upper-arm length for a sphere target (distance shoulder to elbow), else 0: at
    rest, or per frame (F,) from bone offsets (F, J, 3)."""
    skeleton = model.skeleton
    offsets = skeleton.offsets if offsets is None else offsets
    if target not in _SPHERES:
        return 0.0 if offsets.ndim == 2 else np.zeros(len(offsets))
    joint, end = model.roles[_JOINT_ROLES[target]], model.roles[_JOINT_ROLES[_SPHERES[target]]]
    length = np.zeros(offsets.shape[:-2] + (3,))
    while end != joint:
        length, end = length + offsets[..., end, :], int(skeleton.parents[end])
    norm = np.linalg.norm(length, axis=-1)
    return float(norm) if norm.ndim == 0 else norm


def sphere_radii(model: BodyModel, chain: ChainSolver, offsets: np.ndarray) -> np.ndarray:
    """Sphere-target radii (F, G, T) of ``chain`` for each frame's bone offsets (F, J, 3)
    (0 for point targets): as :attr:`ChainSolver.radius`, with the bones of each frame."""
    return np.stack(
        [np.stack([_sphere_radius(model, t, offsets) for t in names], axis=-1) for names in chain.targets],
        axis=1,
    )


def _group(parts: list[tuple[str, dict]]) -> ChainSolver:
    first = parts[0][1]
    for _, other in parts[1:]:
        same = (
            len(other["path"]) == len(first["path"])
            and np.array_equal(other["path_parent"], first["path_parent"])
            and np.array_equal(other["path_spec"], first["path_spec"])
            and np.array_equal(other["target_path"], first["target_path"])
            and other["dof_axes"] == first["dof_axes"]
        )
        if not same:
            raise ValueError("the two sides differ in topology")
    stack = {
        key: np.stack([p[key] for _, p in parts])
        for key in ("lower", "upper", "standing", "pulled", "frames", "axes_t", "offsets", "radius")
    }
    return ChainSolver(
        names=tuple(name for name, _ in parts),
        specs=tuple(p["specs"] for _, p in parts),
        bases=np.array([p["base"] for _, p in parts]),
        paths=np.stack([p["path"] for _, p in parts]),
        path_parent=first["path_parent"],
        path_spec=first["path_spec"],
        targets=tuple(p["targets"] for _, p in parts),
        target_path=first["target_path"],
        weights=first["weights"],
        dof_axes=first["dof_axes"],
        slices=first["slices"],
        moves=first["moves"],
        **_angle_columns(first["dof_axes"], first["slices"]),
        **stack,
    )


def _angle_columns(dof_axes: tuple[tuple[int, ...], ...], slices: tuple[slice, ...]) -> dict[str, np.ndarray]:
    """The gather indices of :class:`ChainSolver` (``swing_cols`` ... ``col_kind``)."""
    n = slices[-1].stop
    swing_cols = np.full((len(slices), 3), n)
    twist_cols = np.full(len(slices), n)
    col_joint, col_kind = np.zeros(n, dtype=int), np.zeros(n, dtype=int)
    for s, (axes, sl) in enumerate(zip(dof_axes, slices, strict=True)):
        for c, a in enumerate(axes):
            col = sl.start + c
            col_joint[col], col_kind[col] = s, a
            if a == 2:
                twist_cols[s] = col
            else:
                swing_cols[s, 0 if a == 0 else 2] = col
    return dict(swing_cols=swing_cols, twist_cols=twist_cols, col_joint=col_joint, col_kind=col_kind)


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


def _moves(path: tuple[int, ...], parents: np.ndarray, target_path: np.ndarray, joint: int) -> np.ndarray:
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
