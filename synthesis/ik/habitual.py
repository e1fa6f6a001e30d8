"""The performer's habitual spine curve: the posture the torso's prior pulls towards.

The head target and the shoulders' sphere targets fix where the chest ends up, not how
the spine joints share the bend that gets it there: the posture prior
(:func:`synthesis.ik.solver.solve_postures`) settles that share, by default towards a
straight spine. A performer who stands with a curved spine (the CMU subjects' lower back
bent forward 3-5 deg; ``tests/data/bvh/xia_style_synthetic.bvh``) was then rebuilt with
the bend spread evenly, the upper spine 1.9 % of the body height off and the shoulders
3.02 % (``bench/bench_skeletons.py``). Pulling the spine joints' forward bend towards
its median over the performer's recordings instead (the cold starts still begin
straight): 2.58 % there, 2.78 -> 2.36 % on the CMU walk, 2.60 -> 2.12 % without a neck,
boxing 2.79 -> 2.84 %; over the 20 Bandai files the mean of the worst joint 1.32 -> 1.29 %
(the largest 2.43 -> 2.50 %), the targets met as before (the prior acts in their null
space). Only the forward bend: with the side bend and twist too, and the neck's angles,
the demo bow's chest jumped by 0.9 cm/frame^2 at 200 fps (the shoulders' dead zones let
the spine's share switch) and a boxing guard's lowered head put its shoulders at 3.3 %.
"""

from __future__ import annotations

import numpy as np

from synthesis.chains import BodyModel
from synthesis.ik.chain_solver import ChainSolver
from synthesis.postures import joint_angles
from synthesis.rotations import DOF_NAMES, angles_from_deviation

__all__ = ["habitual_torso", "prior_postures"]

# frames of the recordings the median is taken over, at most (evenly spaced): the
# median of a thousand postures is as good as of all, and each costs its angles
_MAX_FRAMES = 1_000


def _torso_angles(model: BodyModel, rotations: np.ndarray) -> np.ndarray:
    """Torso chain angles (F', n) of at most :data:`_MAX_FRAMES` evenly spaced frames."""
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.ndim != 4 or rotations.shape[1:] != (model.skeleton.n_joints, 3, 3) or not len(rotations):
        raise ValueError(
            f"`rotations` must have shape (F >= 1, {model.skeleton.n_joints}, 3, 3), got {rotations.shape}"
        )
    step = max(1, len(rotations) // _MAX_FRAMES)
    specs = model.chains["torso"]
    if all("twist" in s.dofs for s in specs):
        # no twist handed down the chain: each joint's angles are its own deviation's
        # (what joint_angles gives, for the torso alone: it was 8 % of a reconstruction)
        joints = [s.joint for s in specs]
        axes, neutral_t = model.axes[joints], np.swapaxes(model.neutral[joints], -1, -2)
        deviation = np.swapaxes(axes, -1, -2) @ neutral_t @ rotations[::step, joints] @ axes
        angles = angles_from_deviation(deviation)
        return np.concatenate(
            [angles[:, i, [DOF_NAMES.index(d) for d in s.dofs]] for i, s in enumerate(specs)], axis=1
        )
    by_role = joint_angles(model, rotations[::step])
    return np.concatenate([by_role[s.role][:, [DOF_NAMES.index(d) for d in s.dofs]] for s in specs], axis=1)


def habitual_torso(model: BodyModel, rotations: np.ndarray) -> np.ndarray:
    """Torso chain angles (n,) radians: the spine joints' median forward bend (``x``),
    their side bend and twist and every neck angle 0.

    Parameters
    ----------
    model : BodyModel
    rotations : array of shape (F, J, 3, 3)
        BVH local rotations of recordings of the performer (``local_transforms``), F >= 1.

    Returns
    -------
    array of shape (n,), radians
        In the torso solver's angle layout (its specs in order, each joint's ``dofs``).
    """
    median = np.median(_torso_angles(model, rotations), axis=0)
    bend = np.concatenate([[s.kind != "neck" and d == "x" for d in s.dofs] for s in model.chains["torso"]])
    return np.where(bend, median, 0.0)


def prior_postures(chain: ChainSolver, postures: dict[str, np.ndarray]) -> np.ndarray:
    """The posture (G, n) each group of ``chain`` is pulled towards: ``postures[name]``
    (n,) clipped to the limits where given, else the group's standing posture."""
    out = chain.standing.copy()
    for g, name in enumerate(chain.names):
        if name in postures:
            out[g] = np.clip(np.asarray(postures[name], dtype=np.float64), chain.lower[g], chain.upper[g])
    return out
