"""Closed trajectories: smooth transitions between every pair of sequences of one emotion.

The Local Grid Bootstrap (:mod:`synthesis.lgb`) learns "which state follows which" from
the observed trajectories. Raw recordings have ends: the last frame of a sequence has no
successor, and nothing links the end of one action to the start of another. Section 5.3
of Carreno-Medrano, Gibet & Marteau (2018) therefore makes the trajectories of each
emotion *continuous and closed* by generating smooth transitions between the last and the
first ``L`` frames of every pair of sequences (``L = 250`` frames at 200 fps).

Method
------
Each sequence ``i`` of ``n_i`` frames is split into a head (its first ``L`` frames), a core
(frames ``L .. n_i - L - 1``) and a tail (its last ``L`` frames). For every ordered pair
``(i, j)`` -- including ``i == j``, so that a single sequence also loops -- the transition
``T_ij`` is an ``L``-frame cross-fade from the tail of ``i`` to the head of ``j``::

    T_ij[k] = (1 - w_k) * tail_i[k] + w_k * head_j[k],   w_k = s(k / (L - 1))

with the minimum-jerk profile ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``. ``s`` rises from 0 to 1
with zero first *and* second derivative at both ends, so the transition leaves core ``i``
with core ``i``'s own position, velocity and acceleration (``T_ij[0]`` is exactly
``tail_i[0]``) and enters core ``j`` with core ``j``'s (``T_ij[-1]`` is ``head_j[-1]``).
Velocities are cross-faded together with positions -- the derivative of the blend is
``(1 - w) tail' + w head' + w' (head - tail)`` -- and the extra term ``w' (head - tail)``
is a bell-shaped drift spread over the ``L`` frames, whose peak ``15 / (8 (L - 1))`` of the
gap per frame is why ``L`` is long (1.25 s).

The result is a graph: cores are nodes, transitions are directed edges, every node has an
out-edge to every node, so every observed state has at least one successor and any
sequence can follow any other. :class:`ClosedTrajectories` stores it as unique ``frames``
plus ``paths`` (index arrays of contiguous walks ``core_i -> T_ij -> core_j``) from which
the LGB reads (state, successor) pairs.

Keeping every recording whole instead (its last frame joined to the next one's first by
``L`` new frames, none replaced) was tried for the dynamic LGB and not kept: it met fewer
dynamics targets (figures in ``synthesis/lgb_dynamic_findings.md``).

Written by hand because it is a few lines of numpy; no library builds motion-graph
cross-fades on plain arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "REFERENCE_FPS",
    "REFERENCE_TRANSITION_FRAMES",
    "ClosedTrajectories",
    "close_trajectories",
    "cross_fade",
    "minimum_jerk_weights",
    "transition_frames",
]

REFERENCE_FPS = 200.0
REFERENCE_TRANSITION_FRAMES = 250  # section 5.3: L = 250 frames at 200 fps


def transition_frames(fps: float) -> int:
    """Return the transition length ``L`` for a frame rate: ``round(250 * fps / 200)``.

    Parameters
    ----------
    fps : float, frames per second

    Returns
    -------
    int, frames (at least 2)

    Examples
    --------
    >>> transition_frames(200.0), transition_frames(30.0), transition_frames(120.0)
    (250, 38, 150)
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"`fps` must be a positive number, got {fps!r}")
    return max(2, int(round(REFERENCE_TRANSITION_FRAMES * fps / REFERENCE_FPS)))


def minimum_jerk_weights(n_frames: int) -> np.ndarray:
    """Return the minimum-jerk blend weights ``s(k / (n - 1))``, shape (n_frames,).

    ``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` goes from exactly 0 to exactly 1 with zero velocity
    and acceleration at both ends.

    Examples
    --------
    >>> minimum_jerk_weights(5).round(4).tolist()
    [0.0, 0.1035, 0.5, 0.8965, 1.0]
    """
    if int(n_frames) != n_frames or n_frames < 2:
        raise ValueError(f"`n_frames` must be an integer >= 2, got {n_frames!r}")
    u = np.linspace(0.0, 1.0, int(n_frames))
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def cross_fade(tail: np.ndarray, head: np.ndarray) -> np.ndarray:
    """Blend the end of one trajectory into the start of another (section 5.3).

    Parameters
    ----------
    tail : float array of shape (L, D), file unit
        The last ``L`` frames of the sequence being left.
    head : float array of shape (L, D), file unit
        The first ``L`` frames of the sequence being entered.

    Returns
    -------
    float array of shape (L, D)
        ``(1 - w) * tail + w * head`` with minimum-jerk weights ``w``; frame 0 equals
        ``tail[0]`` and frame ``L - 1`` equals ``head[L - 1]``.

    Examples
    --------
    >>> cross_fade(np.zeros((3, 1)), np.ones((3, 1))).ravel().tolist()
    [0.0, 0.5, 1.0]
    """
    tail = np.asarray(tail, dtype=np.float64)
    head = np.asarray(head, dtype=np.float64)
    if tail.ndim != 2 or tail.shape != head.shape:
        raise ValueError(
            f"`tail` and `head` must have the same shape (L, D), got {tail.shape} and {head.shape}"
        )
    w = minimum_jerk_weights(tail.shape[0])[:, None]
    return (1.0 - w) * tail + w * head


@dataclass(frozen=True, eq=False)
class ClosedTrajectories:
    """The closed trajectories of one emotion: unique frames and the walks through them.

    Attributes
    ----------
    frames : float array of shape (M, D), file unit
        Every distinct frame once: the cores of all sequences, then all transitions.
    paths : tuple of int arrays
        Index arrays into ``frames``, one per ordered pair ``(i, j)``:
        ``core_i -> T_ij -> core_j``. Consecutive indices of a path are observed
        successions; a (state, successor) pair may appear in several paths (the LGB
        de-duplicates them).
    core_slices : tuple of slice
        Where each sequence's core lies in ``frames``.
    transition_slices : dict of (int, int) -> slice
        Where each transition ``T_ij`` lies in ``frames``.
    transition_frames : int
        ``L``, the transition length in frames.
    """

    frames: np.ndarray
    paths: tuple[np.ndarray, ...]
    core_slices: tuple[slice, ...]
    transition_slices: dict[tuple[int, int], slice]
    transition_frames: int

    @property
    def n_sequences(self) -> int:
        return len(self.core_slices)


def _check_sequences(sequences: Sequence[np.ndarray], length: int) -> list[np.ndarray]:
    if int(length) != length or length < 2:
        raise ValueError(f"`transition_frames` must be an integer >= 2, got {length!r}")
    if len(sequences) == 0:
        raise ValueError("`sequences` must hold at least one trajectory")
    arrays = [np.asarray(s, dtype=np.float64) for s in sequences]
    dims = {a.shape[1] if a.ndim == 2 else None for a in arrays}
    if None in dims or len(dims) != 1:
        raise ValueError("`sequences` must all be arrays of shape (n_frames, D) with the same D")
    for k, a in enumerate(arrays):
        if a.shape[0] < 2 * length + 1:
            raise ValueError(
                f"sequence {k} has {a.shape[0]} frames; transitions of {length} frames need at "
                f"least {2 * length + 1} (use a smaller `transition_frames`)"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"sequence {k} holds non-finite values")
    return arrays


def close_trajectories(sequences: Sequence[np.ndarray], *, transition_frames: int) -> ClosedTrajectories:
    """Join every ordered pair of sequences by a smooth transition (section 5.3).

    Parameters
    ----------
    sequences : sequence of float arrays of shape (n_i, D), file unit
        The trajectories of one emotion (any features: target positions, root
        velocities...), all with the same ``D``; each needs ``n_i >= 2 L + 1`` frames.
    transition_frames : int
        ``L``, frames taken from the end of one sequence and the start of the next and
        replaced by their cross-fade; see :func:`transition_frames`.

    Returns
    -------
    ClosedTrajectories
        ``M = sum(n_i - 2 L) + n^2 L`` frames and ``n^2`` paths.

    Examples
    --------
    >>> closed = close_trajectories([np.arange(7.0)[:, None]], transition_frames=3)
    >>> closed.frames.ravel().tolist()
    [3.0, 4.0, 3.0, 2.0]
    >>> [p.tolist() for p in closed.paths]
    [[0, 1, 2, 3, 0]]
    """
    arrays = _check_sequences(sequences, transition_frames)
    length = int(transition_frames)
    blocks: list[np.ndarray] = []
    core_slices: list[slice] = []
    start = 0
    for a in arrays:
        core = a[length : a.shape[0] - length]
        blocks.append(core)
        core_slices.append(slice(start, start + core.shape[0]))
        start += core.shape[0]
    transition_slices: dict[tuple[int, int], slice] = {}
    paths: list[np.ndarray] = []
    for i, a in enumerate(arrays):
        for j, b in enumerate(arrays):
            blocks.append(cross_fade(a[-length:], b[:length]))
            transition_slices[(i, j)] = slice(start, start + length)
            ci, cj = core_slices[i], core_slices[j]
            paths.append(
                np.concatenate(
                    [
                        np.arange(ci.start, ci.stop),
                        np.arange(start, start + length),
                        np.arange(cj.start, cj.stop),
                    ]
                )
            )
            start += length
    return ClosedTrajectories(
        frames=np.concatenate(blocks, axis=0),
        paths=tuple(paths),
        core_slices=tuple(core_slices),
        transition_slices=transition_slices,
        transition_frames=length,
    )
