"""The swing cap of the IK's joint limits: swings are kept below :data:`_MAX_SWING`, where
the swing-twist angles of a rotation stop being unique (numpy; the compiled loop repeats
it in :func:`synthesis.ik.lm_kernel._cap_swing`)."""

from __future__ import annotations

import numpy as np

from synthesis.ik.chain_solver import ChainSolver

_MAX_SWING = np.radians(170.0)  # longest swing of a joint, whatever its box allows


def _cap_columns(chain: ChainSolver) -> np.ndarray:
    """Columns ``(x, z)`` (C, 2) of the swings :func:`_cap_swing` caps."""
    cols = [
        (chain.slices[s].start + axes.index(0), chain.slices[s].start + axes.index(1))
        for s, axes in enumerate(chain.dof_axes)
        if 0 in axes and 1 in axes
    ]
    return np.array(cols, dtype=np.int64).reshape(-1, 2)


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
