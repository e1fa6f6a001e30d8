"""The Local Grid Bootstrap with the capture's dynamics: increments, velocity, short blocks.

:func:`synthesis.lgb.lgb_generate` follows section 5.2.1 of Carreno-Medrano, Gibet &
Marteau (2018): from the generated state ``y`` it emits the *barycentre of the observed
successors* in a drawn grid cell, at every frame. Measured with
``bench/bench_lgb_dynamics.py`` (30,000 frames), its output accelerates 4-24 times as much
as the Bandai capture (30 fps) and 10-750 times as much as the demo actor (200 fps), and
its pelvis height reverses on 55-65 % of the frames (the capture: 13-23 % at 30 fps, 1 %
at 200 fps). The causes, each measured by changing it alone in a prototype (Bandai
``happy``, 3,000 frames; acceleration as a multiple of the capture's, per process):

1. **Absolute successors.** A neighbourhood of 50-100 observations spans far more than
   one frame's motion, and each frame is the successors of a freshly drawn cell: the
   output jumps by about a cell's width every frame (7-15x). Emitting the current frame
   plus the cell's mean *increment* ``X_{i+1} - X_i`` instead: 0.9-7x, the lower body
   still 19x and the reversals 50 % (its root was still copied, cause 4).
2. **A state without velocity.** The state ``(X_t)`` (order 1) cannot tell a hand going
   up from one coming down; the neighbourhood mixes both and the increments drawn from
   it point either way. With the velocity in the state, ``(X_t, c V_t)``: 1.3-3.7x,
   reversals 45 %.
3. **A new draw every frame.** Drawing a cell once per *block* of ``block`` frames and
   moving its members along their own recorded paths meanwhile: 0.5-2.2x, reversals
   10-16 % against the capture's 16 %.
4. **The root handled apart.** The root copied from one drawn observation per frame
   jumps between observations of different heights; here its height follows the drawn
   observation's increments like any level (its per-frame displacements, rates, are
   still the drawn observation's own), and :mod:`synthesis.resample` integrates the
   pelvis tilt the same way.

Two more biases showed once the jitter was gone, both in *where* the chain dwells: where
recorded paths branch (the end of a recording continues into a transition to every
recording) the members must take a branch at random, not the first one (which sent the
demo actor's chain back to its first clip); and the neighbourhood floor ``k_min = 50``
reaches out of sparse (fast) regions into dense (slow) ones but not back, so the chain
dwelt on slow motion (:data:`synthesis.resample.DYNAMIC_NEIGHBOURS` uses 5).

What still misses (issue 11; ``bench/bench_lgb_dynamics.py``, 30,000 frames, seed 11: 18
of 40 process x input pairs meet every target, the speed 29, the acceleration 31, the
still share 28, the reversals, KS and novelty all 40) is *where* the chain dwells, not
how it emits: the output moves like the recorded steps it draws. Its measured causes (the
closed trajectories of section 5.3, the neighbourhood draw's preference for dense
regions) and four fixes tried and not kept (a re-weighted draw, recordings kept whole in
the transitions, the k-nearest-neighbour bootstrap of Lall & Sharma, queried from the
observations), each with its figures, are in ``synthesis/lgb_dynamic_findings.md``.

The algorithm, per process (departures from the paper's step list in :mod:`synthesis.lgb`
marked *[dep]*):

* **State** ``Y_t = (X_t, ..., X_{t-p+1}, c V_t)``, ``V_t = X_t - X_{t-1}`` over the
  *level* columns (positions; not the ``rate_columns``, which are already per-frame
  quantities), ``c = velocity_weight * rms(X - mean X) / rms(V)`` so that position and
  velocity weigh alike in the distance. *[dep: the paper's state has no velocity]*
* **Neighbourhood, kernel, grid**: as the paper (``k_min`` to ``k_max`` neighbours, global
  radius ``r0``, Gaussian kernel of bandwidth the radius, 3 subdivisions per dimension),
  the grid over the successors' frames and velocities.
* **Block** *[dep]*: the drawn cell's members are kept for ``block`` frames; after each
  frame each member moves to the observed state that follows it along its path, the
  branch drawn at random where paths part (the end of a recording continues into a
  transition to every recording: always taking the first would favour the first input).
* **Next frame** *[dep]*: level columns ``x = y + mean(X_{m+1} - X_m)``, then pulled a
  share ``pull`` of the way towards ``mean(X_{m+1})`` (the members' own successors), so
  the offset between the chain and the observations decays instead of drifting away
  (``pull = 1`` is the paper's barycentre); rate columns take ``mean(X_{m+1})``;
  ``observed_columns`` take the same from the drawn member alone (the paper's "root
  from the observed sample").

Neighbours are found by a full scan of the observed states, at block starts only (once
every ``block`` frames, so a few hundred scans for thousands of frames), by distance then
row, with the squared distances added in the order of :mod:`synthesis.lgb_search`. The
loop below is the numpy reference; ``backend="numba"`` runs
:func:`synthesis.lgb_kernels.lgb_dynamic_compiled`, the same steps compiled, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from synthesis.lgb import LgbResult
from synthesis.lgb_checks import _check_fit, _check_int, _walk_arguments
from synthesis.lgb_index import global_radius, unique_rows
from synthesis.lgb_search import brute_force_query

__all__ = [
    "DYNAMIC_RADIUS_SAMPLE",
    "METHODS_TEXT",
    "DynamicModel",
    "level_columns",
    "lgb_dynamic_fit",
    "lgb_dynamic_generate",
    "velocity_states",
]

# States whose neighbour distance gives the global radius, at most: every state of an
# emotion of the demo actor (8,400 at 200 fps) or of the shared capture, a seeded sample
# of a larger database (the paper's: 2.5 M states, about 500,000 an emotion), where the
# exact distances of every state took most of the fit (lgb_dynamic_fit's docstring).
DYNAMIC_RADIUS_SAMPLE = 20_000

# What a report's methods paragraph says of re-sampled stimuli made by this module.
METHODS_TEXT = (
    "Re-sampled stimuli were generated with the Local Grid Bootstrap of Carreno-Medrano, Gibet and "
    "Marteau (2018), with three departures from its section 5.2.1 that keep the capture's dynamics: "
    "the state holds the velocities besides the positions, each frame adds the drawn neighbours' mean "
    "increment rather than copying their successors, and a drawn neighbourhood is followed along its "
    "recorded paths for 0.3 s before the next draw; the pelvis height and tilt are integrated the same way."
)


@dataclass(frozen=True, eq=False)
class DynamicModel:
    """Observed (state, successor) pairs with velocity, for :func:`lgb_dynamic_generate`.

    Attributes
    ----------
    frames : float array of shape (M, D), file unit
    states : float array of shape (S, p * D + L)
        ``(X_i, ..., X_{i-p+1}, c V_i)``, ``L`` the number of level columns.
    state_frames : int array of shape (S, q)
        Rows of ``frames`` of each state's frames, newest first (``q = max(p, 2)``: the
        velocity needs the frame before).
    successor_frames : int array of shape (S,)
    following : int array of shape (S,)
        Group of the observed states that can follow state ``i`` (those whose frames
        are ``i``'s shifted by its successor; several where paths branch, e.g. at the end
        of a recording, which every transition continues), -1 where none.
    group_start : int array of shape (G + 1,)
        States of group ``g`` are ``group_rows[group_start[g]:group_start[g + 1]]``.
    group_rows : int array of shape (S,)
    grid : float array of shape (S, D + L)
        What the grid is laid over: each successor's frame and ``c`` times its velocity.
    increments : float array of shape (S, D)
        ``X_{i+1} - X_i``.
    level_columns : int array
        Columns with a velocity in the state and emitted by increments.
    order, k_min, k_max : int
    radius : float
        ``r0``.
    velocity_scale : float
        ``c``.
    """

    frames: np.ndarray
    states: np.ndarray
    state_frames: np.ndarray
    successor_frames: np.ndarray
    following: np.ndarray
    group_start: np.ndarray
    group_rows: np.ndarray
    grid: np.ndarray
    increments: np.ndarray
    level_columns: np.ndarray
    order: int
    k_min: int
    k_max: int
    radius: float
    velocity_scale: float

    @property
    def n_dims(self) -> int:
        return int(self.frames.shape[1])

    @property
    def n_states(self) -> int:
        return int(self.states.shape[0])


def lgb_dynamic_fit(
    frames: np.ndarray,
    paths: Sequence[np.ndarray] | None = None,
    *,
    order: int = 1,
    k_min: int = 50,
    k_max: int = 100,
    rate_columns: Sequence[int] = (),
    velocity_weight: float = 1.0,
    radius_sample: int | None = None,
    rng: np.random.Generator | int | None = 0,
    backend: str = "numba",
) -> DynamicModel:
    """Collect the observed (state, successor) pairs with their velocities.

    Parameters
    ----------
    frames : float array of shape (M, D), file unit
    paths : sequence of int arrays, optional
        Contiguous walks through ``frames``; default one walk in row order.
    order : int
        ``p``: frames of the state (besides the velocity).
    k_min, k_max : int
        Neighbourhood size bounds, capped at the number of states.
    rate_columns : sequence of int
        Columns that are per-frame rates (e.g. the root's displacement since the previous
        frame): no velocity in the state, emitted as values, not increments.
    velocity_weight : float
        Weight of the velocity against the position in the state distance (0 leaves it
        out of the distance; it is still stored).
    radius_sample : int, optional
        Observed states whose ``(k_min + k_max) / 2``-th neighbour distance estimates the
        global radius ``r0`` when there are more (:mod:`synthesis.lgb_index`); default
        :data:`DYNAMIC_RADIUS_SAMPLE`: every state up to 20,000 and, on larger databases,
        a sample whose median lies within 1.6 percentiles of the exact one but for a
        probability of 1e-4 (:func:`synthesis.lgb_index.radius_quantile_bound`). The
        exact distances of every state grew as n^1.34 (2.2 CPU s for the four processes
        at 26,804 frames, 48 s at 252,279; 13.7 s with a sample of 50,000, 94 % of it the
        radius). More than :func:`synthesis.lgb.lgb_fit`'s
        1,500: the exact radius was most of the fit at 200 fps with the kd-tree (0.3-1.2 s per
        process of 8,400 states, ``bench/bench_lgb.py``; 0.1 s with the compiled search of
        :mod:`synthesis.lgb_radius`), but a sample of 1,500 (1-5 % smaller a radius on that
        data) met the dynamics targets of ``bench/bench_lgb_dynamics.py`` on 36 instead of
        42 of the demo actor's 80 emotion x process x seed cases (seeds 11-14), and one
        of 4,000 on 35.
    rng : numpy.random.Generator, int or None
        Draws that sample (a fixed seed by default: the same data give the same model).
    backend : {"numba", "numpy"}
        Who finds the radius's neighbour distances: the compiled search of
        :mod:`synthesis.lgb_radius` or scipy's kd-tree (the reference); the same radius
        to the bit.

    Examples
    --------
    >>> model = lgb_dynamic_fit(np.arange(10.0)[:, None] ** 2, k_min=2, k_max=4)
    >>> model.states[:2].round(3).tolist(), model.successor_frames[:2].tolist()
    ([[1.0, 2.913], [4.0, 8.738]], [2, 3])
    """
    frames, paths, order = _check_fit(frames, paths, order, k_min, k_max)
    if not (np.isfinite(velocity_weight) and velocity_weight >= 0):
        raise ValueError(f"`velocity_weight` must be a non-negative number, got {velocity_weight!r}")
    level = level_columns(frames.shape[1], rate_columns)
    q = max(order, 2)
    rows = [sliding_window_view(path, q + 1) for path in paths if path.size > q]
    if not rows:
        raise ValueError(f"no path is longer than {q} frames: no observed succession with a velocity")
    windows, _ = unique_rows(np.concatenate(rows, axis=0))  # np.unique's rows and order
    state_frames = np.ascontiguousarray(windows[:, -2::-1])  # newest first
    successor_frames = windows[:, -1]
    states, scale = velocity_states(frames, state_frames, level, order, velocity_weight)
    newest = frames[state_frames[:, 0]]
    successors = frames[successor_frames]
    n_states = len(states)
    k_min, k_max = min(k_min, n_states), min(k_max, n_states)
    sample = DYNAMIC_RADIUS_SAMPLE if radius_sample is None else radius_sample
    if backend not in ("numba", "numpy"):
        raise ValueError(f"`backend` must be 'numba' or 'numpy', got {backend!r}")
    search = "numba" if backend == "numba" else "kdtree"
    radius = global_radius(None, states, (k_min + k_max) // 2, sample=sample, rng=rng, backend=search)
    return DynamicModel(
        frames=frames,
        states=states,
        state_frames=state_frames,
        successor_frames=successor_frames,
        **_following(state_frames, successor_frames),
        grid=np.ascontiguousarray(np.column_stack([successors, scale * (successors - newest)[:, level]])),
        increments=np.ascontiguousarray(successors - newest),
        level_columns=level,
        order=order,
        k_min=k_min,
        k_max=k_max,
        radius=radius,
        velocity_scale=scale,
    )


def level_columns(n_dims: int, rate_columns: Sequence[int]) -> np.ndarray:
    """The columns of ``n_dims`` that are not ``rate_columns`` (checked), as int64."""
    rates = sorted({int(c) for c in rate_columns})
    if rates and (rates[0] < 0 or rates[-1] >= n_dims):
        raise ValueError(f"`rate_columns` must lie in [0, {n_dims}), got {list(rate_columns)}")
    return np.array([c for c in range(n_dims) if c not in rates], dtype=np.int64)


def velocity_states(
    frames: np.ndarray,
    state_frames: np.ndarray,
    level: np.ndarray,
    order: int,
    velocity_weight: float,
) -> tuple[np.ndarray, float]:
    """States ``(X_i, ..., X_{i-p+1}, c V_i)`` (S, p D + L) of the rows ``state_frames``
    (S, q, newest first) and ``c`` (see :class:`DynamicModel`)."""
    velocity = (frames[state_frames[:, 0]] - frames[state_frames[:, 1]])[:, level]
    spread = (
        float(np.sqrt(np.mean((frames[:, level] - frames[:, level].mean(axis=0)) ** 2)))
        if level.size
        else 0.0
    )
    rms = float(np.sqrt(np.mean(velocity**2))) if level.size else 0.0
    scale = velocity_weight * spread / rms if rms > 0 else 0.0
    positions = frames[state_frames[:, :order]].reshape(len(state_frames), -1)
    return np.ascontiguousarray(np.column_stack([positions, scale * velocity])), scale


def _following(state_frames: np.ndarray, successor_frames: np.ndarray) -> dict[str, np.ndarray]:
    """The states that can follow each state, grouped by their frames (see DynamicModel)."""
    n_states = len(state_frames)
    after = np.column_stack([successor_frames, state_frames[:, :-1]])
    keys, inverse = unique_rows(np.concatenate([state_frames, after]))
    own, wanted = inverse[:n_states], inverse[n_states:]
    rows = np.argsort(own, kind="stable")
    start = np.searchsorted(own[rows], np.arange(len(keys) + 1))
    present = start[wanted + 1] > start[wanted]
    return {
        "following": np.where(present, wanted, -1).astype(np.int64),
        "group_start": start.astype(np.int64),
        "group_rows": rows.astype(np.int64),
    }


def _cells(grid: np.ndarray, subdivisions: int) -> tuple[float, float, np.ndarray]:
    """Grid cell code of each row of ``grid`` (k, G), as :func:`synthesis.lgb.lgb_generate`."""
    half_cells = subdivisions / 2.0
    mean = np.add.accumulate(grid, axis=0)[-1] / float(len(grid))
    deviation = grid - mean
    scale = np.maximum(np.abs(deviation).max(axis=0), np.finfo(np.float64).tiny)
    scale = half_cells / scale
    cells = np.minimum(np.floor(deviation * scale + half_cells), float(subdivisions - 1))
    return cells @ (float(subdivisions) ** np.arange(grid.shape[1]))


def lgb_dynamic_generate(
    model: DynamicModel,
    n_frames: int,
    *,
    rng: np.random.Generator | int | None = None,
    block: int = 9,
    pull: float = 0.05,
    subdivisions: int = 3,
    observed_columns: Sequence[int] = (),
    start: int | None = None,
    backend: str = "numba",
) -> LgbResult:
    """Generate ``n_frames`` frames with the capture's dynamics (see the module docstring).

    Parameters
    ----------
    model : DynamicModel
        From :func:`lgb_dynamic_fit`.
    n_frames : int
    rng : numpy.random.Generator, int or None
        One uniform draw per block start is used, all drawn up front.
    block : int
        Frames per block (one neighbourhood draw per block; ~0.3 s of motion).
    pull : float in (0, 1]
        Share of the offset to the members' successors removed per frame (1: the
        paper's barycentre, no increments).
    subdivisions : int
        Grid cells per dimension (3 in the paper).
    observed_columns : sequence of int
        Columns taken from the drawn member alone instead of the cell's mean.
    start : int, optional
        Observed state the chain starts from; drawn at random by default.
    backend : {"numba", "numpy"}
        The compiled loop (:func:`synthesis.lgb_kernels.lgb_dynamic_compiled`) or the numpy
        reference below; the same output bit for bit.

    Returns
    -------
    LgbResult
        ``source`` is the row of ``frames`` of the drawn member's successor at each step
        (the member moves along its path within a block) and ``previous`` that of the
        member itself; ``neighbours`` is the neighbourhood size at block starts (0
        elsewhere), ``cell_sizes`` the members averaged.

    Examples
    --------
    >>> t = np.linspace(0, 20 * np.pi, 2000)
    >>> model = lgb_dynamic_fit(np.c_[np.cos(t), np.sin(t)])
    >>> out = lgb_dynamic_generate(model, 500, rng=0, backend="numpy")
    >>> out.frames.shape, bool(np.abs(np.hypot(*out.frames.T) - 1).max() < 0.05)
    ((500, 2), True)
    """
    n_frames = _check_int("n_frames", n_frames, 1)
    block = _check_int("block", block, 1)
    subdivisions = _check_int("subdivisions", subdivisions, 1)
    if not (np.isfinite(pull) and 0.0 < pull <= 1.0):
        raise ValueError(f"`pull` must lie in (0, 1], got {pull!r}")
    n_dims, order = model.n_dims, model.order
    if subdivisions ** model.grid.shape[1] >= 2**53:
        raise ValueError(f"`subdivisions` ** {model.grid.shape[1]} must stay below 2^53")
    observed, rng, start = _walk_arguments(model, observed_columns, backend, rng, start)
    uniforms = rng.random(n_frames)
    branches = rng.random(n_frames)  # which path a member takes where paths branch
    is_level = np.zeros(n_dims, dtype=bool)
    is_level[model.level_columns] = True
    if backend == "numba":
        from synthesis.lgb_kernels import lgb_dynamic_compiled  # heavy: loads numba

        frames, chosen, sizes, counts = lgb_dynamic_compiled(
            model.states,
            model.grid,
            model.increments,
            np.ascontiguousarray(model.frames[model.successor_frames]),
            model.following,
            model.group_start,
            model.group_rows,
            model.level_columns,
            is_level,
            observed,
            int(start),
            uniforms,
            branches,
            order,
            model.k_min,
            model.k_max,
            float(model.radius),
            float(model.velocity_scale),
            subdivisions,
            block,
            float(pull),
        )
    else:
        frames, chosen, sizes, counts = _generate(
            model, uniforms, branches, int(start), subdivisions, observed, block, pull
        )
    first = model.state_frames[start, :order][::-1][:n_frames]  # oldest first
    out = np.empty((n_frames, n_dims))
    source = np.empty(n_frames, dtype=np.int64)
    neighbours = np.zeros(n_frames, dtype=np.int64)
    cell_sizes = np.zeros(n_frames, dtype=np.int64)
    out[: len(first)], source[: len(first)] = model.frames[first], first
    if len(frames):
        out[order:], source[order:] = frames, model.successor_frames[chosen]
        neighbours[order:], cell_sizes[order:] = sizes, counts
    previous = source.copy()
    if len(frames):
        previous[order:] = model.state_frames[chosen, 0]
    searches = int(np.count_nonzero(neighbours))
    return LgbResult(out, source, neighbours, cell_sizes, searches=searches, fallbacks=0, previous=previous)


def _advance(model: DynamicModel, rows: np.ndarray, u: float) -> np.ndarray:
    """The states following ``rows`` along their paths, the branch chosen by ``u``; -1
    where a path ends."""
    group = model.following.take(rows)
    safe = np.maximum(group, 0)
    first = model.group_start.take(safe)
    count = model.group_start.take(safe + 1) - first
    pick = np.minimum((u * count).astype(np.int64), count - 1)
    return np.where(group >= 0, model.group_rows.take(first + np.maximum(pick, 0)), -1)


def _generate(
    model: DynamicModel,
    uniforms: np.ndarray,
    branches: np.ndarray,
    start: int,
    subdivisions: int,
    observed: np.ndarray,
    block: int,
    pull: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The numpy reference loop: frames (N - p, D), drawn members, sizes, cell counts."""
    n_frames, order, n_dims = len(uniforms), model.order, model.n_dims
    states_t = np.ascontiguousarray(model.states.T)
    successors = model.frames[model.successor_frames]
    increments, grid = model.increments, model.grid
    level, scale, radius0 = model.level_columns, model.velocity_scale, model.radius
    is_level = np.zeros(n_dims, dtype=bool)
    is_level[level] = True
    observed_level = observed[is_level[observed]]
    observed_rate = observed[~is_level[observed]]
    rate = np.flatnonzero(~is_level)
    y = model.states[start].copy()
    n_out = max(n_frames - order, 0)
    frames = np.empty((n_out, n_dims))
    chosen = np.empty(n_out, dtype=np.int64)
    sizes = np.zeros(n_out, dtype=np.int64)
    counts = np.empty(n_out, dtype=np.int64)
    members = np.empty(0, dtype=np.int64)
    lead, left = 0, 0
    for t in range(order, n_frames):
        out = t - order
        if left == 0:
            distances, nearest = brute_force_query(states_t, y, model.k_max)
            k = int(distances.searchsorted(radius0, "right"))
            k = model.k_min if k < model.k_min else model.k_max if k > model.k_max else k
            distances, nearest = distances[:k], nearest[:k]
            radius = float(distances[-1])
            if radius > 0:
                cumulative = distances * distances
                np.multiply(cumulative, -0.5 / (radius * radius), out=cumulative)
                np.exp(cumulative, out=cumulative)
                np.add.accumulate(cumulative, out=cumulative)
            else:
                cumulative = np.arange(1.0, k + 1.0)
            codes = _cells(grid.take(nearest, axis=0), subdivisions)
            drawn = int(cumulative.searchsorted(uniforms[t] * cumulative[-1], "right"))
            drawn = min(drawn, k - 1)
            members = nearest[codes == codes[drawn]]
            lead, left = int(nearest[drawn]), block
            sizes[out] = k
        n = float(len(members))
        mean_step = np.add.accumulate(increments.take(members, axis=0), axis=0)[-1] / n
        mean_next = np.add.accumulate(successors.take(members, axis=0), axis=0)[-1] / n
        current = y[:n_dims]
        frame = current + mean_step
        frame += pull * (mean_next - frame)
        frame[rate] = mean_next[rate]
        if observed_level.size:
            own = current[observed_level] + increments[lead, observed_level]
            frame[observed_level] = own + pull * (successors[lead, observed_level] - own)
        frame[observed_rate] = successors[lead, observed_rate]
        frames[out], chosen[out], counts[out] = frame, lead, len(members)
        velocity = scale * (frame[level] - current[level])
        y = np.concatenate([frame, y[: (order - 1) * n_dims], velocity])
        moved = _advance(model, np.append(members, lead), branches[t])
        left -= 1
        if np.any(moved < 0):
            left = 0  # a path ends: draw again (the members are not used before the draw)
        else:
            members, lead = moved[:-1], int(moved[-1])
    return frames, chosen, sizes, counts
