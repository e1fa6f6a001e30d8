"""Resampling pipeline: new full-body motions of one emotion with the Local Grid Bootstrap.

Section 5 of Carreno-Medrano, Gibet & Marteau (2018), end to end:

1. **Trajectories.** Each input motion (one emotion, any actions) gives its end-effector,
   elbow and pelvis trajectories (:func:`synthesis.trajectories.extract_trajectories`),
   each in the frame of its chain's root, plus the root pose, turned here into
   heading-invariant *root motion features* (:func:`root_motion_features`: per-frame
   horizontal displacement in the heading frame, yaw rate, height, tilt).
2. **Closed trajectories** (section 5.3, :mod:`synthesis.transitions`): all the features of
   every ordered pair of inputs are joined by ``L``-frame cross-fades, ``L = 250`` frames at
   200 fps scaled to the frame rate (and shortened to fit the shortest input).
3. **Four independent LGB processes** (section 5.2.1, :mod:`synthesis.lgb`),
   :data:`PROCESSES`: the head (3D, order 3), the right and left elbow-hand pairs (6D,
   order 1), and the lower body (both feet and the pelvis, 6D + 3D, order 1) whose pelvis
   and root motion are taken from the observed sample drawn at each step (the observation
   whose successor was picked), not averaged, so the root follows a real recorded step.
   The pelvis's 3D is its per-frame displacement in the heading frame with the height in
   place of the vertical step: the trajectories' own ``pelvis`` target is the displacement
   since the first frame, which grows without bound in a walk and cannot be a Markov
   state. The root pose is rebuilt by integrating the drawn samples' displacements and
   yaw changes (:func:`integrate_root_motion`).
   By default (``method="walk"``) the processes run :mod:`synthesis.lgb_walk` instead of
   section 5.2.1's LGB: recordings kept whole (no closed trajectories: a recording's end
   joins the start of the one that lags most behind its share, by a 0.8 s minimum-jerk
   ramp, :data:`JOIN_SECONDS`), states with velocity, one Metropolis-Hastings jump among
   the 10 nearest observed states per short block so every observed state is visited
   equally often, increments of the walked observation in between, the root's height and
   tilt integrated from them, and the elbow targets moved to the input's forearm length
   from the hands. ``method="dynamic"`` (:mod:`synthesis.lgb_dynamic`, the previous
   default: the same state and increments, the kernel draw over the closed trajectories)
   dwelt on the wrong states; the paper's version jitters (issue 11: accelerations 4-25x
   the capture's at 30 fps, pelvis reversals on 55-65 % of the frames) and stays
   available as ``method="paper"``.
4. **Inverse kinematics** (:func:`synthesis.ik.solve_ik`) turns the new trajectories into a
   full-body motion on the first input's skeleton.

Each process gets its own random stream spawned from the one ``rng``, so the output is
reproducible from one seed.

Steps 1-2 and the processes' columns (the features, the closed trajectories and
:data:`PROCESSES`) live in :mod:`synthesis.resample_features`; every public name there is
importable from here too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.signal import butter, sosfiltfilt

from synthesis.chains import rest_pose_is_standing, standing_frame
from synthesis.ik import IKResult, solve_ik
from synthesis.kinematics import local_transforms
from synthesis.lgb import LgbResult, NeighbourSearch, lgb_fit, lgb_generate
from synthesis.lgb_dynamic import lgb_dynamic_fit, lgb_dynamic_generate
from synthesis.lgb_walk import WALK_NEIGHBOURS, lgb_walk_fit, lgb_walk_generate
from synthesis.mapping import ChainMap, detect_chain_map
from synthesis.novelty import novelty_report
from synthesis.resample_features import (
    FEATURES,
    PROCESSES,
    LgbProcess,
    close_emotion,
    emotion_trajectories,
    feature_columns,
    integrate_root_motion,
    root_motion_features,
    trajectory_features,
    whole_recordings,
)
from synthesis.skeleton import Motion
from synthesis.trajectories import Trajectories
from synthesis.transitions import ClosedTrajectories

__all__ = [
    "solve_ik_like",
    "window_trajectories",
    "BLOCK_SECONDS",
    "DYNAMIC_NEIGHBOURS",
    "IK_SEGMENT_SECONDS",
    "JOIN_SECONDS",
    "ik_options_like",
    "FEATURES",
    "METHODS",
    "NEIGHBOURS",
    "PULL_SECONDS",
    "PROCESSES",
    "LgbProcess",
    "ResampledMotion",
    "ResampledTrajectories",
    "close_emotion",
    "emotion_trajectories",
    "feature_columns",
    "integrate_root_motion",
    "resample_motions",
    "resample_trajectories",
    "root_motion_features",
    "trajectory_features",
    "whole_recordings",
]

NEIGHBOURS = (50, 100)  # section 5.2.1: the neighbourhood holds 50 to 100 observations
# The dynamic LGB's default: a floor of 5, not 50. A floor reaches out of sparse regions
# (fast motion, where 50 observations span several actions) into dense ones (slow motion,
# where the nearest 50 are all local), so the chain leaves fast motion more easily than
# slow motion and ends up dwelling on the slow; on the Bandai data the output's median
# speed rose from 0.3-0.6x to 0.5-0.9x the capture's on the slowest styles.
DYNAMIC_NEIGHBOURS = (5, 100)
METHODS = ("walk", "dynamic", "paper")
# The dynamic LGB (synthesis.lgb_dynamic): one neighbourhood draw per block of this many
# seconds, and the offset to the observations decaying with this time constant; chosen on
# the Bandai data at 30 fps (bench/bench_lgb_dynamics.py), in seconds so 200 fps inputs
# get the same time scales.
BLOCK_SECONDS = 0.3
PULL_SECONDS = 0.65
# The walk (synthesis.lgb_walk): the gap where a recording's end continues into another's
# start is ramped away over this long (bench_lgb_dynamics.py, 30,000 frames, seeds 11-13:
# 31, 33, 30 of 40 pairs met every target, 0.5 s 28, 33, 29, 0.3 s 30 at seed 11; the
# paper's cross-fades take 1.25 s but replace the recordings' own frames).
JOIN_SECONDS = 0.8
# IK of generated targets (solve_ik_like): frames solved warm-started in runs of this long.
# bench_lgb_dynamics' 60 s windows of the walk, same run: the demo actor's head acceleration
# after IK 2.1-2.9x the capture's against 2.7-3.2x frame by frame, the IK 1.6x as fast
# (median 4,197 against 2,591 frames/s under load); 0.25 and 0.5 s alike, Bandai unchanged.
IK_SEGMENT_SECONDS = 1.0


@dataclass(frozen=True, eq=False)
class ResampledTrajectories:
    """New trajectories of one emotion and how they were made.

    Attributes
    ----------
    trajectories : Trajectories
        ``N`` new frames, heading invariant, at the inputs' frame rate.
    closed : ClosedTrajectories
        The observations (all :data:`FEATURES` columns).
    results : dict of str -> LgbResult
        Per process of :data:`PROCESSES`.
    neighbours : (int, int)
        ``(k_min, k_max)`` used.
    """

    trajectories: Trajectories
    closed: ClosedTrajectories
    results: dict[str, LgbResult]
    neighbours: tuple[int, int]

    def report(self, inputs: Sequence[Trajectories]) -> dict:
        """Fidelity and novelty of each process (:func:`synthesis.novelty.novelty_report`)
        against the input trajectories, the closed trajectories counting as observed."""
        out = {}
        frame_time = self.trajectories.frame_time
        for process in PROCESSES:
            columns = process.columns
            walks = [self.closed.frames[path][:, columns] for path in self.closed.paths]
            originals = [trajectory_features(t)[:, columns] for t in inputs]
            report = novelty_report(
                originals, self.results[process.name].frames, frame_time=frame_time, observed_sequences=walks
            )
            out[process.name] = {"blocks": list(process.blocks), "order": process.order, **report.as_dict()}
        return out


def _lowpass(frames: np.ndarray, cutoff_hz: float, fps: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass (2nd order, forward and backward)."""
    sos = butter(2, cutoff_hz, fs=fps, output="sos")
    if len(frames) < 2:
        return frames
    return sosfiltfilt(sos, frames, axis=0, padlen=min(9, len(frames) - 1))


def _check_resample(
    trajectories: Sequence[Trajectories],
    n_frames: int,
    neighbours: tuple[int, int] | None,
    lowpass_hz: float | None,
    method: str = "walk",
) -> tuple[int, int]:
    if isinstance(n_frames, bool) or not isinstance(n_frames, int | np.integer) or n_frames < 1:
        raise ValueError(f"`n_frames` must be a positive integer, got {n_frames!r}")
    if len(trajectories) == 0:
        raise ValueError("`trajectories` must hold at least one Trajectories")
    rates = sorted({round(t.fps, 6) for t in trajectories})
    if len(rates) > 1:
        raise ValueError(f"the inputs mix frame rates {rates} fps: resample them to one first")
    nyquist = trajectories[0].fps / 2
    if lowpass_hz is not None and not (np.isfinite(lowpass_hz) and 0 < lowpass_hz < nyquist):
        raise ValueError(
            f"`lowpass_hz` must lie strictly between 0 and {nyquist:g} Hz (half "
            f"the frame rate), got {lowpass_hz!r}"
        )
    if not all(t.heading_invariant for t in trajectories):
        raise ValueError("`trajectories` must be heading invariant (heading_invariant=True)")
    if neighbours is None:
        defaults = {"walk": (WALK_NEIGHBOURS, WALK_NEIGHBOURS), "dynamic": DYNAMIC_NEIGHBOURS}
        return defaults.get(method, NEIGHBOURS)
    k_min, k_max = (int(k) for k in neighbours)
    if not 1 <= k_min <= k_max:
        raise ValueError(f"`neighbours` must be (k_min, k_max) with 1 <= k_min <= k_max, got {neighbours!r}")
    return k_min, k_max


def resample_trajectories(
    trajectories: Sequence[Trajectories],
    n_frames: int,
    *,
    rng: np.random.Generator | int | None = None,
    transition_length: int | None = None,
    neighbours: tuple[int, int] | None = None,
    neighbour_search: NeighbourSearch = "cached",
    lowpass_hz: float | None = None,
    backend: str = "numba",
    method: str = "walk",
) -> ResampledTrajectories:
    """New trajectories of one emotion: closed trajectories, then the four LGB processes.

    Parameters
    ----------
    trajectories : sequence of Trajectories
        Heading-invariant trajectories of one emotion (:func:`emotion_trajectories`),
        one frame rate.
    n_frames : int
        ``N``, frames to generate (any positive number, independent of the inputs).
    rng : numpy.random.Generator, int or None
        Spawns one independent stream per process.
    transition_length : int, optional
        ``L`` in frames (default: 250 at 200 fps scaled, shortened to fit, section 5.3).
    neighbours : (int, int), optional
        Neighbourhood size bounds ``(k_min, k_max)``; for ``method="walk"`` its ``k`` is
        ``k_max`` (default :data:`synthesis.lgb_walk.WALK_NEIGHBOURS`, 10); default
        :data:`DYNAMIC_NEIGHBOURS` ``(5, 100)`` for ``method="dynamic"``, the paper's
        ``(50, 100)`` for ``"paper"``.
        The paper's data was at 200 fps, where 100 observations span about half a second
        of one pass; on small 30 fps sets fewer (e.g. ``(8, 15)``, the same time span)
        keep the spread of the positions better but copy more (see the report).
    neighbour_search : {"cached", "kdtree", "brute"}
        How the LGB finds neighbourhoods (:mod:`synthesis.lgb`); the same neighbours
        either way, ordered differently only where two lie at exactly equal distances.
    lowpass_hz : float, optional
        Cut-off of a zero-phase Butterworth low-pass applied to the generated targets
        (not to the observed root samples). Not in the paper, off by default: each LGB
        step may jump to another grid cell, which shows as frame-to-frame jitter; about
        5-8 Hz removes it (on the Bandai data the acceleration KS falls from ~0.6-0.9 to
        ~0.3-0.5) while the movement itself lies below that.
    backend : {"numba", "numpy"}
        The LGB's generation loop: compiled, or the numpy reference; the same output.
    method : {"walk", "dynamic", "paper"}
        ``"walk"`` (default): :mod:`synthesis.lgb_walk`, the recordings kept whole and
        walked with Metropolis-Hastings jumps between observed states every
        :data:`BLOCK_SECONDS`, so the output occupies the observed states as the capture
        does (the dynamics targets of issue 11 on 30-33 of the 40 process x input pairs
        of ``bench/bench_lgb_dynamics.py``, against 16-18 for ``"dynamic"``); the
        ``transition_length`` is unused (no closed trajectories).
        ``"dynamic"``: :mod:`synthesis.lgb_dynamic`, the LGB on states with
        velocity, emitting increments over blocks of :data:`BLOCK_SECONDS` with the
        offset to the observations decaying over :data:`PULL_SECONDS`, the root's height
        and tilt integrated from the drawn observation's increments: the capture's
        speed, acceleration and pelvis bounce (``bench/bench_lgb_dynamics.py``).
        ``"paper"``: section 5.2.1 as written (:func:`synthesis.lgb.lgb_generate`), cell
        barycentres of absolute successors at every frame and the root copied from the
        drawn sample; jittery (issue 11), kept as the baseline. ``neighbour_search``
        applies to ``"paper"`` only (``"dynamic"`` scans all states at block starts).

    Returns
    -------
    ResampledTrajectories
        With ``lowpass_hz``, ``results[...].frames`` are the filtered frames.
    """
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {METHODS}, got {method!r}")
    k_min, k_max = _check_resample(trajectories, n_frames, neighbours, lowpass_hz, method)
    if method == "walk":
        closed = whole_recordings(trajectories)
    else:
        closed = close_emotion(trajectories, transition_length=transition_length)
    fps = trajectories[0].fps
    if not isinstance(rng, np.random.Generator):
        if rng is not None and (isinstance(rng, bool) or not isinstance(rng, int | np.integer)):
            raise ValueError(f"`rng` must be a numpy Generator, an integer seed or None, got {rng!r}")
        rng = np.random.default_rng(rng)
    results: dict[str, LgbResult] = {}
    targets: dict[str, np.ndarray] = {}
    # the candidate cache serves the numpy loop only (the compiled one builds its own)
    cache = neighbour_search == "cached" and backend == "numpy"
    block_frames, pull = max(1, round(BLOCK_SECONDS * fps)), -np.expm1(-1.0 / (PULL_SECONDS * fps))
    for process, stream in zip(PROCESSES, rng.spawn(len(PROCESSES)), strict=True):
        frames = closed.frames[:, process.columns]
        if method == "walk":
            walk = lgb_walk_fit(
                frames, closed.paths, order=process.order, neighbours=k_max, rate_columns=process.rate_columns
            )
            result = lgb_walk_generate(
                walk,
                int(n_frames),
                rng=stream,
                block=block_frames,
                pull=pull,
                join=max(1, round(JOIN_SECONDS * fps)),
                backend=backend,
            )
        elif method == "dynamic":
            dynamic = lgb_dynamic_fit(
                frames,
                closed.paths,
                order=process.order,
                k_min=k_min,
                k_max=k_max,
                rate_columns=process.rate_columns,
            )
            result = lgb_dynamic_generate(
                dynamic,
                int(n_frames),
                rng=stream,
                block=block_frames,
                pull=pull,
                observed_columns=process.observed_columns,
                backend=backend,
            )
        else:
            model = lgb_fit(
                frames,
                closed.paths,
                order=process.order,
                k_min=k_min,
                k_max=k_max,
                n_candidates=None if cache else 0,
            )
            result = lgb_generate(
                model,
                int(n_frames),
                rng=stream,
                observed_columns=process.observed_columns,
                neighbour_search=neighbour_search,
                backend=backend,
            )
        if lowpass_hz is not None:
            smooth = [c for c in range(len(process.columns)) if c not in process.observed_columns]
            frames = result.frames.copy()
            frames[:, smooth] = _lowpass(frames[:, smooth], lowpass_hz, trajectories[0].fps)
            result = replace(result, frames=frames)
        results[process.name] = result
        start = 0
        for block in process.blocks:
            width = FEATURES[block]
            if not block.startswith("root"):
                targets[block] = result.frames[:, start : start + width]
            start += width
    if method != "paper":
        _keep_forearms(targets, trajectories)
    # The root follows the observed samples the lower-body process drew (section 5.2.1).
    lower = results["lower_body"]
    drawn = closed.frames[lower.source][:, feature_columns(("root", "root_turn", "root_tilt"))]
    if method != "paper":
        drawn = _dynamic_root(drawn, lower, closed, pull)
    positions, rotations, headings = integrate_root_motion(drawn)
    targets["pelvis"] = (positions - positions[0]) @ headings[0]
    first = trajectories[0]
    new = Trajectories(
        targets=targets,
        root_positions=positions,
        root_rotations=rotations,
        frame_rotations=headings,
        frame_time=first.frame_time,
        unit=first.unit,
        convention=first.convention,
        heading_invariant=True,
    )
    return ResampledTrajectories(trajectories=new, closed=closed, results=results, neighbours=(k_min, k_max))


def _keep_forearms(targets: dict[str, np.ndarray], inputs: Sequence[Trajectories]) -> None:
    """Move each generated elbow along its line to the hand to the input's forearm length.

    The dynamic LGB integrates the elbow's and the hand's increments with offsets of their
    own, so the distance between them wanders (11-29 cm on the Bandai data, whose forearm
    is 22.3 cm), which no arm can reach and which costs the IK its repair pass. The hand,
    the effector, is kept; the elbow moves onto the sphere of the forearm's radius.
    """
    for side in ("l", "r"):
        hand, elbow = targets[f"hand_{side}"], targets[f"elbow_{side}"]
        observed = [t.targets[f"hand_{side}"] - t.targets[f"elbow_{side}"] for t in inputs]
        length = float(np.median(np.linalg.norm(np.concatenate(observed), axis=1)))
        away = elbow - hand
        norm = np.linalg.norm(away, axis=1, keepdims=True)
        targets[f"elbow_{side}"] = hand + away * (length / np.maximum(norm, 1e-12))


def _dynamic_root(drawn: np.ndarray, lower: LgbResult, closed: ClosedTrajectories, pull: float) -> np.ndarray:
    """Root features (N, 8) of the dynamic LGB: the process's own root block (rates from
    the drawn observation, the height integrated), the drawn observation's yaw rate, and
    the tilt integrated from the drawn observation's increments with the same pull."""
    out = drawn.copy()
    process = next(p for p in PROCESSES if p.name == "lower_body")
    root = [process.columns.index(c) for c in feature_columns(("root",))]
    out[:, :3] = lower.frames[:, root]
    tilt = closed.frames[:, feature_columns(("root_tilt",))]
    steps = tilt[lower.source] - tilt[lower.previous]
    targets = tilt[lower.source]
    for t in range(1, len(out)):  # a first-order recursion: inherently sequential, 4 numbers
        value = out[t - 1, 4:] + steps[t]
        out[t, 4:] = value + pull * (targets[t] - value)
    return out


@dataclass(frozen=True, eq=False)
class ResampledMotion:
    """A new full-body motion of one emotion.

    Attributes
    ----------
    motion : Motion
        On the first input's skeleton, at the inputs' frame rate.
    resampled : ResampledTrajectories
    ik : IKResult
    inputs : list of Trajectories
        The inputs' trajectories (for :meth:`ResampledTrajectories.report`).
    """

    motion: Motion
    resampled: ResampledTrajectories
    ik: IKResult
    inputs: list[Trajectories] = field(repr=False)


def ik_options_like(template: Motion, chain_map: ChainMap, performer: Sequence[Motion] = ()) -> dict:
    """The :func:`synthesis.ik.solve_ik` options of :func:`solve_ik_like`, computed once.

    A skeleton whose rest pose is not standing (Bandai lays every bone along one axis)
    takes its twist zeros (``reference``) from the template's most upright recorded
    frame. The torso's prior pulls towards the performer's median spine curve and stays
    within their range of motion (``habitual``, ``within_habit``), from ``template`` and
    the ``performer`` recordings on the same skeleton (e.g. every input of a
    re-sampling: the template alone, a walk, would cap a bow at a walk's trunk). Both
    come from the recordings' local rotations, so a caller solving several windows of
    one re-sampling (:func:`synthesis.stimulus.resample_candidates`) computes them once.
    """
    skeleton = template.skeleton
    rotations = local_transforms(template)[0]
    reference = None
    if not rest_pose_is_standing(skeleton, chain_map):  # asked without building the model
        reference = rotations[standing_frame(skeleton, chain_map, rotations)]
    same = [  # the same joints in the same hierarchy: their local rotations compare
        local_transforms(m)[0]
        for m in performer
        if m is not template
        and m.skeleton.names == skeleton.names
        and np.array_equal(m.skeleton.parents, skeleton.parents)
    ]
    return {"reference": reference, "habitual": np.concatenate([rotations, *same]), "within_habit": True}


def solve_ik_like(
    trajectories: Trajectories,
    template: Motion,
    chain_map: ChainMap,
    *,
    performer: Sequence[Motion] = (),
    prepared: dict | None = None,
    **ik_options,
) -> IKResult:
    """IK of new trajectories on ``template``'s skeleton, with :func:`ik_options_like`.

    ``prepared``: what :func:`ik_options_like` returned for the same ``template``,
    ``chain_map`` and ``performer``, to skip computing it again. Each
    :data:`IK_SEGMENT_SECONDS` of frames (at the trajectories' own rate) is solved
    warm-started from the frame before (``segment`` of :func:`synthesis.ik.solve_ik`)
    rather than every frame from its closed-form guess: where independent processes ask
    for targets no posture meets, per-frame solutions stop at different compromises,
    which showed as jitter. ``ik_options`` override any of these.
    """
    if prepared is None:
        prepared = ik_options_like(template, chain_map, performer)
    segment = max(1, round(IK_SEGMENT_SECONDS / trajectories.frame_time))
    options = {**prepared, "segment": segment, **ik_options}
    return solve_ik(trajectories, template.skeleton, chain_map, **options)


def window_trajectories(
    trajectories: Trajectories, start: int, n_frames: int, *, step: int = 1
) -> Trajectories:
    """Frames ``start, start + step, ...`` (``n_frames`` of the input) of ``trajectories``.

    With ``step > 1`` the window is also subsampled (frame time ``step`` times longer),
    e.g. to the 30 frames/s of the stimulus video before IK.
    """
    total = trajectories.n_frames
    if not (0 <= start and n_frames >= 2 and start + n_frames <= total and step >= 1):
        raise ValueError(f"window [{start}, {start + n_frames}) step {step} is outside the {total} frames")
    window = slice(start, start + n_frames, step)
    return replace(
        trajectories,
        targets={name: values[window] for name, values in trajectories.targets.items()},
        root_positions=trajectories.root_positions[window],
        root_rotations=trajectories.root_rotations[window],
        frame_rotations=trajectories.frame_rotations[window],
        frame_time=trajectories.frame_time * step,
    )


def resample_motions(
    motions: Sequence[Motion],
    n_frames: int,
    *,
    rng: np.random.Generator | int | None = None,
    transition_length: int | None = None,
    neighbours: tuple[int, int] | None = None,
    lowpass_hz: float | None = None,
    method: str = "walk",
    **ik_options,
) -> ResampledMotion:
    """Motions of one emotion in, a new motion of ``n_frames`` frames out (section 5-6).

    Parameters
    ----------
    motions : sequence of Motion
        One emotion, any actions, one frame rate, skeletons the mapping recognises.
    n_frames : int
    rng, transition_length, neighbours, lowpass_hz, method
        See :func:`resample_trajectories`.
    **ik_options
        Passed to :func:`synthesis.ik.solve_ik`.

    Returns
    -------
    ResampledMotion
    """
    if isinstance(n_frames, bool) or not isinstance(n_frames, int | np.integer) or n_frames < 1:
        raise ValueError(f"`n_frames` must be a positive integer, got {n_frames!r}")
    chain_maps = [detect_chain_map(m.skeleton) for m in motions]
    inputs = emotion_trajectories(motions, chain_maps=chain_maps)
    resampled = resample_trajectories(
        inputs,
        n_frames,
        rng=rng,
        transition_length=transition_length,
        neighbours=neighbours,
        lowpass_hz=lowpass_hz,
        method=method,
    )
    ik = solve_ik_like(resampled.trajectories, motions[0], chain_maps[0], performer=motions, **ik_options)
    return ResampledMotion(motion=ik.motion, resampled=resampled, ik=ik, inputs=inputs)
