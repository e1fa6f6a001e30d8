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
(after IK of the whole output: 26), against 16 (13) for :mod:`synthesis.lgb_dynamic` and
0 for the paper's; KS at most 0.10 per dimension (dynamic: 0.35), novel share 0.97-1.00, longest
copied run 1.3 s. The fit of the four processes at the paper's 2.5 M frames: 9.6 CPU s
(``bench/bench_growth.py``). The misses left: still shares a few frames above the input's (a walk
that occupies the states as the capture does has as many still frames, give or take the
noise), and the demo actor's lower body up to 2.7x as fast: its feet are planted on about
a third of the frames and moving on the rest, so the median sits between the two modes
and moves with a few points of still share (0.32 in the capture, 0.23 here: the joins
move planted feet; at 90,000 frames the walked observations' own still share is 0.363
against the capture's 0.371). Proposals are Python (a kd-tree query of the walked and the
proposed state, :func:`jump_row`, :func:`acceptance`); the frames between two proposals
are :func:`_walk_segment`, the numpy reference, or with ``backend="numba"``
:func:`synthesis.lgb_walk_kernel.walk_segment_compiled`, the same steps compiled, bit for
bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from synthesis.lgb import LgbResult
from synthesis.lgb_checks import _as_generator, _check_fit, _check_int
from synthesis.lgb_dynamic import level_columns, velocity_states

__all__ = [
    "METHODS_TEXT",
    "WALK_NEIGHBOURS",
    "WalkModel",
    "acceptance",
    "join_weights",
    "jump_row",
    "jump_table",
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
    k : int
        Neighbours a jump is proposed among.
    tree : scipy.spatial.cKDTree
        Of ``states``. Neighbourhoods are found when a jump is proposed, from the walked
        state and the proposed one only (:func:`jump_row`): a few hundred queries for
        30,000 frames, where the neighbourhoods of every state took 113 CPU s per
        process at the paper's 2.5 M frames. :func:`jump_table` gives all of them, for
        inspection and tests on small models.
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
    k: int
    tree: cKDTree
    level_columns: np.ndarray
    order: int
    velocity_scale: float
    rows_cache: dict = field(default_factory=dict, repr=False)

    @property
    def n_states(self) -> int:
        return int(self.states.shape[0])


def jump_row(model: WalkModel, i: int) -> tuple[np.ndarray, np.ndarray]:
    """State ``i``'s ``k`` nearest other states (nearest first) and ``q(i -> them)``.

    The paper's Gaussian kernel of bandwidth the ``k``-th distance, normalised over the
    ``k``. Cached on the model: the walk asks again for states it revisits.
    """
    cached = model.rows_cache.get(i)
    if cached is not None:
        return cached
    distances, rows = model.tree.query(model.states[i], model.k + 1)
    own = rows == i
    drop = int(np.argmax(own)) if own.any() else model.k  # a duplicate came first: the farthest
    keep = np.arange(model.k + 1) != drop
    distances, rows = distances[keep], rows[keep].astype(np.int64)
    bandwidth = distances[-1] if distances[-1] > 0 else 1.0
    weights = np.exp(-0.5 * (distances / bandwidth) ** 2)
    out = (rows, weights / weights.sum())
    model.rows_cache[i] = out
    return out


def acceptance(model: WalkModel, i: int, m: int) -> float:
    """Metropolis-Hastings acceptance of the jump from ``i`` to its ``m``-th neighbour
    ``j``: ``min(1, q(j -> i) / q(i -> j))``, 0 when ``i`` is not among ``j``'s."""
    rows, proposal = jump_row(model, i)
    theirs, back = jump_row(model, int(rows[m]))
    hit = np.flatnonzero(theirs == i)
    return min(1.0, float(back[hit[0]]) / float(proposal[m])) if hit.size else 0.0


def jump_table(model: WalkModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every state's neighbours (S, k), proposal ``q`` (S, k) and acceptance (S, k), by
    :func:`jump_row` and :func:`acceptance` (for tests and inspection of small models)."""
    rows = np.array([jump_row(model, i)[0] for i in range(model.n_states)])
    proposal = np.array([jump_row(model, i)[1] for i in range(model.n_states)])
    accept = np.array([[acceptance(model, i, m) for m in range(model.k)] for i in range(model.n_states)])
    return rows, proposal, accept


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
    >>> model.n_states, model.path_starts.tolist(), jump_row(model, 0)[0].shape
    (396, [0, 198, 396], (10,))
    """
    neighbours = _check_int("neighbours", neighbours, 1)
    frames, paths, order = _check_fit(frames, paths, order, 1, 1)
    # C order: resample's column selection gives a Fortran-ordered array, and the compiled
    # loop is cached for one layout (compile-kernels would warm the other)
    frames = np.ascontiguousarray(frames)
    if not (np.isfinite(velocity_weight) and velocity_weight >= 0):
        raise ValueError(f"`velocity_weight` must be a non-negative number, got {velocity_weight!r}")
    level = level_columns(frames.shape[1], rate_columns)
    q = max(order, 2)
    windows = [np.lib.stride_tricks.sliding_window_view(p, q + 1) for p in paths if p.size > q]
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
    return WalkModel(
        frames=frames,
        states=states,
        state_frames=state_frames,
        successor_frames=successor_frames,
        next_state=next_state,
        path_starts=path_starts,
        k=min(neighbours, n_states - 1),
        tree=cKDTree(states),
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
        Who runs the frames between two proposals:
        :func:`synthesis.lgb_walk_kernel.walk_segment_compiled` or the numpy reference
        :func:`_walk_segment`; the same output bit for bit. The proposals themselves
        (:func:`jump_row`, :func:`acceptance`) are the same Python either way.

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
    if backend == "numba":
        from synthesis.lgb_walk_kernel import walk_segment_compiled as segment  # heavy: loads numba
    else:
        segment = _walk_segment
    uniforms = _as_generator(rng).random((4, n_frames))
    start = min(int(uniforms[0, 0] * model.n_states), model.n_states - 1)
    order, n_dims = model.order, model.frames.shape[1]
    is_rate = np.ones(n_dims, dtype=bool)
    is_rate[model.level_columns] = False
    n_out = max(n_frames - order, 0)
    walk = _WalkState(n_out, n_dims, len(model.path_starts) - 1, start, block, join)
    weights = join_weights(join)
    fixed = (model.frames, model.state_frames, model.successor_frames, model.next_state, model.path_starts)
    proposals, rejected = 0, 0
    while True:
        t, walk.lead, walk.left, walk.ramp = segment(
            *fixed, is_rate, weights, uniforms, order, block, float(pull),
            walk.t, walk.lead, walk.left, walk.ramp, walk.offset, walk.gap, walk.spent, walk.out, walk.walked,
        )  # fmt: skip
        walk.t = t
        if t >= n_out:
            break
        # a jump is due at frame t: drawn from the walked state's neighbourhood, accepted
        # with the Metropolis-Hastings probability
        u = uniforms[:, t + order]
        walk.proposed[t] = True
        proposals += 1
        rows, proposal = jump_row(model, walk.lead)
        cumulative = np.cumsum(proposal)
        m = min(int(cumulative.searchsorted(u[1] * cumulative[-1], "right")), model.k - 1)
        if u[2] < acceptance(model, walk.lead, m):
            other = int(rows[m])
            walk.offset += (
                model.frames[model.state_frames[walk.lead, 0]] - model.frames[model.state_frames[other, 0]]
            )
            walk.lead = other
        else:
            rejected += 1
        walk.left = block
    first = model.state_frames[start, :order][::-1][:n_frames]  # oldest first
    out = np.empty((n_frames, n_dims))
    source = np.empty(n_frames, dtype=np.int64)
    previous = np.empty(n_frames, dtype=np.int64)
    out[: len(first)] = model.frames[first]
    source[: len(first)] = previous[: len(first)] = first
    out[order:], source[order:] = walk.out, model.successor_frames[walk.walked]
    previous[order:] = model.state_frames[walk.walked, 0]
    neighbours = np.zeros(n_frames, dtype=np.int64)
    neighbours[order:][walk.proposed] = model.k
    return LgbResult(
        out, source, neighbours, np.ones(n_frames, dtype=np.int64), searches=proposals, fallbacks=rejected,
        previous=previous,
    )  # fmt: skip


class _WalkState:
    """What the walk carries from one segment to the next (arrays changed in place)."""

    def __init__(self, n_out: int, n_dims: int, n_paths: int, start: int, block: int, join: int) -> None:
        self.out = np.empty((n_out, n_dims))
        self.walked = np.empty(n_out, dtype=np.int64)
        self.proposed = np.zeros(n_out, dtype=bool)
        self.offset = np.zeros(n_dims)  # left by jumps, decaying by `pull`
        self.gap = np.zeros(n_dims)  # left by a join, ramped away
        self.spent = np.zeros(n_paths, dtype=np.int64)  # frames walked on each path
        self.t, self.lead, self.left, self.ramp = 0, int(start), int(block), int(join)


def _walk_segment(
    frames, state_frames, successor_frames, next_state, path_starts, is_rate, weights, uniforms, order,
    block, pull, t, lead, left, ramp, offset, gap, spent, out, walked,
):  # fmt: skip
    """The numpy reference of the frames between two proposals: from frame ``t`` until a
    jump is due (``left`` reaches 0) or the output is full; returns ``(t, lead, left,
    ramp)`` and fills ``out``, ``walked``, ``offset``, ``gap``, ``spent`` in place."""
    n_out = out.shape[0]
    lengths = np.diff(path_starts)
    total = int(lengths.sum())
    while t < n_out and left > 0:
        offset *= 1.0 - pull
        offset[is_rate] = 0.0
        successor = frames[successor_frames[lead]]
        frame = successor + offset
        if ramp < len(weights):
            frame += weights[ramp] * gap
            ramp += 1
        frame[is_rate] = successor[is_rate]
        out[t], walked[t] = frame, lead
        spent[np.searchsorted(path_starts, lead, "right") - 1] += 1
        lead = int(next_state[lead])
        left -= 1
        if lead < 0:
            # the recording that lags most behind its share of the capture, exactly
            # (integers); ties by the fourth draw
            deficit = lengths * spent.sum() - spent * total
            ties = np.flatnonzero(deficit == deficit.max())
            path = int(ties[min(int(uniforms[3, t + order] * len(ties)), len(ties) - 1)])
            lead, left = int(path_starts[path]), block
            gap[:] = frame - offset - frames[state_frames[lead, 0]]
            gap[is_rate] = 0.0
            ramp = 0
        t += 1
    return t, lead, left, ramp
