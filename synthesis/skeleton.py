"""Skeleton and motion containers shared by every part of the synthesis library.

A :class:`Skeleton` is the static hierarchy of a BVH file (joint names, parents, rest
offsets, channel layout); a :class:`Motion` is a skeleton plus a frame rate and the raw
channel values, exactly as a BVH ``MOTION`` section stores them. Keeping the raw layout
(rather than converting to quaternions on read) is what makes the read -> write -> read
round trip exact and lets files with 3 or 6 channels per joint and any Euler order
coexist.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Skeleton", "Motion", "POSITION_CHANNELS", "ROTATION_CHANNELS"]

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy.

    Parameters
    ----------
    names : tuple of str, length J
        Joint names, unique, in file (depth-first) order.
    parents : int array of shape (J,)
        Index of each joint's parent, ``-1`` for the root. Parents precede children.
    offsets : float array of shape (J, 3), file unit
        Rest offset of each joint from its parent.
    channels : tuple of tuple of str, length J
        The channel names of each joint in file order, e.g.
        ``("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")``.
    end_sites : tuple of (float array of shape (3,) or None), length J
        Offset of the joint's ``End Site``, if it has one.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_sites: tuple[np.ndarray | None, ...]
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.names)
        parents = np.asarray(self.parents, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=np.float64)
        if len(set(self.names)) != n:
            raise ValueError("`names` must be unique")
        if parents.shape != (n,) or offsets.shape != (n, 3):
            raise ValueError("`parents` must have shape (J,) and `offsets` shape (J, 3)")
        if len(self.channels) != n or len(self.end_sites) != n:
            raise ValueError("`channels` and `end_sites` need one entry per joint")
        if n and (parents[0] != -1 or np.any(parents[1:] >= np.arange(1, n)) or np.any(parents[1:] < 0)):
            raise ValueError("joint 0 must be the only root and parents must precede children")
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "_index", {name: i for i, name in enumerate(self.names)})

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def n_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    def index(self, name: str) -> int:
        """Return the index of joint ``name`` (KeyError naming it if absent)."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no joint named {name!r} in the skeleton") from None

    def channel_offsets(self) -> np.ndarray:
        """Return the column of each joint's first channel in ``Motion.values``, shape (J,)."""
        counts = np.array([len(c) for c in self.channels], dtype=np.int64)
        return np.concatenate([[0], np.cumsum(counts)[:-1]]) if len(counts) else counts

    def channel_column(self, joint: str | int, channel: str) -> int:
        """Return the column in ``Motion.values`` of ``channel`` of ``joint``."""
        j = self.index(joint) if isinstance(joint, str) else int(joint)
        try:
            return int(self.channel_offsets()[j]) + self.channels[j].index(channel)
        except ValueError:
            raise KeyError(f"joint {self.names[j]!r} has no channel {channel!r}") from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]


@dataclass(frozen=True, eq=False)
class Motion:
    """A skeleton animated over ``n_frames`` frames.

    Parameters
    ----------
    skeleton : Skeleton
    frame_time : float, seconds
        Time between frames (``1 / fps``).
    values : float array of shape (n_frames, skeleton.n_channels)
        Raw channel values in file order: positions in the file's unit, rotations in
        degrees.
    """

    skeleton: Skeleton
    frame_time: float
    values: np.ndarray

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=np.float64)
        if values.ndim != 2 or values.shape[1] != self.skeleton.n_channels:
            raise ValueError(
                f"`values` must have shape (n_frames, {self.skeleton.n_channels}), got {values.shape}"
            )
        if not (np.isfinite(self.frame_time) and self.frame_time > 0):
            raise ValueError(f"`frame_time` must be a positive number, got {self.frame_time!r}")
        object.__setattr__(self, "values", values)

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return self.n_frames * self.frame_time
