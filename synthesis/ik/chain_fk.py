"""Chain forward kinematics of the IK solver (numpy): target positions of a batch of chain
postures from their swing-twist angles, and the analytic Jacobian.

The reference of the compiled :func:`synthesis.ik.fk_kernels._chain_fk`; see the package
docstring of :mod:`synthesis.ik` for the method.
"""

from __future__ import annotations

import numpy as np

from synthesis.ik.chain_solver import ChainSolver
from synthesis.rotations import exp_and_left_jacobian, rot_y, rotation_exp

__all__ = ["deviations_of"]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` over the last axis without its axis bookkeeping (it dominates here)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _deviations(chain: ChainSolver, theta: np.ndarray, *, jacobian: bool):
    """Deviation rotations (B, S, 3, 3) of angles (B, n), all joints at once, with the
    swings (B, S, 3, 3) and their left Jacobians (None unless ``jacobian``)."""
    padded = np.concatenate([theta, np.zeros((len(theta), 1))], axis=1)
    swing_vec = padded[:, chain.swing_cols]  # (B, S, 3) = (x, 0, z)
    if jacobian:
        swing, jl = exp_and_left_jacobian(swing_vec)
    else:
        swing, jl = rotation_exp(swing_vec), None
    return swing @ rot_y(padded[:, chain.twist_cols]), swing, jl


def _chain_fk(
    chain: ChainSolver,
    theta: np.ndarray,
    group: np.ndarray,
    base_r: np.ndarray,
    base_p: np.ndarray,
    fixed: np.ndarray,
    *,
    jacobian: bool,
    offsets: np.ndarray | None = None,
):
    """Target positions (B, T, 3) of a batch of chain postures, and their Jacobian.

    theta (B, n) angles, group (B,) index into the chain's groups, base_r (B, 3, 3) and
    base_p (B, 3) the base frame, fixed (B, P, 3, 3) local rotations of the path joints the
    chain does not move, offsets (B, P, 3) each posture's bone offsets along the path
    (default: the rest offsets; a file's per-frame translations otherwise). The Jacobian
    has shape (B, T, 3, n); the deviations (B, S, 3, 3) come third. The rotations of all
    joints are computed in one batch, so only the products down the path loop over
    joints (numpy call overhead, not arithmetic, is the cost at these sizes).
    """
    b = len(theta)
    frames, axes_t = chain.frames[group], chain.axes_t[group]
    offsets = chain.offsets[group] if offsets is None else offsets
    devs, swing, jl = _deviations(chain, theta, jacobian=jacobian)
    n_joints = len(chain.slices)
    rot = [None] * len(chain.path_parent)
    pos = [None] * len(chain.path_parent)
    joint_pos = np.empty((b, n_joints, 3))
    joint_frame = np.empty((b, n_joints, 3, 3))
    for i, k in enumerate(chain.path_parent):
        parent_r = base_r if k < 0 else rot[k]
        parent_p = base_p if k < 0 else pos[k]
        pos[i] = parent_p + (parent_r @ offsets[:, i, :, None])[..., 0]
        s = chain.path_spec[i]
        if s < 0:
            rot[i] = parent_r @ fixed[:, i]
            continue
        frame = parent_r @ frames[:, i]
        rot[i] = frame @ devs[:, s] @ axes_t[:, i]
        joint_pos[:, s], joint_frame[:, s] = pos[i], frame
    target_pos = np.stack([pos[t] for t in chain.target_path], axis=1)
    if not jacobian:
        return target_pos, None, devs
    # angular velocity of each angle: a swing's is the frame's left-Jacobian column (x or
    # z), a twist's the bone axis of the swung frame
    with_jl, with_swing = joint_frame @ jl, joint_frame @ swing
    omega = np.stack([with_jl[..., :, 0], with_jl[..., :, 2], with_swing[..., :, 1]], axis=2)
    omega = omega[:, chain.col_joint, chain.col_kind]  # (B, n, 3)
    lever = (target_pos[:, None] - joint_pos[:, chain.col_joint, None]) * chain.moves[chain.col_joint][
        None, :, :, None
    ]  # (B, n, T, 3)
    jac = _cross(omega[:, :, None, :], lever)
    return target_pos, np.ascontiguousarray(jac.transpose(0, 2, 3, 1)), devs


def deviations_of(chain: ChainSolver, theta: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Deviation rotations (B, S, 3, 3) of a chain's angles (B, n)."""
    del group  # the angle layout is the same for every group
    return _deviations(chain, theta, jacobian=False)[0]
