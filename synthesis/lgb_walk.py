"""The walk over the observed states: the capture's occupancy, hence its dynamics.

Issue 11 measured :mod:`synthesis.lgb_dynamic` on ``bench/bench_lgb_dynamics.py``: its
output moves like the recorded steps it draws, but it dwells in the wrong places (18 of 40
process x input pairs met every dynamics target at 30,000 frames;
``synthesis/lgb_dynamic_findings.md``). Two causes were measured there, and this module
removes both:

1. **The closed trajectories** (section 5.3 of Carreno-Medrano, Gibet & Marteau, 2018)
   replace each recording's first and last 1.25 s by cross-fades, one per visit: on the
   Bandai files (3-11 s at 30 fps) that is most of a recording, and the cross-faded
   states already move unlike the capture (Bandai ``normal`` lower body 13.5 against
   6.8 file units / s). *[dep]* Here every recording is kept whole: the walk follows a
   recording from its first state to its last, then continues at the first state of the
   recording whose share of the output lags most behind its share of the capture's
   frames (ties drawn at random), and the gap between the two poses is removed from the
   output by a minimum-jerk ramp over ``join`` frames (0.8 s), not by frames of a
   cross-fade. Each recording is then walked in proportion to its length, to within one
   recording's length, whatever the seed.
2. **The neighbourhood draw favours dense states** (a state lying in many
   neighbourhoods is drawn from many places), so the chain dwelt on held poses. *[dep]*
   Here the draw is a Metropolis-Hastings step whose stationary distribution is uniform
   over the observed states: from the walk's own observed state ``i`` a neighbour ``j``
   of its ``k`` nearest (the paper's Gaussian kernel, of bandwidth the ``k``-th
   distance) is proposed with probability ``q(i -> j)`` and accepted with probability
   ``min(1, q(j -> i) / q(i -> j))`` (0 when ``i`` is not among ``j``'s ``k``
   nearest); rejected, the walk stays on its path. Following a path preserves the
   uniform distribution too (each state has one predecessor), so the walk visits every
   observed state equally often in the long run: the output's occupancy is the
   capture's, and with it the speed, acceleration and still share of its frames.

Emission is that of :mod:`synthesis.lgb_dynamic`, with one member: each frame adds the
walk's recorded step, so the output moves like the capture, and the offset to the walked
observation left by an accepted jump (the difference between the two states, the source of
novelty) decays by ``pull`` per frame. The state is ``lgb_dynamic``'s, positions and
velocity, so a jump goes to a state moving the same way. *[dep: no grid cells, one
member; the paper draws a cell of the neighbourhood and emits its barycentre]*

Measured (``bench/bench_lgb_dynamics.py``, 30,000 frames, seed 11, the three methods in
one run): every dynamics target of issue 11 met on 31 of the 40 process x input pairs
(after IK of 60 s: 21), against 16 (11) for :mod:`synthesis.lgb_dynamic` and 0 for the
paper's; KS at most 0.10 per dimension (dynamic: 0.35), novel share 0.97-1.00, longest
copied run 1.3 s. The misses left: still shares a few frames above the input's (a walk
that occupies the states as the capture does has as many still frames, give or take the
noise), and the demo actor's lower body up to 2.7x as fast: its feet are planted on about
a third of the frames and moving on the rest, so the median sits between the two modes
and moves with a few points of still share (0.32 in the capture, 0.23 here: the offsets
left by jumps slide the planted feet). The loop below is the numpy reference;
``backend="numba"`` runs
:func:`synthesis.lgb_walk_kernel.walk_compiled`, the same steps compiled, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from synthesis.lgb import LgbResult
from synthesis.lgb_checks import _as_generator, _check_int
from synthesis.lgb_dynamic import level_columns, velocity_states

__all__ = [
    "METHODS_TEXT",
    "WALK_NEIGHBOURS",
    "WalkModel",
    "join_weights",
    "lgb_walk_fit",
    "lgb_walk_generate",
]

# Neighbours a jump is proposed among: at 30 fps about 0.3 s of one pass, or a few passes
# of a repeated movement (bench/bench_lgb_dynamics.py: 5 and 20 met fewer targets).
WALK_NEIGHBOURS = 10

# What a report's methods paragraph says of re-sampled stimuli made by this module.
METHODS_TEXT = (
    "Re-sampled stimuli were generated with a variant of the Local Grid Bootstrap of Carreno-Medrano, "
    "Gibet and Marteau (2018) that keeps the capture's dynamics: states hold the velocities besides the "
    "positions; every 0.3 s a jump to one of the 10 nearest observed states is proposed with the paper's "
    "Gaussian kernel and accepted with the Metropolis-Hastings probability that makes every observed "
    "state equally likely (instead of drawing a grid cell's barycentre at every frame); between jumps the "
    "motion follows the recorded steps, the offset left by a jump decaying over 0.65 s; recordings are "
    "kept whole, each followed by the one whose share of the output lags most behind its share of the "
    "capture, with a 0.8 s minimum-jerk join instead of the paper's cross-faded closed trajectories."
)


@dataclass(frozen=True, eq=False)
class WalkModel:
    """Observed states with velocity and their Metropolis-Hastings jumps.

    Attributes
    ----------
    frames : float array of shape (M, D), file unit
    states : float array of shape (S, p * D + L)
        ``(X_i, ..., X_{i-p+1}, c V_i)``, as :class:`synthesis.lgb_dynamic.DynamicModel`.
    state_frames : int array of shape (S, q)
        Rows of ``frames`` of each state's frames, newest first (``q = max(p, 2)``).
    successor_frames : int array of shape (S,)
    next_state : int array of shape (S,)
        The state following along its path, -1 at a path's last state.
    path_starts : int array of shape (P + 1,)
        States of path ``r`` are ``path_starts[r]:path_starts[r + 1]``.
    neighbours : int array of shape (S, k)
        Each state's ``k`` nearest other states, nearest first.
    proposal : float array of shape (S, k)
        ``q(i -> neighbours[i, m])``, each row summing to 1.
    acceptance : float array of shape (S, k)
        ``min(1, q(j -> i) / q(i -> j))`` for ``j = neighbours[i, m]`` (0 where ``i`` is
        not among ``j``'s neighbours). Both are stored so the loops draw without ``exp``
        or ``log``, whose last bit differs between numpy and numba.
    level_columns : int array
        Columns emitted by increments (the others are rates, taken as observed).
    order : int
    velocity_scale : float
        ``c``.
    """

    frames: np.ndarray
    states: np.ndarray
    state_frames: np.ndarray
    successor_frames: np.ndarray
    next_state: np.ndarray
    path_starts: np.ndarray
    neighbours: np.ndarray
    proposal: np.ndarray
    acceptance: np.ndarray
    level_columns: np.ndarray
    order: int
    velocity_scale: float

    @property
    def n_states(self) -> int:
        return int(self.states.shape[0])


def _paths(frames: np.ndarray, paths: Sequence[np.ndarray] | None) -> list[np.ndarray]:
    if paths is None:
        return [np.arange(len(frames))]
    out = []
    for path in paths:
        path = np.asarray(path)
        if path.ndim != 1 or not np.issubdtype(path.dtype, np.integer):
            raise ValueError("each path must be a 1-D integer array of rows of `frames`")
        if path.size and (path.min() < 0 or path.max() >= len(frames)):
            raise ValueError(f"a path indexes outside `frames` (0..{len(frames) - 1})")
        out.append(path.astype(np.int64))
    return out


def _nearest_others(states: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Distances and rows (S, k) of each state's k nearest states other than itself."""
    distances, rows = cKDTree(states).query(states, k + 1)
    own = rows == np.arange(len(states))[:, None]
    own[~own.any(axis=1), -1] = True  # a duplicate came first: drop the farthest instead
    keep = ~own
    return distances[keep].reshape(-1, k), rows[keep].reshape(-1, k)


def _reverse(neighbours: np.ndarray, proposal: np.ndarray, chunk: int = 65_536) -> np.ndarray:
    """``q(j -> i)`` for each ``j = neighbours[i, m]`` (0 if i is not among j's neighbours)."""
    n, k = neighbours.shape
    out = np.zeros((n, k))
    for lo in range(0, n, chunk):
        rows = np.arange(lo, min(lo + chunk, n))
        theirs = neighbours[neighbours[rows]]  # (c, k, k): the neighbours of my neighbours
        hit = theirs == rows[:, None, None]
        found = hit.any(axis=2)
        where = hit.argmax(axis=2)
        back = proposal[neighbours[rows], where]
        out[rows] = np.where(found, back, 0.0)
    return out


def lgb_walk_fit(
    frames: np.ndarray,
    paths: Sequence[np.ndarray] | None = None,
    *,
    order: int = 1,
    neighbours: int = WALK_NEIGHBOURS,
    rate_columns: Sequence[int] = (),
    velocity_weight: float = 1.0,
) -> WalkModel:
    """The observed states of ``paths`` and the jumps between them.

    Parameters
    ----------
    frames : float array of shape (M, D), file unit
    paths : sequence of int arrays, optional
        The recordings, each a contiguous walk through ``frames`` (default: one walk in
        row order). Paths shorter than ``max(order, 2) + 1`` frames hold no state.
    order : int
        ``p``: frames of the state (besides the velocity).
    neighbours : int
        ``k``, capped at the number of states minus one.
    rate_columns : sequence of int
        Per-frame rates (e.g. the root's displacement): no velocity, emitted as observed.
    velocity_weight : float
        Weight of the velocity against the position in the state distance.

    Examples
    --------
    >>> t = np.linspace(0, 8 * np.pi, 400)
    >>> model = lgb_walk_fit(np.c_[np.cos(t), np.sin(t)], [np.arange(200), np.arange(200, 400)])
    >>> model.n_states, model.path_starts.tolist(), model.neighbours.shape
    (396, [0, 198, 396], (396, 10))
    """
    # C order: resample's column selection gives a Fortran-ordered array, and the compiled
    # loop is cached for one layout (compile-kernels would warm the other)
    frames = np.ascontiguousarray(frames, dtype=np.float64)
    if frames.ndim != 2 or not np.all(np.isfinite(frames)):
        raise ValueError(f"`frames` must be a finite (M, D) array, got shape {frames.shape}")
    order = _check_int("order", order, 1)
    neighbours = _check_int("neighbours", neighbours, 1)
    if not (np.isfinite(velocity_weight) and velocity_weight >= 0):
        raise ValueError(f"`velocity_weight` must be a non-negative number, got {velocity_weight!r}")
    level = level_columns(frames.shape[1], rate_columns)
    q = max(order, 2)
    windows = [
        np.lib.stride_tricks.sliding_window_view(p, q + 1) for p in _paths(frames, paths) if p.size > q
    ]
    if not windows:
        raise ValueError(f"no path is longer than {q} frames: no observed succession with a velocity")
    lengths = np.array([len(w) for w in windows])
    path_starts = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    stacked = np.concatenate(windows)
    state_frames = np.ascontiguousarray(stacked[:, -2::-1])  # newest first
    successor_frames = np.ascontiguousarray(stacked[:, -1])
    n_states = len(stacked)
    if n_states < 2:
        raise ValueError("the paths hold a single state: nothing to jump to")
    next_state = np.arange(1, n_states + 1, dtype=np.int64)
    next_state[path_starts[1:] - 1] = -1
    states, scale = velocity_states(frames, state_frames, level, order, velocity_weight)
    k = min(neighbours, n_states - 1)
    distances, rows = _nearest_others(states, k)
    bandwidth = distances[:, -1:]
    weights = np.exp(-0.5 * (distances / np.where(bandwidth > 0, bandwidth, 1.0)) ** 2)
    proposal = weights / weights.sum(axis=1, keepdims=True)
    return WalkModel(
        frames=frames,
        states=states,
        state_frames=state_frames,
        successor_frames=successor_frames,
        next_state=next_state,
        path_starts=path_starts,
        neighbours=np.ascontiguousarray(rows, dtype=np.int64),
        proposal=np.ascontiguousarray(proposal),
        acceptance=np.minimum(1.0, _reverse(rows, proposal) / proposal),
        level_columns=level,
        order=order,
        velocity_scale=scale,
    )


def join_weights(n: int) -> np.ndarray:
    """Share of a join's gap left after each of its ``n`` frames: ``1 - s(u)``, ``s`` the
    minimum-jerk profile ``10 u^3 - 15 u^4 + 6 u^5`` at ``u = 1/n, ..., 1`` (ends at 0).

    >>> join_weights(4).round(3).tolist()
    [0.896, 0.5, 0.104, 0.0]
    """
    u = np.arange(1, _check_int("n", n, 1) + 1) / n
    return 1.0 - u**3 * (10.0 - 15.0 * u + 6.0 * u * u)


def lgb_walk_generate(
    model: WalkModel,
    n_frames: int,
    *,
    rng: np.random.Generator | int | None = None,
    block: int = 9,
    pull: float = 0.05,
    join: int = 15,
    backend: str = "numba",
) -> LgbResult:
    """Generate ``n_frames`` frames by the walk (see the module docstring).

    Parameters
    ----------
    model : WalkModel
    n_frames : int
    rng : numpy.random.Generator, int or None
        Four uniform draws per frame, all drawn up front (the start, the proposal, its
        acceptance, the tie between lagging recordings).
    block : int
        Frames between proposed jumps (0.3 s in :mod:`synthesis.resample`).
    pull : float in (0, 1]
        Share of a jump's offset removed per frame.
    join : int
        Frames of the minimum-jerk ramp that removes the gap where one recording's end
        continues into another's start.
    backend : {"numba", "numpy"}
        :func:`synthesis.lgb_walk_kernel.walk_compiled` or the numpy reference; the same
        output bit for bit.

    Returns
    -------
    LgbResult
        ``source``: row of ``frames`` of the walked state's successor at each frame,
        ``previous`` that of the state itself; ``neighbours`` is ``k`` at the frames a
        jump was proposed (0 elsewhere), ``cell_sizes`` 1; ``searches`` the proposals and
        ``fallbacks`` the rejected ones.

    Examples
    --------
    >>> t = np.linspace(0, 20 * np.pi, 2000)
    >>> model = lgb_walk_fit(np.c_[np.cos(t), np.sin(t)])
    >>> out = lgb_walk_generate(model, 500, rng=0, backend="numpy")
    >>> out.frames.shape, bool(np.abs(np.hypot(*out.frames.T) - 1).max() < 0.05)
    ((500, 2), True)
    """
    n_frames = _check_int("n_frames", n_frames, 1)
    block = _check_int("block", block, 1)
    join = _check_int("join", join, 1)
    if not (np.isfinite(pull) and 0.0 < pull <= 1.0):
        raise ValueError(f"`pull` must lie in (0, 1], got {pull!r}")
    if backend not in ("numba", "numpy"):
        raise ValueError(f"`backend` must be 'numba' or 'numpy', got {backend!r}")
    uniforms = _as_generator(rng).random((4, n_frames))
    start = min(int(uniforms[0, 0] * model.n_states), model.n_states - 1)
    weights = join_weights(join)
    is_rate = np.ones(model.frames.shape[1], dtype=bool)
    is_rate[model.level_columns] = False
    args = (
        model.frames,
        model.state_frames,
        model.successor_frames,
        model.next_state,
        model.path_starts,
        model.neighbours,
        np.cumsum(model.proposal, axis=1),
        model.acceptance,
        is_rate,
        weights,
        uniforms,
        start,
        model.order,
        block,
        float(pull),
    )
    if backend == "numba":
        from synthesis.lgb_walk_kernel import walk_compiled  # heavy: loads numba

        frames, walked, proposed, rejected = walk_compiled(*args)
    else:
        frames, walked, proposed, rejected = _walk(*args)
    order = model.order
    first = model.state_frames[start, :order][::-1][:n_frames]  # oldest first
    out = np.empty((n_frames, model.frames.shape[1]))
    source = np.empty(n_frames, dtype=np.int64)
    previous = np.empty(n_frames, dtype=np.int64)
    out[: len(first)] = model.frames[first]
    source[: len(first)] = previous[: len(first)] = first
    out[order:], source[order:] = frames, model.successor_frames[walked]
    previous[order:] = model.state_frames[walked, 0]
    neighbours = np.zeros(n_frames, dtype=np.int64)
    neighbours[order:][proposed] = model.neighbours.shape[1]
    return LgbResult(
        out,
        source,
        neighbours,
        np.ones(n_frames, dtype=np.int64),
        searches=int(np.count_nonzero(proposed)),
        fallbacks=int(rejected),
        previous=previous,
    )


def _walk(
    frames, state_frames, successor_frames, next_state, path_starts, neighbours, cumulative,
    acceptance, is_rate, weights, uniforms, start, order, block, pull,
):  # fmt: skip
    """The numpy reference loop: frames (N - p, D), walked states, proposal flags, rejections."""
    n_out = max(uniforms.shape[1] - order, 0)
    n_dims, k = frames.shape[1], neighbours.shape[1]
    lengths = np.diff(path_starts)
    total = int(lengths.sum())
    spent = np.zeros(len(lengths), dtype=np.int64)
    path_of = np.repeat(np.arange(len(lengths)), lengths)
    out = np.empty((n_out, n_dims))
    walked = np.empty(n_out, dtype=np.int64)
    proposed = np.zeros(n_out, dtype=bool)
    rejected = 0
    offset = np.zeros(n_dims)  # left by jumps, decaying by `pull`
    gap = np.zeros(n_dims)  # left by a join, ramped away by `weights`
    ramp = len(weights)  # frames into the current join (len: none)
    lead, left = start, block
    for t in range(n_out):
        u = uniforms[:, t + order]
        if left == 0:
            left = block
            proposed[t] = True
            row = cumulative[lead]
            m = min(int(row.searchsorted(u[1] * row[-1], "right")), k - 1)
            if u[2] < acceptance[lead, m]:
                other = int(neighbours[lead, m])
                offset += frames[state_frames[lead, 0]] - frames[state_frames[other, 0]]
                lead = other
            else:
                rejected += 1
        offset *= 1.0 - pull
        offset[is_rate] = 0.0
        successor = frames[successor_frames[lead]]
        frame = successor + offset
        if ramp < len(weights):
            frame += weights[ramp] * gap
            ramp += 1
        frame[is_rate] = successor[is_rate]
        out[t], walked[t] = frame, lead
        path = path_of[lead]
        spent[path] += 1
        lead = int(next_state[lead])
        left -= 1
        if lead < 0:
            # the recording that lags most behind its share of the capture, exactly
            # (integers); ties by the fourth draw
            deficit = lengths * (spent.sum()) - spent * total
            ties = np.flatnonzero(deficit == deficit.max())
            path = int(ties[min(int(u[3] * len(ties)), len(ties) - 1)])
            lead, left = int(path_starts[path]), block
            gap = frame - offset - frames[state_frames[lead, 0]]
            gap[is_rate] = 0.0
            ramp = 0
    return out, walked, proposed, rejected
