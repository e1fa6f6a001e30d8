"""IK reconstruction of a motion from its own trajectories, and its error report."""

from __future__ import annotations

import numpy as np

from synthesis.chains import (
    body_model,
    load_joint_limits,
    rest_pose_is_standing,
    standing_frame,
)
from synthesis.ik.solve import solve_ik
from synthesis.ik.solver import TARGET_ROLES, _check_backend
from synthesis.kinematics import (
    forward_kinematics,
    global_from_local,
    local_transforms,
)
from synthesis.mapping import ChainMap, detect_chain_map
from synthesis.skeleton import POSITION_CHANNELS, Motion, Skeleton
from synthesis.trajectories import extract_trajectories

__all__ = ["reconstruct", "reconstruction_report"]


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
