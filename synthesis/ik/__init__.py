"""Inverse kinematics: a full-body motion from end-effector, elbow and pelvis trajectories.

Section 6 of Carreno-Medrano, Gibet & Marteau (2018) maps the representation back to a
body with one IK controller per chain of Figure 3 (:mod:`synthesis.chains`). Here:

- the **pelvis** (root) takes its position and orientation from the pelvis trajectory;
- the **head-torso** chain (spine joints, neck) reaches the head target and, as *sphere*
  targets, keeps each shoulder joint an upper arm's length from its elbow target (the
  head alone leaves the chest's turn free, and a chest turned away would put the elbow
  out of the clavicle's short reach); the **arms** (clavicle, shoulder, elbow) then reach
  their hand target and, with half the weight, their elbow target from the chest the
  torso left; the **legs** (hip, knee) reach the foot (ankle) target. Joints outside the
  chains keep their neutral posture (or that of ``initial``).
- every controller solves a batch of postures by damped least squares on the joints'
  swing-twist angles with analytic Jacobians (the angular velocity of a swing ``s`` is
  ``F J_l(s) ds``, ``J_l`` the SO(3) left Jacobian; of a twist, the bone axis), adaptive
  Levenberg damping (a step is kept only if it does not raise the residual), and a
  posture prior projected onto the null space of the targets (Liegeois 1977), which
  settles the redundant angles (knee swivel, how the spine shares a bend, the clavicles)
  without disturbing the targets; given recordings of the performer, the spine's share
  goes towards their median spine curve (:mod:`synthesis.ik.habitual`). Each step is
  projected onto the joint-limit box (and swings are capped below a half turn), so the
  output never leaves the limits; angles at a limit that the targets push outwards are
  frozen for that step.
- **Vectorised across frames** (:func:`solve_in_pelvis_frame`): by default every frame
  is solved in one batch from a closed-form start (the torso and legs standing, the arms
  with the shoulder swung onto the elbow target and the twist and elbow bend pointing the
  forearm at the hand), a start that moves continuously with the targets, so the solve
  stays on the recording's branch. A repair pass re-solves, in time order and
  warm-started from the frame before, any frame a chain missed; a last batched pass
  re-solves every frame from its chains' angles smoothed in time (over a fixed span in
  seconds, whatever the frame rate), pulled towards them in the null space of the
  targets, so the redundant angles (clavicles, chest turn, knee swivel) move smoothly.
  A posture whose targets stay out of reach stops once its cost has stopped falling
  (:data:`synthesis.ik.solver._STALL_TOL`), instead of using all its iterations.
  ``segment > 1`` instead cuts the recording into runs solved side by side, each
  posture warm-started from the solution of the frame before; it was slower and its
  joins, where a cold start meets a warm-started run, were the main source of jumps.
- **The file's own bones**: :func:`reconstruct` hands a file's per-frame position
  channels of the joints below the root to the solver (``translations``): the chains'
  kinematics, the shoulder spheres' radii and the output's position channels follow them.

Written by hand: scipy's ``least_squares`` solves one small problem per call, a hundred
times slower here (``bench/bench_ik.py`` measures both), and no maintained numpy/scipy
IK library handles BVH skeletons with joint limits.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from synthesis.chains import (
    BodyModel,
    body_model,
    load_joint_limits,
    rest_pose_is_standing,
    standing_frame,
)
from synthesis.ik.batch import reconstruct_many
from synthesis.ik.habitual import habitual_torso
from synthesis.ik.pelvis_lean import head_range, lean_pelvis
from synthesis.ik.solver import (
    BACKENDS,
    TARGET_ROLES,
    TARGET_WEIGHTS,
    ChainSolver,
    _check_backend,
    chain_solvers,
    deviations_of,
    solve_postures,
)
from synthesis.ik.sweep import PostureSolution, solve_in_pelvis_frame
from synthesis.kinematics import (
    forward_kinematics,
    global_from_local,
    local_transforms,
    motion_from_local_rotations,
)
from synthesis.mapping import ChainMap, detect_chain_map
from synthesis.postures import joint_angles
from synthesis.rotations import DOF_NAMES
from synthesis.skeleton import POSITION_CHANNELS, Motion, Skeleton
from synthesis.trajectories import Trajectories, extract_trajectories

__all__ = [
    "BACKENDS",
    "TARGET_ROLES",
    "TARGET_WEIGHTS",
    "ChainSolver",
    "IKResult",
    "PostureSolution",
    "chain_solvers",
    "deviations_of",
    "reconstruct",
    "reconstruct_many",
    "reconstruction_report",
    "solve_ik",
    "solve_in_pelvis_frame",
    "solve_postures",
]


# --------------------------------------------------------------------------- public API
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


def _summaries(errors: np.ndarray) -> list[dict[str, float]]:
    """Mean, 99th percentile and max over frames of each column of ``errors`` (F, K): one
    vectorised pass (a percentile call per joint was a fifth of a reconstruction)."""
    mean, p99, peak = errors.mean(axis=0), np.percentile(errors, 99, axis=0), errors.max(axis=0)
    return [
        {"mean": float(a), "p99": float(b), "max": float(c)} for a, b, c in zip(mean, p99, peak, strict=True)
    ]


def reconstruction_report(original: Motion, reconstructed: Motion, chain_map: ChainMap) -> dict:
    """Joint-position errors of a reconstruction against the original motion.

    Parameters
    ----------
    original, reconstructed : Motion
        Same skeleton and frame count.
    chain_map : ChainMap

    Returns
    -------
    dict
        ``targets``: ``{name: {mean, p99, max}}`` world distance in the file unit for
        ``pelvis`` and every IK target; ``joints``: the same for every joint by name.
    """
    if original.n_frames != reconstructed.n_frames:
        raise ValueError("`original` and `reconstructed` differ in frame count")
    return _report(forward_kinematics(original), forward_kinematics(reconstructed), original, chain_map)


def _report(a: np.ndarray, b: np.ndarray, original: Motion, chain_map: ChainMap) -> dict:
    """:func:`reconstruction_report` from the joint positions (F, J, 3) of both motions."""
    dist = np.linalg.norm(a - b, axis=-1)
    joints = dict(zip(original.skeleton.names, _summaries(dist), strict=True))
    targets = {"pelvis": joints[chain_map.name("pelvis")]}
    targets.update({name: joints[chain_map.name(role)] for name, role in TARGET_ROLES.items()})
    return {"targets": targets, "joints": joints}


def _world(
    skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray, backend: str
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (F, J, 3, 3) and positions (F, J, 3) from local transforms:
    :func:`global_from_local`, compiled with the numba backend
    (:func:`synthesis.ik.fk_kernels.world_transforms`, equal to rounding; numpy's
    per-joint stacked products cost a reconstruction 5 %)."""
    if backend == "numpy":
        return global_from_local(skeleton, rotations, translations)
    from synthesis.ik.fk_kernels import world_transforms  # heavy: loads numba

    return world_transforms(np.asarray(skeleton.parents, dtype=np.int64), rotations, translations)


def _joint_positions(motion: Motion, backend: str = "numba") -> np.ndarray:
    """World joint positions (F, J, 3) of ``motion``: :func:`forward_kinematics`, its
    channels read and its products down the skeleton compiled with the numba backend."""
    rotations, translations = local_transforms(motion, backend=backend)
    return _world(motion.skeleton, rotations, translations, backend)[1]


def reconstruct(
    motion: Motion, *, chain_map: ChainMap | None = None, limits: dict | str | None = None, **options
) -> tuple[Motion, dict]:
    """IK reconstruction of a motion from its own trajectories, with the error report.

    The twist zeros come from the motion's most upright frame
    (:func:`synthesis.chains.standing_frame`) when the rest pose is not standing, and the
    spine's prior from the motion's own median spine posture (``habitual`` of
    :func:`solve_ik`).

    Parameters
    ----------
    motion : Motion
    chain_map : ChainMap, optional
    limits : dict or path, optional
    **options
        Passed to :func:`solve_ik` (``segment``, ``max_iter``, ``tol``, ...).

    Returns
    -------
    motion : Motion
        The reconstruction, same skeleton.
    report : dict
        :func:`reconstruction_report` plus ``n_frames``, ``frames_per_second`` (of the
        IK solve), ``seconds``, ``iterations_mean``, ``segment_starts_cold``.
    """
    if not isinstance(motion, Motion):
        raise TypeError(f"`motion` must be a Motion, got {type(motion).__name__}")
    skeleton = motion.skeleton
    chain_map = detect_chain_map(skeleton) if chain_map is None else chain_map
    backend = options.get("backend", "numba")
    _check_backend(backend)
    rotations, translations = local_transforms(motion, backend=backend)
    # the capture's world transforms, computed once: the trajectories and the report's
    # joint positions both come from them (numpy's: the trajectories are then those of
    # extract_trajectories(motion) to the bit, and so is the solve)
    world = global_from_local(skeleton, rotations, translations)
    trajectories = extract_trajectories(motion, chain_map, transforms=world)
    limits = load_joint_limits(limits) if not isinstance(limits, dict) else limits
    reference = None
    # a rest pose that is not standing: use the recording's own (asked before the build:
    # a build that fails on the rest pose cost a Bandai reconstruction 3 %)
    if not rest_pose_is_standing(skeleton, chain_map, limits=limits):
        reference = rotations[standing_frame(skeleton, chain_map, rotations, global_rotations=world[0])]
    model = body_model(skeleton, chain_map, limits=limits, reference=reference)
    # the file's own bones: per-frame position channels of joints below the root
    moving = any(c in POSITION_CHANNELS for channels in skeleton.channels[1:] for c in channels)
    result = solve_ik(
        trajectories,
        skeleton,
        chain_map,
        model=model,
        translations=translations if moving else None,
        habitual=rotations,
        **options,
    )
    report = _report(world[1], _joint_positions(result.motion, backend), motion, chain_map)
    report.update(
        n_frames=motion.n_frames,
        frames_per_second=result.frames_per_second,
        seconds=result.seconds,
        iterations_mean=float(result.iterations.mean()),
    )
    return result.motion, report
