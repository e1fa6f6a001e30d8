"""Full-body IK of target trajectories: :func:`solve_ik` (the package docstring says how)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from synthesis.chains import (
    BodyModel,
    body_model,
)
from synthesis.ik.habitual import habitual_torso
from synthesis.ik.pelvis_lean import head_range, lean_pelvis
from synthesis.ik.solver import TARGET_ROLES, _check_backend
from synthesis.ik.sweep import solve_in_pelvis_frame
from synthesis.kinematics import (
    motion_from_local_rotations,
)
from synthesis.mapping import ChainMap, detect_chain_map
from synthesis.postures import joint_angles
from synthesis.rotations import DOF_NAMES
from synthesis.skeleton import Motion, Skeleton
from synthesis.trajectories import Trajectories

__all__ = ["IKResult", "solve_ik"]


@dataclass(frozen=True, eq=False)
class IKResult:
    """A full-body motion solved from trajectories.

    Parameters
    ----------
    motion : Motion
        On the input skeleton, writable as BVH.
    errors : dict of str to array of shape (F,), file unit
        Per frame, the distance of each target (``head``, ``hand_*``, ``elbow_*``,
        ``foot_*``) from its goal.
    iterations : int array of shape (F,)
        LM iterations per frame, summed over the chains.
    angles : dict of str to array of shape (F, n), radians
        Each chain's swing-twist angles, inside the joint limits.
    model : BodyModel
        Frames, neutral posture and limits used.
    seconds : float
        Wall time of the solve.
    """

    motion: Motion
    errors: dict[str, np.ndarray]
    iterations: np.ndarray
    angles: dict[str, np.ndarray]
    model: BodyModel
    seconds: float

    @property
    def frames_per_second(self) -> float:
        return self.motion.n_frames / max(self.seconds, 1e-12)


def _check_solver_options(
    segment: int | None, max_iter: int, first_iter: int, tol: float | None, prior: float
) -> None:
    if segment is not None and (not isinstance(segment, int | np.integer) or segment < 1):
        raise ValueError(f"`segment` must be a positive integer or None, got {segment!r}")
    for name, value in (("max_iter", max_iter), ("first_iter", first_iter)):
        if not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"`{name}` must be a positive integer, got {value!r}")
    if tol is not None and not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"`tol` must be a positive number or None, got {tol!r}")
    if not (np.isfinite(prior) and 0 <= prior <= 1):
        raise ValueError(f"`prior` must be in [0, 1], got {prior!r}")


def _leg_length(model: BodyModel) -> float:
    offsets = model.skeleton.offsets
    return float(sum(np.linalg.norm(offsets[model.roles[r]]) for r in ("knee_l", "ankle_l")))


def _place_pelvis(
    model: BodyModel,
    local: np.ndarray,
    positions: np.ndarray,
    rotations: np.ndarray,
    translations: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Set the pelvis's local rotation in ``local`` (in place) so its world frame is
    ``rotations`` (F, 3, 3) at ``positions`` (F, 3); return the root positions and the
    translations (F, J, 3) for :func:`motion_from_local_rotations`: ``translations``
    (each frame's bone offsets, default the rest offsets) with the pelvis's set."""
    skeleton, pelvis = model.skeleton, model.pelvis
    chain = [pelvis]
    while skeleton.parents[chain[-1]] >= 0:
        chain.append(int(skeleton.parents[chain[-1]]))
    above = chain[1:][::-1]  # the pelvis's ancestors, root first: kept at rest
    n_frames = len(positions)
    offsets = np.broadcast_to(skeleton.offsets, (n_frames,) + skeleton.offsets.shape)
    if translations is not None:
        offsets = translations
    rest = np.zeros((n_frames, 3))
    parent_rot = np.eye(3)
    for j in above:
        rest = rest + offsets[:, j] @ parent_rot.T
        parent_rot = parent_rot @ local[0, j]
    local[:, pelvis] = parent_rot.T @ rotations
    if pelvis == 0:
        return positions, translations
    translations = offsets.copy()
    root = offsets[:, 0].copy()
    if any(c.endswith("position") for c in skeleton.channels[pelvis]):
        translations[:, pelvis] = (positions - rest) @ parent_rot
    else:  # move the whole skeleton by its root instead
        root = root + positions - (rest + offsets[:, pelvis] @ parent_rot.T)
    return root, translations


def solve_ik(
    trajectories: Trajectories,
    skeleton: Skeleton,
    chain_map: ChainMap | None = None,
    *,
    limits: dict | str | None = None,
    reference: np.ndarray | None = None,
    initial: np.ndarray | None = None,
    segment: int | None = None,
    max_iter: int = 30,
    first_iter: int = 30,
    tol: float | None = None,
    prior: float = 0.5,
    translations: np.ndarray | None = None,
    model: BodyModel | None = None,
    backend: str = "numba",
    habitual: np.ndarray | None = None,
    within_habit: bool = False,
) -> IKResult:
    """Full-body motion from target trajectories, one IK controller per chain.

    Parameters
    ----------
    trajectories : Trajectories
        Head, hand, elbow and foot targets and the pelvis's world position and
        orientation (:func:`synthesis.trajectories.extract_trajectories`, or generated).
    skeleton : Skeleton
        The body to animate; its rest offsets fix the bone lengths.
    chain_map : ChainMap, optional
        Detected from the joint names if None.
    limits : dict or path, optional
        Joint degrees of freedom and limits (default: the packaged data file).
    reference : array of shape (J, 3, 3), optional
        Local rotations of a standing posture that fixes the twist zeros
        (:func:`synthesis.chains.body_model`); needed when the rest pose is not standing.
    initial : array of shape (J, 3, 3), optional
        Local rotations of a starting posture: its joints outside the chains are kept in
        every frame (default: the neutral posture) and its chain angles, clipped to the
        limits, start each segment instead of the standing guess.
    segment : int, optional
        Frames per warm-started run (:func:`solve_in_pelvis_frame`); default 1: every
        frame starts from its closed-form guess in one batch, and the smoothing pass
        carries the continuity (segment joins, where a cold start meets a warm-started
        run, were the main source of jumps; one batch is also the fastest).
    max_iter, first_iter : int
        LM iterations at most per warm-started posture and per segment start.
    tol : float, optional, file unit
        Target distance at which a posture is done; default 4e-4 leg lengths (0.035 cm
        on the Bandai skeleton, a sixth of the 0.2 cm accuracy target).
    prior : float
        Gain of the standing-posture prior in the null space of the targets (0 to 1).
    translations : array of shape (F, J, 3), optional, file unit
        Each frame's local translation of every joint (a file's per-frame position
        channels, :func:`synthesis.kinematics.local_transforms`): the bones the chains'
        kinematics use in that frame, written into the output's position channels of the
        joints below the root. Default: the rest offsets.
    model : BodyModel, optional
        The body model of ``skeleton`` and ``chain_map``, if already built (then
        ``limits`` and ``reference`` are not used).
    backend : {"numba", "numpy"}
        ``"numba"``: the compiled damped least squares (:mod:`synthesis.ik.lm_kernel`);
        ``"numpy"``: the batched numpy reference. They agree to rounding.
    habitual : array of shape (F', J, 3, 3), optional
        Local rotations of recordings of the performer (any frames, e.g. the capture
        the trajectories came from): the torso's prior pulls the spine joints towards
        their median angles, the performer's habitual curve
        (:func:`synthesis.ik.habitual.habitual_torso`), instead of a straight spine.
    within_habit : bool
        Also turn the pelvis by what the head's direction, seen from it, exceeds of the
        ``habitual`` recordings' range (:func:`synthesis.ik.pelvis_lean.lean_pelvis`):
        for generated targets, whose head and pelvis come from independent processes,
        so a bow is taken at the hips rather than by a spine folded to its limits.

    Returns
    -------
    IKResult
    """
    if not isinstance(trajectories, Trajectories):
        raise TypeError(f"`trajectories` must be Trajectories, got {type(trajectories).__name__}")
    _check_solver_options(segment, max_iter, first_iter, tol, prior)
    _check_backend(backend)
    chain_map = detect_chain_map(skeleton) if chain_map is None else chain_map
    if model is None:
        model = body_model(skeleton, chain_map, limits=limits, reference=reference)
    elif model.skeleton is not skeleton:
        raise ValueError("`model` was built for another skeleton")
    if initial is not None:
        initial = np.asarray(initial, dtype=np.float64)
        if initial.shape != (skeleton.n_joints, 3, 3):
            raise ValueError(f"`initial` must have shape ({skeleton.n_joints}, 3, 3), got {initial.shape}")
    fixed = model.neutral.copy() if initial is None else initial.copy()
    n_frames = len(trajectories.root_positions)
    if translations is not None:
        translations = np.asarray(translations, dtype=np.float64)
        if translations.shape != (n_frames, skeleton.n_joints, 3):
            raise ValueError(
                f"`translations` must have shape ({n_frames}, {skeleton.n_joints}, 3), "
                f"got {translations.shape}"
            )
        if not np.all(np.isfinite(translations)):
            raise ValueError("`translations` contains non-finite values")
    start = time.perf_counter()
    root_r = np.asarray(trajectories.root_rotations, dtype=np.float64)
    frame_r = np.asarray(trajectories.frame_rotations, dtype=np.float64)
    if habitual is not None and within_habit:
        root_r = lean_pelvis(root_r, trajectories.targets["head"], frame_r, head_range(model, habitual))
    to_pelvis = np.swapaxes(root_r, -1, -2) @ frame_r  # pelvis <- target frame
    targets = {name: np.einsum("fij,fj->fi", to_pelvis, trajectories.targets[name]) for name in TARGET_ROLES}
    if segment is None:
        segment = 1
    solution = solve_in_pelvis_frame(
        model,
        targets,
        fixed=fixed,
        segment=segment,
        max_iter=max_iter,
        first_iter=first_iter,
        tol=4e-4 * _leg_length(model) if tol is None else tol,
        prior=prior,
        repair=5e-3 * _leg_length(model),
        initial=None if initial is None else _chain_angles(model, initial),
        frame_rate=1.0 / trajectories.frame_time,
        offsets=translations,
        backend=backend,
        prior_to=None if habitual is None else {"torso": habitual_torso(model, habitual)},
    )
    local = solution.local
    root, translations = _place_pelvis(model, local, trajectories.root_positions, root_r, translations)
    motion = motion_from_local_rotations(
        skeleton, local, root, trajectories.frame_time, translations=translations, backend=backend
    )
    seconds = time.perf_counter() - start
    return IKResult(
        motion=motion,
        errors=solution.errors,
        iterations=solution.iterations,
        angles=solution.angles,
        model=model,
        seconds=seconds,
    )


def _chain_angles(model: BodyModel, rotations: np.ndarray) -> dict[str, np.ndarray]:
    """Angles (n,) of each chain in a posture (J, 3, 3), in the solvers' layout."""
    angles = joint_angles(model, rotations[None])
    out = {}
    for name, specs in model.chains.items():
        out[name] = np.concatenate([angles[s.role][0, [DOF_NAMES.index(d) for d in s.dofs]] for s in specs])
    return out
