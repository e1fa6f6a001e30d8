"""The pelvis takes the part of a bow that the performer's spine never takes.

Re-sampled trajectories come from independent LGB processes (:mod:`synthesis.resample`):
the head's from one, the pelvis's orientation from the lower body's. A bow drawn by the
head process while the lower body stands upright asks the spine alone for the whole
bend, which a performer does at the hips (the Bandai and demo bows: the spine bends 13-27
deg, the pelvis the rest). The torso IK then folded the spine to its anatomical limits
(60 + 60 deg on the demo actor) and, seen from the camera, the head sank between the
shoulders: on 8 % of the frames of re-sampled demo clips the head stood less than 0.8 of
its usual height above the shoulders (the capture: never below 0.94).

:func:`lean_pelvis` instead turns the pelvis by the excess of the head's direction, seen
from the pelvis, over the range the performer's recordings show (its pitch, forward, and
its roll, sideways, each plus a margin): the head stays where the recordings keep it
relative to the pelvis, the legs (solved after) take the turn at the hips, and the head
target is met as before. Inside the range nothing changes, so a reconstruction of a
recording is unaffected. The roll matters as much: a head drawn far to one side asked
the spine for a 45-degree side bend and twist, the head then hanging at shoulder height.
"""

from __future__ import annotations

import numpy as np

from synthesis.chains import BodyModel
from synthesis.kinematics import global_from_local
from synthesis.rotations import rotation_exp

__all__ = ["HeadRange", "head_range", "head_rise", "lean_pelvis"]

# beyond the recorded range the pelvis leans (radians): a little room, so a bow a few
# degrees deeper than recorded is the spine's, as it would be
MARGIN = np.radians(5.0)


class HeadRange:
    """Where the head sits, seen from the pelvis, in the performer's recordings.

    Attributes
    ----------
    lateral, up, forward : arrays of shape (3,)
        Orthonormal axes in the pelvis's local frame: the hips' left-right axis, the
        recordings' mean head direction made orthogonal to it, their cross product.
    pitch, roll : tuples (lower, upper), radians
        Ranges of the head's pitch ``atan(h . forward / h . up)`` (a bow) and roll
        ``atan(h . lateral / h . up)`` (a side lean), widened by the margin.
    """

    def __init__(self, lateral: np.ndarray, up: np.ndarray, pitch: tuple, roll: tuple) -> None:
        self.lateral, self.up = lateral, up
        self.forward = np.cross(lateral, up)
        self.pitch, self.roll = tuple(map(float, pitch)), tuple(map(float, roll))

    def angles(self, head_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pitch and roll (F,) radians of head positions (F, 3) in the pelvis's frame."""
        up = head_local @ self.up
        return np.arctan2(head_local @ self.forward, up), np.arctan2(head_local @ self.lateral, up)

    def direction(self, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
        """Unit head directions (F, 3) of the given pitch and roll (each in (-90, 90) deg)."""
        d = self.up + np.tan(pitch)[:, None] * self.forward + np.tan(roll)[:, None] * self.lateral
        return d / np.linalg.norm(d, axis=-1, keepdims=True)


def head_range(model: BodyModel, rotations: np.ndarray, margin: float = MARGIN) -> HeadRange:
    """The head's pitch and roll ranges about the pelvis in recordings (F, J, 3, 3).

    The rest offsets place the joints (a file's per-frame bone translations change the
    angles by far less than the margin).
    """
    skeleton = model.skeleton
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.ndim != 4 or rotations.shape[1:] != (skeleton.n_joints, 3, 3) or not len(rotations):
        shape = f"(F >= 1, {skeleton.n_joints}, 3, 3)"
        raise ValueError(f"`rotations` must have shape {shape}, got {rotations.shape}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"`margin` must be >= 0, got {margin!r}")
    offsets = np.broadcast_to(skeleton.offsets, (len(rotations),) + skeleton.offsets.shape)
    world_r, world_p = global_from_local(skeleton, rotations, offsets)
    pelvis, roles = model.pelvis, model.roles
    to_local = np.swapaxes(world_r[:, pelvis], -1, -2)
    head = np.einsum("fij,fj->fi", to_local, world_p[:, roles["head"]] - world_p[:, pelvis])
    hips = np.einsum("fij,fj->fi", to_local, world_p[:, roles["hip_l"]] - world_p[:, roles["hip_r"]])
    lateral = _unit(hips.mean(axis=0))
    up = head.mean(axis=0)
    up = _unit(up - (up @ lateral) * lateral)
    pitch, roll = HeadRange(lateral, up, (0, 0), (0, 0)).angles(head)
    return HeadRange(
        lateral, up, (pitch.min() - margin, pitch.max() + margin), (roll.min() - margin, roll.max() + margin)
    )


def lean_pelvis(
    root_rotations: np.ndarray, head: np.ndarray, frame_rotations: np.ndarray, span: HeadRange
) -> np.ndarray:
    """World pelvis orientations (F, 3, 3) turned so the head stays in ``span``.

    Parameters
    ----------
    root_rotations : array of shape (F, 3, 3)
        World pelvis orientation (world <- pelvis local).
    head : array of shape (F, 3), file unit
        Head target relative to the pelvis position, in the target frame.
    frame_rotations : array of shape (F, 3, 3)
        Axes of the target frame (world <- target frame).
    span : HeadRange

    Returns
    -------
    array of shape (F, 3, 3)
        ``root_rotations @ Q``, ``Q`` the smallest turn taking the head's direction with
        its pitch and roll clipped to the range onto its direction as given (identity
        inside the range), so seen from the turned pelvis the head is at the range's edge.
    """
    to_local = np.swapaxes(root_rotations, -1, -2) @ frame_rotations
    local = np.einsum("fij,fj->fi", to_local, head)
    pitch, roll = span.angles(local)
    clipped = np.clip(pitch, *span.pitch), np.clip(roll, *span.roll)
    inside = (clipped[0] == pitch) & (clipped[1] == roll)
    target = local / np.linalg.norm(local, axis=-1, keepdims=True)
    start = span.direction(*clipped)
    axis = np.cross(start, target)
    sin, cos = np.linalg.norm(axis, axis=-1), np.einsum("fi,fi->f", start, target)
    scale = np.where(inside | (sin == 0), 0.0, np.arctan2(sin, cos) / np.where(sin == 0, 1.0, sin))
    return root_rotations @ rotation_exp(scale[:, None] * axis)


def head_rise(positions: np.ndarray, roles: dict[str, int]) -> np.ndarray:
    """Height (F,) of the head joint above the shoulders' midpoint along the trunk.

    Parameters
    ----------
    positions : array of shape (F, J, 3), file unit
        World joint positions (:func:`synthesis.kinematics.forward_kinematics`).
    roles : dict of str to int
        Joint of each chain role (``BodyModel.roles``, :func:`synthesis.chains.chain_roles`):
        ``pelvis``, ``head``, ``shoulder_l``, ``shoulder_r``.

    Returns
    -------
    array of shape (F,), file unit
        ``(head - s) . u`` with ``s`` the shoulders' midpoint and ``u`` the unit vector from
        the pelvis to ``s``: about the neck's length standing or bowing, less when the
        head sinks between the shoulders (the measure of the fold in the docstring).
    """
    p = np.asarray(positions, dtype=np.float64)
    shoulders = 0.5 * (p[:, roles["shoulder_l"]] + p[:, roles["shoulder_r"]])
    trunk = shoulders - p[:, roles["pelvis"]]
    trunk = trunk / np.linalg.norm(trunk, axis=-1, keepdims=True)
    return np.einsum("fi,fi->f", p[:, roles["head"]] - shoulders, trunk)


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v)
    if not norm > 0:
        raise ValueError("the recordings place the head (or the hips) on the pelvis")
    return v / norm
