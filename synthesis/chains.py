"""The five kinematic chains of the body, their joints' degrees of freedom and limits.

The chains are those of Figure 3 of Carreno-Medrano, Gibet & Marteau (2018): two legs
(hip to ankle), two arms (clavicle to hand) and the head-torso chain (pelvis to head). The
degrees of freedom and the limits of every joint are *data*, read from
``synthesis/data/joint_limits.json``; this module turns them into a :class:`BodyModel`
for one mapped skeleton.

Joint angles that mean the same on every skeleton
-------------------------------------------------
BVH local rotations depend on each rig's arbitrary local axes (the Bandai rig's rest pose
has every bone along its local X; the CMU and Mixamo rigs are T-poses; the demo actor is a
T-pose with Y-up bones in the legs), so limits cannot be written on the raw channels. Each
mapped joint ``j`` gets instead an *anatomical frame* and a *neutral posture*:

- the **body frame** is read from the rest offsets: ``up`` points from the pelvis to the
  neck, ``left`` from the right to the left hip (made orthogonal to ``up``), and
  ``fwd = left x up``. Directions below are in this frame.
- the **anatomical frame** of joint ``j`` has its ``y`` axis along the bone (towards the
  joint's child, constant in the joint's local coordinates), ``z`` along ``fwd`` made
  orthogonal to the bone (``right`` for bones along ``fwd``), and ``x = y x z``. It is
  built once, in the rest pose, as the constant matrix ``A_j`` (local coordinates).
- the **neutral posture** puts every bone along the direction the data file gives for its
  role (legs and spine straight, arms sideways -- the T-pose, whose shoulder swing stays far
  from the 180 degree singularity of swing-twist angles -- feet forward), the anatomical
  frame rebuilt with the same rule. ``N_j`` is the local rotation of joint ``j`` there.

A posture is then, per joint, the *deviation* ``D_j`` of its anatomical frame from the
neutral one, relative to its parent: the BVH local rotation is
``R_j = N_j @ A_j @ D_j @ A_j.T``. ``D_j`` is written in swing-twist angles
``(x, z, twist)``: ``D = exp([x, 0, z]) @ Ry(twist)``, a swing of the bone by the rotation
vector ``(x, 0, z)`` after a twist about it. ``x`` and ``z`` are the swing components about
the frame's ``x`` and ``z`` axes (for a bone hanging down, ``x`` is flexion-extension in the
sagittal plane and ``z`` abduction-adduction in the frontal plane), ``twist`` is the
rotation about the bone. A joint's ``dofs`` is the subset it may use (a knee or an elbow
only ``x``); its limits are a box on them. Limits are written for the left side and
mirrored for the right (``x`` unchanged, ``z`` and ``twist`` negated), which is exact
because the frame rule is mirror-symmetric.

The rotation algebra (Rodrigues' formula, the SO(3) left Jacobian, the swing-twist
decomposition) is :mod:`synthesis.rotations`; reading a recording's postures in these
angles and against the limits is :mod:`synthesis.postures`. This module is the body
model only.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synthesis.mapping import ChainMap
from synthesis.rotations import DOF_NAMES
from synthesis.skeleton import Skeleton

__all__ = [
    "CHAINS",
    "CHAIN_TIPS",
    "chain_roles",
    "JointSpec",
    "BodyModel",
    "load_joint_limits",
    "body_model",
    "deviations_from_local",
    "local_from_deviations",
    "rest_pose_is_standing",
    "standing_frame",
]

CHAINS = ("torso", "leg_l", "leg_r", "arm_l", "arm_r")
# The role whose joint position is the last target of each chain.
CHAIN_TIPS = {"torso": "head", "leg_l": "ankle_l", "leg_r": "ankle_r", "arm_l": "hand_l", "arm_r": "hand_r"}
LIMITS_PATH = Path(__file__).with_name("data") / "joint_limits.json"

# Body-frame coordinates of the direction names used in the data file.
_DIRECTIONS = {
    "left": (1.0, 0.0, 0.0),
    "right": (-1.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0),
    "down": (0.0, -1.0, 0.0),
    "fwd": (0.0, 0.0, 1.0),
    "back": (0.0, 0.0, -1.0),
}


# --------------------------------------------------------------------------- frames
def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors: ``np.cross``'s formula without its axis handling,
    which made most of the time of building a body model (one per reconstruction)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _frame_rule(bone: np.ndarray) -> np.ndarray:
    """Anatomical frame (columns x, y, z, body coordinates) of a bone direction."""
    y = _unit(bone)
    fwd = np.array(_DIRECTIONS["fwd"])
    if abs(y @ fwd) > 0.9:  # a bone along fwd (the foot): x is the body's right
        x = _unit(np.array(_DIRECTIONS["right"]) - (np.array(_DIRECTIONS["right"]) @ y) * y)
        return np.column_stack([x, y, _cross(x, y)])
    z = _unit(fwd - (fwd @ y) * y)
    return np.column_stack([_cross(y, z), y, z])


def _mirror_direction(name: str) -> str:
    return {"left": "right", "right": "left"}.get(name, name)


# --------------------------------------------------------------------------- data
def load_joint_limits(path: str | Path | None = None) -> dict:
    """Read the joint degrees of freedom and limits.

    Parameters
    ----------
    path : path-like, optional
        A JSON file in the format of ``synthesis/data/joint_limits.json`` (the default).

    Returns
    -------
    dict
        ``{"joints": {kind: {"bone": direction, "dofs": {dof: [lo, hi]}}}}``, angles in
        degrees as written in the file.
    """
    path = LIMITS_PATH if path is None else Path(path)
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    _check_limits_data(data, path)
    return data


def _check_limits_data(data: dict, path: Path) -> None:
    joints = data.get("joints") if isinstance(data, dict) else None
    if not isinstance(joints, dict) or not joints:
        raise ValueError(f"{path}: `joints` must be a non-empty object")
    for kind, spec in joints.items():
        if spec.get("bone") not in _DIRECTIONS and spec.get("bone") != "parent":
            raise ValueError(f"{path}: joint {kind!r} has an unknown `bone` {spec.get('bone')!r}")
        for dof, bounds in spec.get("dofs", {}).items():
            if dof not in DOF_NAMES:
                raise ValueError(f"{path}: joint {kind!r} has an unknown dof {dof!r}")
            if len(bounds) != 2 or not bounds[0] <= bounds[1] or max(abs(bounds[0]), abs(bounds[1])) > 180:
                raise ValueError(f"{path}: joint {kind!r} dof {dof!r} has bad limits {bounds}")


# --------------------------------------------------------------------------- model
@dataclass(frozen=True, eq=False)
class JointSpec:
    """One controlled joint of a chain.

    Parameters
    ----------
    joint : int
        Index in the skeleton.
    role : str
        The chain-map role (``"knee_l"``); ``kind`` is the data-file entry (``"knee"``).
    dofs : tuple of str
        The swing-twist angles the joint may use, a subset of ``("x", "z", "twist")``.
    lower, upper : arrays of shape (len(dofs),), radians
        The joint limits, already mirrored for a right-side joint.
    """

    joint: int
    role: str
    kind: str
    dofs: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True, eq=False)
class BodyModel:
    """A mapped skeleton with anatomical frames, neutral posture and chain definitions.

    Parameters
    ----------
    skeleton : Skeleton
    roles : dict of str to int
        Joint index of each mapped role.
    axes : array of shape (J, 3, 3)
        ``A_j``: the anatomical frame of each joint in its local coordinates (identity for
        unmapped joints).
    neutral : array of shape (J, 3, 3)
        ``N_j``: the local rotation of each joint in the neutral posture (identity for
        unmapped joints, which keep their rest rotation).
    body_frame : array of shape (3, 3)
        Columns ``left, up, fwd`` in the pelvis's local coordinates.
    chains : dict of str to tuple of JointSpec
        The controlled joints of each of :data:`CHAINS`, root to tip.
    """

    skeleton: Skeleton
    roles: dict[str, int]
    axes: np.ndarray
    neutral: np.ndarray
    body_frame: np.ndarray
    chains: dict[str, tuple[JointSpec, ...]]

    @property
    def pelvis(self) -> int:
        return self.roles["pelvis"]

    def local_rotations(self, deviations: np.ndarray) -> np.ndarray:
        """BVH local rotations ``N A D A^T`` from deviations (..., J, 3, 3)."""
        return local_from_deviations(self, deviations)


def _split_role(role: str) -> tuple[str, str]:
    """``"knee_l"`` -> ``("knee", "l")``, ``"spine2"`` -> ``("spine", "")``."""
    for side in ("l", "r"):
        if role.endswith("_" + side):
            return role[:-2], side
    return role.rstrip("0123456789"), ""


def chain_roles(chain_map: ChainMap) -> tuple[dict[str, int], dict[str, tuple[int, ...]]]:
    """Per-joint roles and the chains of a :class:`~synthesis.mapping.ChainMap`.

    Returns
    -------
    roles : dict of str to int
        Every single-joint role of the map, plus one role per joint of the torso chain
        between the pelvis and the head: ``spine0, spine1, ...`` below the neck,
        ``neck, neck1, ...`` from the neck up (CMU's ``Neck1``).
    chains : dict of str to tuple of int
        ``chain_map.chains()``.
    """
    chains = chain_map.chains()
    roles = {role: int(j) for role, j in chain_map.roles.items() if role != "spine"}
    torso = chains["torso"]
    neck_at = torso.index(roles["neck"])
    for i, j in enumerate(torso[1:neck_at]):
        roles[f"spine{i}"] = int(j)
    for i, j in enumerate(torso[neck_at + 1 : -1], start=1):
        roles[f"neck{i}"] = int(j)
    return roles, chains


def _rest_positions(skeleton: Skeleton) -> np.ndarray:
    """Joint positions with every rotation zero, shape (J, 3), file unit."""
    pos = np.zeros((skeleton.n_joints, 3))
    for j, parent in enumerate(skeleton.parents):
        pos[j] = skeleton.offsets[j] + (pos[parent] if parent >= 0 else 0.0)
    return pos


def _bone_vector(skeleton: Skeleton, rest: np.ndarray, j: int, tip: int | None) -> np.ndarray:
    """Rest vector from joint ``j`` to its child along the chain (or end site, or only child)."""
    if tip is not None:
        return rest[tip] - rest[j]
    site = skeleton.end_sites[j]
    if site is not None and np.linalg.norm(site) > 0:
        return np.asarray(site, dtype=np.float64)
    children = skeleton.children(j)
    if len(children) == 1:
        return rest[children[0]] - rest[j]
    return np.zeros(3)


def _kind_spec(data: dict, kind: str, role: str) -> dict:
    try:
        return data["joints"][kind]
    except KeyError:
        raise KeyError(f"the joint-limits data has no entry {kind!r} for role {role!r}") from None


def body_model(
    skeleton: Skeleton,
    chain_map: ChainMap,
    *,
    limits: dict | str | Path | None = None,
    reference: np.ndarray | None = None,
) -> BodyModel:
    """Build the anatomical frames, neutral posture and chain joints of a mapped skeleton.

    Parameters
    ----------
    skeleton : Skeleton
    chain_map : ChainMap
        The skeleton's roles and chains (:func:`synthesis.mapping.detect_chain_map`). The
        controlled joints of a chain are those whose rotation moves its targets: every
        chain joint before its tip (:data:`CHAIN_TIPS`; ``torso`` starts after the pelvis).
    limits : dict or path, optional
        Joint data as returned by :func:`load_joint_limits` (default: the packaged file).
    reference : array of shape (J, 3, 3), optional
        BVH local rotations of a standing posture (legs straight down, arms along the
        body or sideways, no limb pointing forwards) that fixes the zero of each bone's
        twist. Default: the rest pose, which must then be such a posture (CMU, Mixamo and
        the demo actor are; a rig like Bandai's, whose rest pose lays every bone along
        one axis, needs a frame of a recording, see :func:`standing_frame`).

    Returns
    -------
    BodyModel

    Notes
    -----
    The twist zero of a bone is where its frame's ``z`` axis, the body's ``fwd`` made
    orthogonal to the bone, lies in the reference posture. Joints with a left and a right
    child (the pelvis, the joint carrying the clavicles) take their lateral axis from
    those children's offsets instead, which needs no reference.
    """
    data = load_joint_limits(limits) if not isinstance(limits, dict) else limits
    if tuple(chain_map.names) != tuple(skeleton.names):
        raise ValueError("`chain_map` was made for another skeleton")
    roles, chains = chain_roles(chain_map)
    n = skeleton.n_joints
    rest, body, tips, role_of, scale, lateral_children = _rest_setup(skeleton, roles, chains)
    pelvis = roles["pelvis"]
    ref = _check_reference(reference, n)
    ref_global = _global_rotations(skeleton, ref)
    ref_body = ref_global[pelvis] @ body  # the body frame in the world of the reference
    axes = np.tile(np.eye(3), (n, 1, 1))
    frames = np.tile(np.eye(3), (n, 1, 1))  # neutral anatomical frame, body coordinates
    axes[pelvis] = body
    for j in range(n):
        parent = int(skeleton.parents[j])
        if j == pelvis or parent < 0:
            continue
        bone = _bone_vector(skeleton, rest, j, tips.get(j))
        spec = _kind_spec(data, _split_role(role_of[j])[0], role_of[j]) if j in role_of else None
        if spec is None or spec["bone"] == "parent" or np.linalg.norm(bone) < 1e-6 * scale:
            # unmapped or zero-length: the parent's axes (equal at rest) and direction
            axes[j], frames[j] = axes[parent], frames[parent]
            continue
        if j in lateral_children:
            axes[j] = _lateral_frame(lateral_children[j], _unit(bone))
        else:
            bone_body = ref_body.T @ ref_global[j] @ bone
            _check_standing(role_of[j], spec["bone"], bone_body, reference is None)
            axes[j] = ref_global[j].T @ ref_body @ _frame_rule(bone_body)
        kind, side = _split_role(role_of[j])
        if kind == "clavicle" and reference is None:
            # neutral = the rig's own clavicle direction in its rest pose (a T-pose): rigs
            # differ (CMU's runs from the spine's centre 13-18 deg up and back to the
            # shoulder), and the torso's sphere targets and the arm's start assume it
            frames[j] = _frame_rule(_unit(ref_body.T @ ref_global[j] @ bone))
        else:
            direction = _mirror_direction(spec["bone"]) if side == "r" else spec["bone"]
            frames[j] = _frame_rule(np.array(_DIRECTIONS[direction]))

    # neutral global rotations G0_j = B M_j A_j^T (pelvis at identity), then locals
    glob = np.tile(np.eye(3), (n, 1, 1))
    for j in range(n):
        parent = int(skeleton.parents[j])
        if j != pelvis and parent >= 0:
            glob[j] = body @ frames[j] @ axes[j].T if j in role_of else glob[parent]
    neutral = np.tile(np.eye(3), (n, 1, 1))
    for j in range(n):
        parent = int(skeleton.parents[j])
        if parent >= 0 and j != pelvis:
            neutral[j] = glob[parent].T @ glob[j]

    specs = {
        name: tuple(
            _joint_spec(data, role_of, j) for j in _controlled(chains[name], roles[CHAIN_TIPS[name]], pelvis)
        )
        for name in CHAINS
    }
    return BodyModel(
        skeleton=skeleton, roles=dict(roles), axes=axes, neutral=neutral, body_frame=body, chains=specs
    )


def _rest_setup(
    skeleton: Skeleton, roles: dict[str, int], chains: dict[str, tuple[int, ...]]
) -> tuple[np.ndarray, np.ndarray, dict[int, int], dict[int, str], float, dict[int, np.ndarray]]:
    """What :func:`body_model` and :func:`rest_pose_is_standing` read from the rest pose:
    the rest positions (J, 3), the body frame (3, 3), the tip of each chain joint, the
    role of each mapped joint, the skeleton's scale and the lateral axis of the joint
    carrying the clavicles."""
    rest = _rest_positions(skeleton)
    pelvis = roles["pelvis"]
    leg_l, leg_r = chains["leg_l"], chains["leg_r"]
    up = _unit(rest[roles["neck"]] - rest[pelvis])  # the whole trunk, not a tilted first bone
    body = _lateral_frame(rest[leg_l[0]] - rest[leg_r[0]], up)
    # the chain child of each chain joint fixes its bone; other roles use their own child
    tips: dict[int, int] = {}
    for joints in chains.values():
        for a, b in zip(joints[:-1], joints[1:], strict=True):
            tips.setdefault(a, b)
    for s in "lr":
        if f"ankle_{s}" in roles and f"toe_{s}" in roles:
            tips.setdefault(roles[f"ankle_{s}"], roles[f"toe_{s}"])
    role_of = {j: role for role, j in roles.items()}
    scale = max(1.0, float(np.abs(rest).max()))
    # the joint carrying the clavicles takes its lateral axis from them, or from the
    # shoulders where the two clavicle joints are at one point (Biovision's collars in
    # some exports, CMU's LeftShoulder / RightShoulder)
    lateral = rest[chains["arm_l"][0]] - rest[chains["arm_r"][0]]
    if np.linalg.norm(lateral) < 1e-6 * scale:
        lateral = rest[chains["arm_l"][1]] - rest[chains["arm_r"][1]]
    lateral_children = {int(skeleton.parents[chains["arm_l"][0]]): lateral}
    return rest, body, tips, role_of, scale, lateral_children


def rest_pose_is_standing(
    skeleton: Skeleton, chain_map: ChainMap, *, limits: dict | str | Path | None = None
) -> bool:
    """Whether :func:`body_model` takes the rest pose as its standing reference (no
    ``reference=`` needed): the legs and trunk within 60 degrees of straight.

    The same test on the same bones as the build, without the build: a caller that
    would otherwise build a model only to catch its ``ValueError`` (a rig like Bandai's)
    knows beforehand to pass a frame of the recording (:func:`standing_frame`).
    """
    data = load_joint_limits(limits) if not isinstance(limits, dict) else limits
    if tuple(chain_map.names) != tuple(skeleton.names):
        raise ValueError("`chain_map` was made for another skeleton")
    roles, chains = chain_roles(chain_map)
    rest, body, tips, role_of, scale, lateral_children = _rest_setup(skeleton, roles, chains)
    pelvis = roles["pelvis"]
    for j, role in role_of.items():  # the joints body_model's loop checks, as it does
        if j == pelvis or skeleton.parents[j] < 0 or j in lateral_children:
            continue
        bone = _bone_vector(skeleton, rest, j, tips.get(j))
        spec = _kind_spec(data, _split_role(role)[0], role)
        if spec is None or spec["bone"] == "parent" or np.linalg.norm(bone) < 1e-6 * scale:
            continue
        try:
            _check_standing(role, spec["bone"], body.T @ bone, True)
        except ValueError:
            return False
    return True


def _lateral_frame(lateral: np.ndarray, bone: np.ndarray) -> np.ndarray:
    """Frame with ``y`` along ``bone`` and ``x`` along ``lateral`` made orthogonal to it."""
    x = _unit(lateral - (lateral @ bone) * bone)
    return np.column_stack([x, bone, _cross(x, bone)])


def _check_reference(reference: np.ndarray | None, n: int) -> np.ndarray:
    if reference is None:
        return np.tile(np.eye(3), (n, 1, 1))
    ref = np.asarray(reference, dtype=np.float64)
    if ref.shape != (n, 3, 3) or not np.all(np.isfinite(ref)):
        raise ValueError(f"`reference` must be finite with shape ({n}, 3, 3), got {ref.shape}")
    return ref


def _check_standing(role: str, direction: str, bone_body: np.ndarray, is_rest: bool) -> None:
    """Refuse a reference whose legs or trunk are far from straight (twist zeros would be off)."""
    expected = {"down": np.array(_DIRECTIONS["down"]), "up": np.array(_DIRECTIONS["up"])}
    kind = _split_role(role)[0]
    if direction in expected and kind in ("hip", "knee", "spine", "neck"):
        cosine = float(_unit(bone_body) @ expected[direction])
        if cosine < 0.5:
            what = "the skeleton's rest pose" if is_rest else "`reference`"
            raise ValueError(
                f"{what} is not a standing posture ({role} points {np.degrees(np.arccos(cosine)):.0f}"
                f" deg away from {direction!r}); pass `reference=`, e.g. from standing_frame()"
            )


def _global_rotations(skeleton: Skeleton, local: np.ndarray) -> np.ndarray:
    """Global rotations (..., J, 3, 3) from local ones, composed down the hierarchy."""
    out = np.empty_like(local)
    for j, parent in enumerate(skeleton.parents):
        own = local[..., j, :, :]
        out[..., j, :, :] = own if parent < 0 else out[..., parent, :, :] @ own
    return out


def _controlled(joints: tuple[int, ...], tip: int, pelvis: int) -> tuple[int, ...]:
    """The chain joints that move ``tip``: those before it, the pelvis excluded."""
    if tip not in joints:
        raise ValueError(f"chain {joints} does not contain its tip joint {tip}")
    return tuple(j for j in joints[: joints.index(tip)] if j != pelvis)


def _joint_spec(data: dict, role_of: dict[int, str], j: int) -> JointSpec:
    role = role_of.get(j)
    if role is None:
        raise ValueError(f"chain joint {j} has no role in the chain map")
    kind, side = _split_role(role)
    spec = _kind_spec(data, kind, role)
    dofs = tuple(d for d in DOF_NAMES if d in spec.get("dofs", {}))
    if not dofs:
        raise ValueError(f"the joint-limits data gives no dofs for chain joint {role!r}")
    bounds = np.radians([spec["dofs"][d] for d in dofs])
    lower, upper = bounds[:, 0].copy(), bounds[:, 1].copy()
    if side == "r":  # mirror: x unchanged, z and twist change sign
        flip = np.array([d != "x" for d in dofs])
        lower[flip], upper[flip] = -bounds[flip, 1], -bounds[flip, 0]
    return JointSpec(joint=j, role=role, kind=kind, dofs=dofs, lower=lower, upper=upper)


# --------------------------------------------------------------------------- conversions
def deviations_from_local(model: BodyModel, rotations: np.ndarray) -> np.ndarray:
    """Deviations ``D = A^T N^T R A`` of BVH local rotations (..., J, 3, 3)."""
    a, nt = model.axes, np.swapaxes(model.neutral, -1, -2)
    return np.swapaxes(a, -1, -2) @ nt @ np.asarray(rotations) @ a


def local_from_deviations(model: BodyModel, deviations: np.ndarray) -> np.ndarray:
    """BVH local rotations ``R = N A D A^T`` of deviations (..., J, 3, 3)."""
    a = model.axes
    return model.neutral @ a @ np.asarray(deviations) @ np.swapaxes(a, -1, -2)


def standing_frame(
    skeleton: Skeleton,
    chain_map: ChainMap,
    rotations: np.ndarray,
    *,
    global_rotations: np.ndarray | None = None,
) -> int:
    """The frame of a recording closest to standing upright with the arms hanging.

    Parameters
    ----------
    skeleton : Skeleton
    chain_map : ChainMap
    rotations : array of shape (F, J, 3, 3)
        BVH local rotations of the recording.
    global_rotations : array of shape (F, J, 3, 3), optional
        Their products down the hierarchy, if the caller has them
        (:func:`synthesis.kinematics.global_from_local`'s, the same bits as the ones
        computed here otherwise; :func:`synthesis.ik.reconstruct` passes them).

    Returns
    -------
    int
        The frame minimising the summed ``1 - cos`` between each leg and arm bone and
        the body's down direction, and each trunk bone and its up direction; use
        ``rotations[frame]`` as the ``reference`` of :func:`body_model`.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.ndim != 4 or rotations.shape[1:] != (skeleton.n_joints, 3, 3) or not len(rotations):
        raise ValueError(f"`rotations` must have shape (F>0, {skeleton.n_joints}, 3, 3)")
    roles, chains = chain_roles(chain_map)
    rest = _rest_positions(skeleton)
    pelvis = roles["pelvis"]
    up_local = _unit(rest[roles["neck"]] - rest[pelvis])
    if global_rotations is None:
        glob = _global_rotations(skeleton, rotations)
    else:
        glob = np.asarray(global_rotations, dtype=np.float64)
        if glob.shape != rotations.shape:
            raise ValueError(f"`global_rotations` must have the shape of `rotations`, {rotations.shape}")
    up = glob[:, pelvis] @ up_local
    cost = np.zeros(len(rotations))
    for name, sign in (("torso", 1.0), ("leg_l", -1.0), ("leg_r", -1.0), ("arm_l", -1.0), ("arm_r", -1.0)):
        joints = chains[name]
        start = 2 if name.startswith("arm") else 0  # skip the clavicle, which is lateral
        for a, b in zip(joints[start:-1], joints[start + 1 :], strict=True):
            bone = glob[:, a] @ (rest[b] - rest[a])
            norm = np.linalg.norm(bone, axis=-1)
            if norm.min() > 0:
                cost += 1.0 - sign * np.einsum("fi,fi->f", bone, up) / norm
    return int(np.argmin(cost))
