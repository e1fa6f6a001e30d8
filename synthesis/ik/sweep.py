"""Frame scheduling of :mod:`synthesis.ik`: segments solved side by side, each posture
warm-started from the frame before, and a repair pass for missed frames.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d, median_filter

from synthesis.chains import BodyModel
from synthesis.ik.chain_fk import deviations_of
from synthesis.ik.chain_solver import _SPHERES, TARGET_ROLES, ChainSolver, chain_solvers, sphere_radii
from synthesis.ik.habitual import prior_postures
from synthesis.ik.limb_guess import limb_guess
from synthesis.ik.solver import _STANDING_SHARE, solve_postures

__all__ = ["PostureSolution", "solve_in_pelvis_frame"]

# The smoothing pass (:func:`_smooth`): a median over this long (seconds) drops isolated
# outliers, then a Gaussian of this standard deviation (seconds) spreads what remains of a
# segment join; the re-solve restores the targets. Both are set in time, not frames, so a
# 200 fps recording is smoothed over the same span as a 30 fps one (5 and 2 frames there).
_SMOOTH_MEDIAN = 5 / 30
_SMOOTH_SIGMA = 2 / 30
# Gain of the prior towards the smoothed angles in the re-solve.
_SMOOTH_PRIOR = 0.5


def _pelvis_frame_fk(
    model: BodyModel, local: np.ndarray, joints: tuple[int, ...], offsets: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations and positions (B, J, ...) in the pelvis frame of ``joints``
    (pelvis descendants, parents first); other entries are left as identity / zero.
    ``offsets`` (B, J, 3): each frame's bone offsets (default: the rest offsets)."""
    b = local.shape[0]
    n = model.skeleton.n_joints
    rot = np.tile(np.eye(3), (b, n, 1, 1))
    pos = np.zeros((b, n, 3))
    parents = model.skeleton.parents
    offsets = np.broadcast_to(model.skeleton.offsets, (b, n, 3)) if offsets is None else offsets
    for j in joints:
        p = parents[j]
        pos[:, j] = pos[:, p] + (rot[:, p] @ offsets[:, j, :, None])[..., 0]
        rot[:, j] = rot[:, p] @ local[:, j]
    return rot, pos


def _descendants(model: BodyModel) -> tuple[int, ...]:
    parents = model.skeleton.parents
    inside = np.zeros(model.skeleton.n_joints, dtype=bool)
    inside[model.pelvis] = True
    for j in range(model.pelvis + 1, model.skeleton.n_joints):
        inside[j] = inside[parents[j]]
    inside[model.pelvis] = False
    return tuple(int(j) for j in np.flatnonzero(inside))


@dataclass(frozen=True)
class PostureSolution:
    """Output of :func:`solve_in_pelvis_frame`.

    Parameters
    ----------
    local : array of shape (F, J, 3, 3)
        BVH local rotations of every joint below the pelvis (the pelvis and its ancestors
        keep ``fixed``: the caller places the pelvis).
    errors : dict of str to array of shape (F,), file unit
        Distance of each target from its goal.
    iterations : int array of shape (F,)
        LM iterations, summed over the chains.
    angles : dict of str to array of shape (F, n), radians
        The swing-twist angles of each chain, inside its limits.
    """

    local: np.ndarray
    errors: dict[str, np.ndarray]
    iterations: np.ndarray
    angles: dict[str, np.ndarray]


@functools.lru_cache(maxsize=64)
def _spec_paths(chain: ChainSolver) -> list[int]:
    """Path position of each controlled joint (cached per solver: asked once per batch)."""
    return [int(np.flatnonzero(chain.path_spec == s)[0]) for s in range(len(chain.slices))]


@dataclass(eq=False)
class _State:
    """Arrays that the segment sweeps and the repair pass fill in."""

    model: BodyModel
    solvers: list[ChainSolver]
    below: tuple[int, ...]
    targets: dict[str, np.ndarray]
    local: np.ndarray
    theta: list[np.ndarray]
    errors: dict[str, np.ndarray]
    iterations: np.ndarray
    initial: dict[str, np.ndarray] | None
    options: dict
    # per-frame bone offsets (F, J, 3) and per chain sphere radii (F, G, T), None: at rest
    offsets: np.ndarray | None = None
    radius: list[np.ndarray] | None = None
    # per chain (G, n): the posture the prior pulls towards, None: each chain's standing
    prior_to: list[np.ndarray] | None = None
    # per chain, every frame's goals (F, G, T, 3), filled by _goals
    goals: dict[int, np.ndarray] = field(default_factory=dict)


def _solve_frames(
    state: _State,
    frames: np.ndarray,
    *,
    cold: bool,
    max_iter: int,
    chains: tuple[int, ...] | None = None,
    guide: list[np.ndarray] | None = None,
) -> None:
    """Solve the given chains (indices into ``state.solvers``; default all) for a batch of
    frames, warm-started from each frame's predecessor unless ``cold`` (then from the
    standing guess, the arms from :func:`limb_guess`), or, with ``guide`` (per chain an
    array (F, G, n) of angles), started from and pulled towards the guide's angles."""
    chains = tuple(range(len(state.solvers))) if chains is None else chains
    block = state.local[frames]
    if not cold and guide is None:  # the joints solved here (and the torso's clavicles)
        # start as before
        moved = _controlled_mask(state, chains)
        block[:, moved] = state.local[frames - 1][:, moved]
    size = len(frames)
    for c, chain in enumerate(state.solvers):
        if c not in chains:
            continue
        glob_r, glob_p = _frame_fk(state, block, frames, _base_ancestry(state.model, state.below, chain))
        groups = len(chain.names)
        group = np.repeat(np.arange(groups), size)
        # the batch is group-major (every frame of the first side, then the second): each
        # array gathered in one fancy index (size, G, ...) and reordered, the same values
        # as one gather per group and a concatenation, at a fraction of the calls
        offsets = radius = None
        if state.offsets is not None:
            offsets = _group_major(state.offsets[frames[:, None, None], chain.paths[None]])
            radius = _group_major(state.radius[c][frames])
        base_r = _group_major(glob_r[:, chain.bases])
        base_p = _group_major(glob_p[:, chain.bases])
        goal = _group_major(_goals(state, c)[frames])
        path_fixed = _group_major(block[:, chain.paths])
        if cold and state.initial is not None:
            theta0 = np.concatenate(
                [np.repeat(state.initial[name][None], size, axis=0) for name in chain.names]
            )
        elif cold:
            theta0 = chain.standing[group]
        if cold:
            theta0 = limb_guess(chain, group, base_r, base_p, goal, theta0, offsets=offsets)
        else:
            theta0 = _group_major(state.theta[c][frames - 1])
        # the prior pulls a warm-started posture mostly towards its predecessor (least
        # joint velocity, so redundant joints do not jitter), a little towards standing
        neutral = (chain.standing if state.prior_to is None else state.prior_to[c])[group]
        toward = neutral if cold else theta0 + _STANDING_SHARE * (neutral - theta0)
        options = state.options
        if guide is not None:
            theta0 = _group_major(guide[c][frames])
            toward, options = theta0, {**options, "prior": _SMOOTH_PRIOR}
        th, err, its = solve_postures(
            chain,
            theta0,
            group,
            base_r,
            base_p,
            goal,
            path_fixed,
            max_iter=max_iter,
            damping=1e-2 if cold else 1e-4,
            toward=toward,
            offsets=offsets,
            radius=radius,
            **options,
        )
        rotations = _chain_rotations(state, chain, th, group)
        for g in range(groups):
            rows = slice(g * size, (g + 1) * size)
            state.theta[c][frames, g] = th[rows]
            for t, name in enumerate(chain.targets[g]):
                state.errors[name][frames] = err[rows, t]
            state.iterations[frames] += its[rows]
            block[:, chain.paths[g, _spec_paths(chain)]] = rotations[rows]
    state.local[frames] = block


def _group_major(a: np.ndarray) -> np.ndarray:
    """(size, G, ...) -> (G * size, ...): the groups' rows one after the other."""
    return np.swapaxes(a, 0, 1).reshape((-1,) + a.shape[2:])


def _goals(state: _State, c: int) -> np.ndarray:
    """Every frame's goals (F, G, T, 3) of chain ``c``, in the order of its targets (the
    shoulders' sphere targets centred on the elbows): stacked once per solve, not once
    per batch (cached in ``state.goals``)."""
    if c not in state.goals:
        chain = state.solvers[c]
        state.goals[c] = np.stack(
            [np.stack([state.targets[_SPHERES.get(t, t)] for t in names], 1) for names in chain.targets], 1
        )
    return state.goals[c]


def _base_ancestry(model: BodyModel, below: tuple[int, ...], chain: ChainSolver) -> tuple[int, ...]:
    """The joints of ``below`` (the pelvis's descendants, :func:`_descendants`) on the way
    to the chain's base joints, parents first:
    the only ones whose frames a chain's solve reads (its bases' frames), so the FK before
    each chain runs over these, not over the whole body (the legs' and the torso's base is
    the pelvis itself: no joint at all). Each frame is computed by the same operations
    as over the whole body, so the bases' frames are the same to the bit."""
    parents = model.skeleton.parents
    needed: set[int] = set()
    for base in np.unique(chain.bases):
        j = int(base)
        while j >= 0 and j != model.pelvis:
            needed.add(j)
            j = int(parents[j])
    return tuple(j for j in below if j in needed)


def _frame_fk(
    state: _State, block: np.ndarray, frames: np.ndarray, joints: tuple[int, ...] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_pelvis_frame_fk` of ``joints`` (default: all the state's joints) in
    ``frames`` (their postures ``block``), compiled unless the backend is numpy."""
    joints = state.below if joints is None else joints
    offsets = None if state.offsets is None else state.offsets[frames]
    if state.options["backend"] == "numpy":
        return _pelvis_frame_fk(state.model, block, joints, offsets)
    from synthesis.ik.fk_kernels import pelvis_frame_fk  # heavy: loads numba

    skeleton = state.model.skeleton
    return pelvis_frame_fk(
        np.ascontiguousarray(block),
        np.asarray(joints, dtype=np.int64),
        np.asarray(skeleton.parents, dtype=np.int64),
        np.ascontiguousarray(skeleton.offsets[None] if offsets is None else offsets, dtype=np.float64),
    )


def _chain_rotations(state: _State, chain: ChainSolver, theta: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Local rotations (B, S, 3, 3) of the chain's controlled joints at angles (B, n)."""
    spec_path = np.array(_spec_paths(chain), dtype=np.int64)
    if state.options["backend"] == "numpy":
        dev = deviations_of(chain, theta, group)
        return chain.frames[group][:, spec_path] @ dev @ chain.axes_t[group][:, spec_path]
    from synthesis.ik.fk_kernels import chain_local_rotations  # heavy: loads numba

    return chain_local_rotations(
        np.ascontiguousarray(theta),
        group.astype(np.int64),
        chain.swing_cols.astype(np.int64),
        chain.twist_cols.astype(np.int64),
        chain.frames,
        chain.axes_t,
        spec_path,
    )


def _controlled_mask(state: _State, chains: tuple[int, ...]) -> np.ndarray:
    """True for the joints the given chains move, shape (J,)."""
    mask = np.zeros(state.model.skeleton.n_joints, dtype=bool)
    for c in chains:
        chain = state.solvers[c]
        for g in range(len(chain.names)):
            mask[chain.paths[g, _spec_paths(chain)]] = True
    return mask


def _repair(state: _State, threshold: float, *, max_iter: int) -> None:
    """Re-solve, in time order, every frame a chain missed by more than ``threshold``,
    warm-started from the frame before.

    A cold start far from standing can settle in a wrong branch (an upper arm twisted
    the other way round, pinned at its limits). The frame before is (nearly always)
    right and close, so starting from it finds the right branch; a repaired frame then
    warm-starts the next one. The missed frames form runs of consecutive frames: the
    k-th frame of every run is solved in one batch, so a file costs as many batched
    solves as its longest run, not one per frame. A new solution is kept only where it
    lowers the error, and a run stops at its first frame where it does not: the frames
    after it would start from a posture the warm start could not improve either. Targets
    no posture reaches (re-sampled trajectories whose effectors drift apart) miss on
    every frame; without the stop the whole clip was one run, solved one frame at a time
    (``bench/bench_ik.py`` prints the per-frame time of both).
    """
    for c, chain in enumerate(state.solvers):
        names = [t for names in chain.targets for t in names]
        worst = np.max([state.errors[t] for t in names], axis=0)
        bad = np.flatnonzero(worst > threshold)
        bad = bad[bad > 0]
        if bad.size == 0:
            continue
        # position of each missed frame in its run of consecutive missed frames
        run_start = np.concatenate([[True], np.diff(bad) > 1])
        first = np.maximum.accumulate(np.where(run_start, np.arange(bad.size), 0))
        rank = np.arange(bad.size) - first
        run = np.cumsum(run_start) - 1
        stopped = np.zeros(int(run[-1]) + 1, dtype=bool)
        later = tuple(range(c, len(state.solvers)) if c == 0 else (c,))
        for k in range(int(rank.max()) + 1):
            chosen = (rank == k) & ~stopped[run]
            if not chosen.any():
                break
            frames = bad[chosen]
            saved_local = state.local[frames].copy()
            saved_theta = [th[frames].copy() for th in state.theta]
            saved_errors = {t: e[frames].copy() for t, e in state.errors.items()}
            _solve_frames(state, frames, cold=False, max_iter=max_iter, chains=later)
            now = np.max([state.errors[t][frames] for t in names], axis=0)
            worse = now >= worst[frames]
            back = frames[worse]
            stopped[run[chosen][worse | (now > threshold)]] = True
            state.local[back] = saved_local[worse]
            for th, old in zip(state.theta, saved_theta, strict=True):
                th[back] = old[worse]
            for t, old in saved_errors.items():
                state.errors[t][back] = old[worse]


def _smooth(state: _State, *, max_iter: int, frame_rate: float) -> None:
    """Smooth every chain's angles in time and solve all frames again from them.

    Segments solved side by side join where a segment's first frame, started cold,
    settles its redundant angles (how the clavicle and the chest share a reach, the
    knee's swivel) slightly differently from the end of the segment before: an isolated
    jump of the joints the targets do not fix. Filtering the angles over a few frames
    (a median drops outliers, a Gaussian spreads steps) gives postures close to solutions
    but smooth; one batched solve from them, its prior pulling towards them in the null
    space of the targets, reaches the targets again without bringing the jumps back.
    """
    n_frames = len(state.local)
    size = min(_median_size(frame_rate), n_frames - 1 + n_frames % 2)  # odd, <= F
    sigma = _SMOOTH_SIGMA * frame_rate
    median = _median_in_time
    if state.options["backend"] == "numba":  # the same values, compiled
        from synthesis.ik.median_kernel import median_in_time_compiled as median  # heavy: loads numba
    guide = [gaussian_filter1d(median(th, size), sigma, axis=0, mode="nearest") for th in state.theta]
    _solve_frames(state, np.arange(len(state.local)), cold=False, max_iter=max_iter, guide=guide)


def _median_in_time(theta: np.ndarray, size: int) -> np.ndarray:
    """Running median over ``size`` (odd) frames (axis 0, edges repeated) of every column
    of ``theta`` (F, ...): ``median_filter(theta, size=(size, 1, ...), mode="nearest")``
    to the bit (an odd window's median is one of its elements), as one partition of all
    windows: scipy's filter, one call per column, cost a reconstruction a thirtieth of
    its time in call overhead (:func:`_median_in_time_reference` is that version)."""
    if size % 2 != 1 or not 1 <= size:
        raise ValueError(f"`size` must be a positive odd number, got {size!r}")
    half = size // 2
    columns = theta.reshape(len(theta), -1)
    padded = np.concatenate([np.repeat(columns[:1], half, 0), columns, np.repeat(columns[-1:], half, 0)])
    windows = np.lib.stride_tricks.sliding_window_view(padded, size, axis=0)  # (F, C, size)
    return np.partition(windows, half, axis=-1)[..., half].reshape(theta.shape)


def _median_in_time_reference(theta: np.ndarray, size: int) -> np.ndarray:
    """:func:`_median_in_time` by scipy's 1-D median filter, column by column (the
    reference it is tested against)."""
    columns = theta.reshape(len(theta), -1).T
    out = np.empty_like(columns)
    for k, column in enumerate(columns):
        out[k] = median_filter(column, size=size, mode="nearest")
    return out.T.reshape(theta.shape)


def _median_size(frame_rate: float) -> int:
    """Odd number of frames of the smoothing median at ``frame_rate`` (frames/s)."""
    return int(2 * round(_SMOOTH_MEDIAN * frame_rate / 2) + 1)


def solve_in_pelvis_frame(
    model: BodyModel,
    targets: dict[str, np.ndarray],
    *,
    fixed: np.ndarray,
    segment: int,
    max_iter: int,
    first_iter: int,
    tol: float,
    prior: float,
    repair: float,
    initial: dict[str, np.ndarray] | None = None,
    frame_rate: float = 30.0,
    offsets: np.ndarray | None = None,
    backend: str = "numba",
    prior_to: dict[str, np.ndarray] | None = None,
) -> PostureSolution:
    """Solve every chain over all frames, each posture warm-started from the previous one.

    Parameters
    ----------
    model : BodyModel
    targets : dict of str to array of shape (F, 3), file unit
        Every target of :data:`TARGET_WEIGHTS`, in the pelvis's local frame.
    fixed : array of shape (J, 3, 3)
        Local rotations of the joints no chain moves.
    segment : int
        Frames per segment (see Notes).
    max_iter, first_iter : int
        LM iterations at most for a warm-started posture, and for a segment's first one.
    tol : float, file unit
        Target distance and step size at which a posture is done.
    prior : float
        Gain of the standing-posture prior (:func:`solve_postures`).
    repair : float, file unit
        Frames a chain misses by more than this are solved again, in time order,
        warm-started from the frame before (:func:`_repair`).
    initial : dict of str to array of shape (n,), optional
        Angles of each chain that start every segment (default: the standing guess).
    frame_rate : float, frames/s
        Sets the smoothing pass's window (:data:`_SMOOTH_SIGMA`, in seconds).
    offsets : array of shape (F, J, 3), optional, file unit
        Each frame's bone offsets (a file's per-frame translation channels); default the
        skeleton's rest offsets. The chains' kinematics and sphere radii follow them.
    backend : {"numba", "numpy"}
        The damped least squares's implementation (:func:`solve_postures`).
    prior_to : dict of str to array of shape (n,), optional, radians
        Per chain name, the posture the prior pulls towards instead of the standing one
        (:func:`synthesis.ik.habitual.habitual_torso`); cold starts still begin standing
        (starting the Bandai bows from a bent spine made their chest jerkier).

    Notes
    -----
    The recording is cut into segments of ``segment`` frames, solved side by side: first
    the first frame of every segment, from the standing posture, then the second frame of
    every segment, each warm-started from the solution of the frame before it, and so on.
    That is ``segment`` batched solves of ``F / segment`` postures each, every posture
    but a segment's first started from its predecessor. Thanks to the posture prior a
    segment's first frame converges to (nearly) the same posture a warm start would have
    given. A segment's first frame starts from the standing posture, its arms from the
    closed-form :func:`limb_guess`, so it finds the branch the recording is in. What
    remains of the joins (redundant angles settled slightly differently) is removed by a
    last batched pass from the angles smoothed in time (:func:`_smooth`).
    """
    solvers = chain_solvers(model)
    n_frames = len(next(iter(targets.values())))
    state = _State(
        model=model,
        solvers=solvers,
        below=_descendants(model),
        targets=targets,
        local=np.broadcast_to(fixed, (n_frames,) + fixed.shape).copy(),
        theta=[np.empty((n_frames, len(c.names), c.n)) for c in solvers],
        errors={t: np.empty(n_frames) for c in solvers for names in c.targets for t in names},
        iterations=np.zeros(n_frames, dtype=np.int64),
        initial=initial,
        options=dict(tol=tol, prior=prior, backend=backend),
        offsets=offsets,
        radius=None if offsets is None else [sphere_radii(model, chain, offsets) for chain in solvers],
        prior_to=None if prior_to is None else [prior_postures(chain, prior_to) for chain in solvers],
    )
    starts = np.arange(0, n_frames, max(1, segment))
    for step in range(max(1, segment)):
        frames = starts + step
        frames = frames[frames < n_frames]
        if frames.size:
            _solve_frames(state, frames, cold=step == 0, max_iter=first_iter if step == 0 else max_iter)
    _repair(state, repair, max_iter=first_iter)
    if n_frames >= 3:  # a short clip is smoothed over all its frames
        _smooth(state, max_iter=max_iter, frame_rate=frame_rate)
    errors = {t: e for t, e in state.errors.items() if t in TARGET_ROLES}
    angles = {
        name: state.theta[c][:, g] for c, chain in enumerate(solvers) for g, name in enumerate(chain.names)
    }
    local, iterations = state.local, state.iterations
    return PostureSolution(local=local, errors=errors, iterations=iterations, angles=angles)
