"""Closed-form starting angles of the IK's limb chains (the arms): the start that keeps a
posture far from standing on the recording's branch."""

from __future__ import annotations

import numpy as np

from synthesis.ik.chain_fk import _chain_fk
from synthesis.ik.chain_solver import ChainSolver
from synthesis.ik.swing_cap import _MAX_SWING, _cap_swing
from synthesis.rotations import rotation_exp, wrap_angle

__all__ = ["limb_guess"]


def limb_guess(
    chain: ChainSolver,
    group: np.ndarray,
    base_r: np.ndarray,
    base_p: np.ndarray,
    goal: np.ndarray,
    theta: np.ndarray,
    offsets: np.ndarray | None = None,
) -> np.ndarray:
    """Closed-form starting angles of a limb whose middle joint is a target (the arm).

    The joints before the ball joint keep ``theta`` (the clavicle its standing angles);
    the ball joint (shoulder: ``x, z, twist``) swings its bone onto the middle target
    (the elbow) by the shortest rotation, and with its twist and the hinge's bend (the
    elbow's ``x``) the next bone points at the tip target (the hand). The solver then
    only settles the small share the clavicle takes, so a posture far from standing
    never starts in another branch (an upper arm twisted the other way round).

    Parameters
    ----------
    chain : ChainSolver
    group : int array of shape (B,)
    base_r, base_p : arrays of shape (B, 3, 3) and (B, 3)
        Frame of the chain's base (pelvis frame, file unit).
    goal : array of shape (B, T, 3)
        Target positions, in the order of the chain's targets.
    theta : array of shape (B, n), radians
        Angles of the joints before the ball joint; the rest is overwritten.
    offsets : array of shape (B, P, 3), optional, file unit
        Bone offsets along the path (default: the rest offsets).

    Returns
    -------
    array of shape (B, n), radians, clipped to the limits
        ``theta`` unchanged for a chain of another shape (the legs, the torso).
    """
    theta = np.array(theta, dtype=np.float64)
    ball, hinge = len(chain.slices) - 2, len(chain.slices) - 1
    if len(chain.slices) < 2 or chain.dof_axes[ball] != (0, 1, 2) or chain.dof_axes[hinge] != (0,):
        return theta
    i_ball = int(np.flatnonzero(chain.path_spec == ball)[0])
    i_hinge = int(np.flatnonzero(chain.path_spec == hinge)[0])
    if list(chain.path_parent[i_hinge : i_hinge + 1]) != [i_ball]:
        return theta
    mid = [t for t, i in enumerate(chain.target_path) if i == i_hinge]
    tip = [t for t, i in enumerate(chain.target_path) if chain.path_parent[i] == i_hinge]
    if not mid or not tip:
        return theta
    # frames down to the ball joint's parent, with the joints before it at ``theta``
    _, _, devs = _chain_fk(
        chain,
        theta,
        group,
        base_r,
        base_p,
        np.tile(np.eye(3), (len(theta), len(chain.path_parent), 1, 1)),
        jacobian=False,
        offsets=offsets,
    )
    frames, axes_t = chain.frames[group], chain.axes_t[group]
    offsets = chain.offsets[group] if offsets is None else offsets
    rot, pos = base_r, base_p
    for i in _ancestors(chain, i_ball):
        pos = pos + np.einsum("bij,bj->bi", rot, offsets[:, i])
        s = chain.path_spec[i]
        if s < 0:  # a joint the chain does not move above the ball joint: no guess
            return theta
        rot = rot @ frames[:, i] @ devs[:, s] @ axes_t[:, i]
    shoulder = pos + np.einsum("bij,bj->bi", rot, offsets[:, i_ball])
    frame = rot @ frames[:, i_ball]  # the ball joint's neutral anatomical frame
    to_mid = np.einsum("bji,bj->bi", frame, goal[:, mid[0]] - shoulder)
    d = to_mid / np.maximum(np.linalg.norm(to_mid, axis=1, keepdims=True), 1e-12)
    # shortest swing taking the bone axis y onto d: axis e_y x d = (d_z, 0, -d_x)
    sin_a = np.hypot(d[:, 0], d[:, 2])
    angle = np.minimum(np.arctan2(sin_a, d[:, 1]), _MAX_SWING)
    sx = np.where(sin_a > 1e-9, d[:, 2] / np.maximum(sin_a, 1e-12), 0.0) * angle
    sz = np.where(sin_a > 1e-9, -d[:, 0] / np.maximum(sin_a, 1e-12), 0.0) * angle
    swing = rotation_exp(np.stack([sx, np.zeros_like(sx), sz], axis=-1))
    to_tip = np.einsum("bji,bj->bi", frame, goal[:, tip[0]] - goal[:, mid[0]])
    h = np.einsum("bji,bj->bi", swing, to_tip)  # in the swung frame, before the twist
    h = h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12)
    # the hinge bends the next bone in the plane M (0, cos x, sin x), M its frame in the
    # ball joint's; the twist (about y) keeps the y component, which fixes the bend
    m = axes_t[:, i_ball] @ frames[:, i_hinge]
    amp = np.hypot(m[:, 1, 1], m[:, 1, 2])
    phase = np.arctan2(m[:, 1, 2], m[:, 1, 1])
    spread = np.arccos(np.clip(h[:, 1] / np.maximum(amp, 1e-12), -1.0, 1.0))
    sl_b, sl_h = chain.slices[ball], chain.slices[hinge]
    lo, hi = chain.lower[group][:, sl_h.start], chain.upper[group][:, sl_h.start]
    candidates = np.stack([phase + spread, phase - spread], axis=1)
    outside = np.maximum(lo[:, None] - candidates, 0.0) + np.maximum(candidates - hi[:, None], 0.0)
    bend = candidates[np.arange(len(theta)), np.argmin(outside, axis=1)]
    w = np.einsum("bij,bj->bi", m, np.stack([np.zeros_like(bend), np.cos(bend), np.sin(bend)], axis=-1))
    twist = wrap_angle(np.arctan2(h[:, 0], h[:, 2]) - np.arctan2(w[:, 0], w[:, 2]))
    # a straight limb has no bend plane: no twist then
    twist = np.where(np.hypot(h[:, 0], h[:, 2]) > 1e-3, twist, 0.0)
    theta[:, sl_b] = np.stack([sx, sz, twist], axis=-1)
    theta[:, sl_h.start] = bend
    return _cap_swing(chain, np.clip(theta, chain.lower[group], chain.upper[group]))


def _ancestors(chain: ChainSolver, i: int) -> list[int]:
    """Path positions above path joint ``i``, base side first."""
    out = []
    k = int(chain.path_parent[i])
    while k >= 0:
        out.append(k)
        k = int(chain.path_parent[k])
    return out[::-1]
