"""End-effector, elbow and pelvis trajectories: the paper's motion representation.

Carreno-Medrano, Gibet & Marteau (2018, sections 5-6) describe a motion by the
trajectories of the head, both hands, both elbows, both feet and the pelvis (root); LGB
re-samples these and IK maps them back to a full body.

Frames (``F`` frames, file unit, Y up as in BVH):

* ``head``, ``hand_*``, ``elbow_*``, ``foot_*``: joint position minus the world pelvis
  position, in *gravity-aligned* axes -- the world axes, or with ``heading_invariant``
  the pelvis heading frame (x = the pelvis's left, horizontal; y = up; z = forward =
  x cross y). Every chain hangs off the pelvis (the legs' hips rigidly, the arms through
  the torso chain), so one frame known before any IK keeps each chain's problem well
  posed and makes the four LGB processes independent of each other's output. The axes
  are not the full pelvis orientation on purpose: a forward lean of the whole trunk (a
  sadness cue) would vanish from the head target in a frame that tilts with the pelvis.
* ``pelvis``: displacement of the pelvis since the first frame, in the world axes (or
  the first frame's heading frame), so it is translation invariant while keeping the
  path and the bounce of the pelvis.

``frame_rotations`` holds the axes (world <- target frame, identity unless heading
invariant), so ``world = root_positions[:, None] + frame_rotations @ target``.

Joints: hand = wrist joint, elbow = elbow joint, foot = ankle joint, head = the head
*joint* (the top of the neck) rather than its End Site: every convention has the joint,
End Sites are optional and often zero-length (Bandai), and the head joint is what the
torso chain's IK can actually place.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synthesis.kinematics import global_transforms
from synthesis.mapping import ChainMap, detect_chain_map
from synthesis.skeleton import Motion

__all__ = ["TARGETS", "Trajectories", "extract_trajectories", "heading_rotations"]

TARGETS: tuple[str, ...] = ("pelvis", "head", "hand_l", "hand_r", "elbow_l", "elbow_r", "foot_l", "foot_r")
_ROLE_OF = {
    "pelvis": "pelvis",
    "head": "head",
    "hand_l": "hand_l",
    "hand_r": "hand_r",
    "elbow_l": "elbow_l",
    "elbow_r": "elbow_r",
    "foot_l": "ankle_l",
    "foot_r": "ankle_r",
}
_UP = 1  # Y up, the BVH convention


@dataclass(frozen=True, eq=False)
class Trajectories:
    """Target trajectories of one motion (see the module docstring for the frames).

    Parameters
    ----------
    targets : dict of str -> array of shape (F, 3), file unit
        One entry per name of :data:`TARGETS`.
    root_positions : array of shape (F, 3), file unit
        World pelvis position.
    root_rotations : array of shape (F, 3, 3)
        World pelvis orientation (world <- pelvis local).
    frame_rotations : array of shape (F, 3, 3)
        Axes the targets are expressed in (world <- target frame).
    frame_time : float, seconds
    unit : str
        Length unit of the positions (e.g. ``"cm"``).
    convention : str
        Joint-name convention of the source skeleton.
    heading_invariant : bool
    """

    targets: dict[str, np.ndarray]
    root_positions: np.ndarray
    root_rotations: np.ndarray
    frame_rotations: np.ndarray
    frame_time: float
    unit: str
    convention: str
    heading_invariant: bool = False

    def __post_init__(self) -> None:
        missing = [t for t in TARGETS if t not in self.targets]
        if missing:
            raise ValueError(f"`targets` lacks {missing}")
        n = np.asarray(self.root_positions).shape[0]
        for name, array in self.targets.items():
            if np.asarray(array).shape != (n, 3):
                raise ValueError(f"target {name!r} must have shape ({n}, 3), got {np.asarray(array).shape}")
        if np.asarray(self.root_positions).shape != (n, 3):
            raise ValueError("`root_positions` must have shape (F, 3)")
        for name in ("root_rotations", "frame_rotations"):
            if np.asarray(getattr(self, name)).shape != (n, 3, 3):
                raise ValueError(f"`{name}` must have shape ({n}, 3, 3)")
        if not (np.isfinite(self.frame_time) and self.frame_time > 0):
            raise ValueError(f"`frame_time` must be positive, got {self.frame_time!r}")

    @property
    def n_frames(self) -> int:
        return int(np.asarray(self.root_positions).shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def stack(self, names: Sequence[str]) -> np.ndarray:
        """Targets side by side: array of shape (F, 3 * len(names)), in ``names`` order."""
        if isinstance(names, str):
            raise TypeError("`names` must be a sequence of target names, not a str")
        unknown = [n for n in names if n not in self.targets]
        if unknown or not names:
            raise ValueError(f"`names` must be a non-empty list from {TARGETS}, got {names!r}")
        return np.concatenate([self.targets[n] for n in names], axis=1)

    def save_npz(self, path: str | os.PathLike) -> None:
        """Write to ``path`` (an ``.npz``) atomically: temporary file, then rename."""
        path = Path(path)
        arrays = {f"target_{n}": np.asarray(a) for n, a in self.targets.items()}
        arrays.update(
            root_positions=self.root_positions,
            root_rotations=self.root_rotations,
            frame_rotations=self.frame_rotations,
            frame_time=np.float64(self.frame_time),
            unit=np.str_(self.unit),
            convention=np.str_(self.convention),
            heading_invariant=np.bool_(self.heading_invariant),
        )
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as handle:
                np.savez_compressed(handle, **arrays)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def load_npz(cls, path: str | os.PathLike) -> Trajectories:
        """Read a file written by :meth:`save_npz` (ValueError if it is not one)."""
        with np.load(path, allow_pickle=False) as data:
            try:
                return cls(
                    targets={n: data[f"target_{n}"] for n in TARGETS},
                    root_positions=data["root_positions"],
                    root_rotations=data["root_rotations"],
                    frame_rotations=data["frame_rotations"],
                    frame_time=float(data["frame_time"]),
                    unit=str(data["unit"]),
                    convention=str(data["convention"]),
                    heading_invariant=bool(data["heading_invariant"]),
                )
            except KeyError as exc:
                raise ValueError(f"{path}: not a trajectories file ({exc.args[0]})") from None


def heading_rotations(left: np.ndarray) -> np.ndarray:
    """Heading frames from a left-pointing vector per frame.

    Parameters
    ----------
    left : array of shape (F, 3)
        E.g. right hip to left hip, world axes (Y up).

    Returns
    -------
    array of shape (F, 3, 3)
        Columns x = horizontal left, y = up, z = forward (x cross y): world <- heading.
    """
    left = np.array(left, dtype=np.float64)
    left[:, _UP] = 0.0
    norm = np.linalg.norm(left, axis=1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ValueError("the left-right axis of the pelvis is vertical in some frame: heading undefined")
    x = left / norm
    y = np.zeros_like(x)
    y[:, _UP] = 1.0
    return np.stack([x, y, np.cross(x, y)], axis=2)


def extract_trajectories(
    motion: Motion,
    chain_map: ChainMap | None = None,
    *,
    heading_invariant: bool = False,
    unit: str = "file unit",
    transforms: tuple[np.ndarray, np.ndarray] | None = None,
) -> Trajectories:
    """Extract the paper's target trajectories from a motion.

    Parameters
    ----------
    motion : Motion
        Y up (the BVH convention).
    chain_map : ChainMap or None
        Joint roles; detected from the skeleton's names if None.
    heading_invariant : bool
        Express the targets in the pelvis heading frame (yaw removed) instead of the
        world axes.
    unit : str
        Name of the file's length unit, recorded in the result (BVH does not store it).
    transforms : tuple of arrays of shape (F, J, 3, 3) and (F, J, 3), optional
        The motion's world rotations and positions
        (:func:`synthesis.kinematics.global_transforms`), if the caller already has them:
        the forward kinematics is then not run again (the IK reconstruction needs them
        for its report too). Not checked against ``motion`` beyond their shapes.

    Returns
    -------
    Trajectories
        See the module docstring for the frame of each target.
    """
    if not isinstance(motion, Motion):
        raise TypeError(f"`motion` must be a Motion, got {type(motion).__name__}")
    if motion.n_frames == 0:
        raise ValueError("`motion` has no frames")
    if chain_map is None:
        chain_map = detect_chain_map(motion.skeleton)
    if chain_map.names != motion.skeleton.names:
        raise ValueError("`chain_map` was built for another skeleton")
    if transforms is None:
        rotations, positions = global_transforms(motion)
    else:
        rotations, positions = transforms
        n, j = motion.n_frames, motion.skeleton.n_joints
        if np.shape(rotations) != (n, j, 3, 3) or np.shape(positions) != (n, j, 3):
            raise ValueError(
                f"`transforms` must have shapes ({n}, {j}, 3, 3) and ({n}, {j}, 3), "
                f"got {np.shape(rotations)} and {np.shape(positions)}"
            )
    pelvis = chain_map["pelvis"]
    root_positions = positions[:, pelvis]
    if heading_invariant:
        frames = heading_rotations(positions[:, chain_map["hip_l"]] - positions[:, chain_map["hip_r"]])
    else:
        frames = np.broadcast_to(np.eye(3), (motion.n_frames, 3, 3)).copy()
    targets = {}
    for name in TARGETS:
        if name == "pelvis":
            offset = root_positions - root_positions[0]
            # The pelvis path is kept in the first frame's axes, not the current ones.
            targets[name] = offset @ frames[0]
        else:
            offset = positions[:, chain_map[_ROLE_OF[name]]] - root_positions
            targets[name] = np.einsum("fba,fb->fa", frames, offset)  # frames^T @ offset
    return Trajectories(
        targets=targets,
        root_positions=root_positions,
        root_rotations=rotations[:, pelvis],
        frame_rotations=frames,
        frame_time=motion.frame_time,
        unit=unit,
        convention=chain_map.convention,
        heading_invariant=heading_invariant,
    )
