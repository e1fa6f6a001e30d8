"""Features of the resampling pipeline (:mod:`synthesis.resample`): trajectories to LGB frames.

Steps 1-3 of section 5 of Carreno-Medrano, Gibet & Marteau (2018) up to the LGB itself:
the heading-invariant trajectories of the motions of one emotion
(:func:`emotion_trajectories`), their *root motion features* (:func:`root_motion_features`,
inverted by :func:`integrate_root_motion`), all :data:`FEATURES` blocks of a frame side by
side (:func:`trajectory_features`), their closed trajectories (:func:`close_emotion`,
section 5.3) and the four independent LGB processes that split those columns
(:data:`PROCESSES`, section 5.2.1). :mod:`synthesis.resample` runs the processes and
re-exports every public name here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from synthesis.mapping import ChainMap, detect_chain_map
from synthesis.skeleton import Motion
from synthesis.trajectories import Trajectories, extract_trajectories
from synthesis.transitions import (
    ClosedTrajectories,
    close_trajectories,
    transition_frames,
)

__all__ = [
    "FEATURES",
    "PROCESSES",
    "LgbProcess",
    "close_emotion",
    "emotion_trajectories",
    "feature_columns",
    "integrate_root_motion",
    "root_motion_features",
    "trajectory_features",
    "whole_recordings",
]

_UP = 1  # Y up: the frame of synthesis.trajectories
# Columns of the "root" block that are per-frame rates (the displacement since the
# previous frame, left and forward): taken as values, not integrated; the height is a level.
_ROOT_RATES = (0, 2)

# Feature blocks of one frame, in column order, and their widths. Targets are those of
# synthesis.trajectories in the pelvis heading frame (file unit); the root motion is
# heading invariant: "root" = (left, height, forward) with the horizontal components the
# pelvis displacement since the previous frame in the heading frame (file unit per frame)
# and the height absolute; "root_turn" the heading's yaw change (radians per frame);
# "root_tilt" the pelvis orientation in the heading frame (unit quaternion x, y, z, w).
FEATURES: dict[str, int] = {
    "head": 3,
    "elbow_r": 3,
    "hand_r": 3,
    "elbow_l": 3,
    "hand_l": 3,
    "foot_l": 3,
    "foot_r": 3,
    "root": 3,
    "root_turn": 1,
    "root_tilt": 4,
}


def feature_columns(names: Sequence[str]) -> list[int]:
    """Columns of the feature blocks ``names`` in a :func:`trajectory_features` array."""
    starts = np.cumsum([0] + list(FEATURES.values()))
    index = {name: int(s) for name, s in zip(FEATURES, starts, strict=False)}
    unknown = [n for n in names if n not in FEATURES]
    if unknown:
        raise ValueError(f"unknown feature blocks {unknown}; known: {list(FEATURES)}")
    return [c for n in names for c in range(index[n], index[n] + FEATURES[n])]


@dataclass(frozen=True)
class LgbProcess:
    """One independent LGB process of section 5.2.1.

    Attributes
    ----------
    name : str
    blocks : tuple of str
        The feature blocks (:data:`FEATURES`) forming its frames ``X_t``.
    order : int
        Markov order ``p``.
    observed : tuple of str
        Blocks copied from the drawn observed successor instead of averaged.
    """

    name: str
    blocks: tuple[str, ...]
    order: int
    observed: tuple[str, ...] = ()

    @property
    def columns(self) -> list[int]:
        return feature_columns(self.blocks)

    @property
    def observed_columns(self) -> list[int]:
        """Positions of the observed blocks inside this process's frames."""
        columns = self.columns
        return [columns.index(c) for c in feature_columns(self.observed)]

    @property
    def rate_columns(self) -> list[int]:
        """Positions of per-frame rates (the root's horizontal displacement) in its frames."""
        if "root" not in self.blocks:
            return []
        start = self.columns.index(feature_columns(("root",))[0])
        return [start + c for c in _ROOT_RATES]


PROCESSES: tuple[LgbProcess, ...] = (
    LgbProcess("head", ("head",), 3),
    LgbProcess("arm_r", ("elbow_r", "hand_r"), 1),
    LgbProcess("arm_l", ("elbow_l", "hand_l"), 1),
    LgbProcess("lower_body", ("foot_l", "foot_r", "root"), 1, observed=("root",)),
)


def _yaw(headings: np.ndarray) -> np.ndarray:
    """Heading angle about the up axis of rotations about it, shape (F,), radians."""
    return np.arctan2(headings[:, 0, 2], headings[:, 2, 2])


def _about_up(angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros((len(angles), 3, 3))
    out[:, 0, 0], out[:, 0, 2], out[:, 1, 1], out[:, 2, 0], out[:, 2, 2] = c, s, 1.0, -s, c
    return out


def root_motion_features(trajectories: Trajectories) -> np.ndarray:
    """Heading-invariant root motion: the ``root``, ``root_turn`` and ``root_tilt`` blocks.

    Parameters
    ----------
    trajectories : Trajectories
        Heading invariant (``extract_trajectories(..., heading_invariant=True)``): its
        ``frame_rotations`` are the pelvis heading frames.

    Returns
    -------
    float array of shape (F, 8)
        Per frame: the pelvis displacement since the previous frame in the heading frame,
        its vertical component replaced by the height (file unit; frame 0 repeats frame
        1's displacement), the yaw change since the previous frame (radians, frame 0
        repeats frame 1's), and the pelvis orientation in the heading frame as a unit
        quaternion (x, y, z, w) on the hemisphere of the recording's mean.
    """
    if not trajectories.heading_invariant:
        raise ValueError("`trajectories` must be heading invariant (heading_invariant=True)")
    headings = np.asarray(trajectories.frame_rotations, dtype=np.float64)
    positions = np.asarray(trajectories.root_positions, dtype=np.float64)
    n = len(positions)
    step = np.diff(positions, axis=0, prepend=positions[:1])
    step[0] = step[1] if n > 1 else 0.0
    local = np.einsum("fba,fb->fa", headings, step)  # headings^T @ step
    local[:, _UP] = positions[:, _UP]
    turn = np.diff(np.unwrap(_yaw(headings)), prepend=0.0)
    turn[0] = turn[1] if n > 1 else 0.0
    tilt = Rotation.from_matrix(
        np.swapaxes(headings, 1, 2) @ np.asarray(trajectories.root_rotations)
    ).as_quat()
    mean = tilt.mean(axis=0)
    tilt[tilt @ mean < 0] *= -1.0  # one hemisphere, so cross-fades blend like rotations
    return np.column_stack([local, turn, tilt])


def integrate_root_motion(features: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rebuild a root path from per-frame root motion (inverse of the features).

    Parameters
    ----------
    features : float array of shape (N, 8)
        The ``root``, ``root_turn`` and ``root_tilt`` blocks of each generated frame.

    Returns
    -------
    positions : float array of shape (N, 3), file unit
        World pelvis positions, starting above the origin.
    rotations : float array of shape (N, 3, 3)
        World pelvis orientations (world <- pelvis).
    headings : float array of shape (N, 3, 3)
        Heading frames (world <- heading), starting at the identity.
    """
    features = np.asarray(features, dtype=np.float64)
    yaw = np.concatenate([[0.0], np.cumsum(features[1:, 3])])
    headings = _about_up(yaw)
    step = features[:, :3].copy()
    step[:, _UP] = 0.0
    world_step = np.einsum("fab,fb->fa", headings, step)
    world_step[0] = 0.0
    positions = np.cumsum(world_step, axis=0)
    positions[:, _UP] = features[:, _UP]
    tilt = Rotation.from_quat(features[:, 4:8]).as_matrix()  # normalises the quaternions
    return positions, headings @ tilt, headings


def trajectory_features(trajectories: Trajectories) -> np.ndarray:
    """All feature blocks of :data:`FEATURES` side by side, shape (F, 23)."""
    targets = [name for name in FEATURES if not name.startswith("root")]
    return np.concatenate([trajectories.stack(targets), root_motion_features(trajectories)], axis=1)


def emotion_trajectories(
    motions: Sequence[Motion], *, chain_maps: Sequence[ChainMap] | None = None
) -> list[Trajectories]:
    """Heading-invariant trajectories of the motions of one emotion (same frame rate).

    Raises
    ------
    ValueError
        No motion, frame rates that differ, or a skeleton that cannot be mapped.
    """
    if len(motions) == 0:
        raise ValueError("`motions` must hold at least one motion")
    rates = sorted({round(1.0 / m.frame_time, 6) for m in motions})
    if len(rates) > 1:
        raise ValueError(f"the motions mix frame rates {rates} fps: resample them to one first")
    if chain_maps is None:
        chain_maps = [detect_chain_map(m.skeleton) for m in motions]
    return [
        extract_trajectories(m, c, heading_invariant=True) for m, c in zip(motions, chain_maps, strict=True)
    ]


def close_emotion(
    trajectories: Sequence[Trajectories], *, transition_length: int | None = None
) -> ClosedTrajectories:
    """Closed trajectories (section 5.3) of the :func:`trajectory_features` of an emotion.

    ``transition_length`` defaults to :func:`synthesis.transitions.transition_frames` of
    the frame rate, shortened to fit the shortest input (``n >= 2 L + 1``).
    """
    if len(trajectories) == 0:
        raise ValueError("`trajectories` must hold at least one Trajectories")
    shortest = min(t.n_frames for t in trajectories)
    if transition_length is None:
        transition_length = min(transition_frames(trajectories[0].fps), (shortest - 1) // 2)
    if shortest < 5:
        raise ValueError(
            f"the shortest input has {shortest} frames: too short to join to "
            "another (at least 5 frames are needed)"
        )
    return close_trajectories(
        [trajectory_features(t) for t in trajectories], transition_frames=transition_length
    )


def whole_recordings(trajectories: Sequence[Trajectories]) -> ClosedTrajectories:
    """The :func:`trajectory_features` of an emotion's recordings, each kept whole, one path
    each and no transition (:mod:`synthesis.lgb_walk` joins them as it walks).

    Returned as :class:`~synthesis.transitions.ClosedTrajectories` with no
    ``transition_slices`` and ``transition_frames`` 0, so the novelty report reads it as
    it reads closed trajectories.
    """
    if len(trajectories) == 0:
        raise ValueError("`trajectories` must hold at least one Trajectories")
    features = [trajectory_features(t) for t in trajectories]
    ends = np.cumsum([len(f) for f in features])
    slices = tuple(slice(int(e - len(f)), int(e)) for f, e in zip(features, ends, strict=True))
    paths = tuple(np.arange(s.start, s.stop) for s in slices)
    return ClosedTrajectories(np.concatenate(features), paths, slices, {}, 0)
