"""Local Grid Bootstrap (LGB): new trajectories from a Markov model of observed ones.

Section 5.2.1 of Carreno-Medrano, Gibet & Marteau (2018) resamples a trajectory as a
Markov chain of order ``p`` over the states ``Y_t = (X_t, X_{t-1}, ..., X_{t-p+1})``
(``X_t`` a D-dimensional frame, e.g. the 3D head position). One step, from the current
*generated* state ``y``:

1. **Neighbourhood.** Find the observed states ``Y_i`` nearest to ``y`` (see
   :mod:`synthesis.lgb_search` for how). The radius adapts so the neighbourhood holds between
   ``k_min = 50`` and ``k_max = 100`` observations: a global radius ``r0`` (the median,
   over the observed states, of the distance to their ``(k_min + k_max) / 2``-th nearest
   observed state; above 1,500 states, over a seeded sample of them, see
   :mod:`synthesis.lgb_index`) is used where it holds between ``k_min`` and ``k_max`` states; where it
   holds fewer it grows to the ``k_min``-th neighbour, where it holds more it shrinks to the
   ``k_max``-th. This needs the ``k_max`` nearest states per step, and unlike a fixed ``k`` it
   keeps the neighbourhood size tied to the local density of the data, while unlike a pure
   radius search it can neither be empty (far from the data) nor huge (in dense, repeated
   postures). The neighbourhood is therefore never empty: at least
   ``min(k_min, n_states)`` states are always returned.
2. **Successors.** Take the observed successors ``X_{i+1}`` of those neighbours.
3. **Hyper-grid.** Centre a grid on the successors' barycentre with 3 subdivisions per
   dimension, cell side ``h_T = sigma_g / 3`` where ``sigma_g`` is the successors' spread in
   that dimension, taken as the width of the smallest box centred on the barycentre that
   holds them all (``2 max |X - barycentre|``), so no successor falls outside the grid. A
   dimension with zero spread has a single cell.
4. **Draw a cell** with probability proportional to a local density kernel summed over the
   successors in it: successor ``i`` weighs ``K(|y - Y_i| / r)``, ``K`` Gaussian and ``r``
   the neighbourhood radius -- the local bootstrap kernel of Paparoditis & Politis (2002),
   so successors of closer states count more (the bandwidth is the radius, so weights lie
   in ``[exp(-1/2), 1]`` and are never all zero; a radius of 0, when every neighbour
   duplicates the current state, weighs them all the same). Cells with no successor have
   probability 0 and are never drawn: drawing a successor by weight and taking its cell
   gives the same distribution, without enumerating the ``3^D`` cells.
5. **Next frame** = barycentre of the successors in the drawn cell; columns listed in
   ``observed_columns`` instead copy the drawn successor itself (the paper takes the root
   position of the lower-body process "from the observed sample"). The state shifts:
   ``Y_{t+1} = (X_{t+1}, X_t, ..., X_{t-p+2})``.

The output can have any length, independent of the input's. The loop over generated frames
is inherent to a Markov chain; the per-step work is one neighbour search and a few numpy
operations on at most ``k_max x D`` numbers, and all random numbers are drawn up front
from the one :class:`numpy.random.Generator`, so the same seed gives the same output.

The neighbour searches (``"cached"``, ``"kdtree"``, ``"brute"``, and ``"tree-rows"``
when a model has no cache) and how they order ties are described in
:mod:`synthesis.lgb_search`.

The grid-and-kernel step and the cached search are written by hand: no library implements
the LGB, and no k-nearest-neighbour library reuses one query's work for the next or
certifies a candidate list; :class:`~scipy.spatial.cKDTree` builds the tree and answers
the batched queries and the fallbacks. Each step is sequential, so the loop below is plain
Python over small numpy arrays, written to keep the number of numpy calls low (each costs
about a microsecond); it is the reference. By default (``backend="numba"``) the same steps
run compiled (:mod:`synthesis.lgb_kernels`), with the same output bit for bit: its
candidate lists are built the first time a state is an anchor, not in :func:`lgb_fit`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.spatial import cKDTree

from synthesis.lgb_checks import BACKENDS, _check_fit, _check_int, _walk_arguments
from synthesis.lgb_index import RADIUS_SAMPLE, global_radius, state_grid, unique_rows
from synthesis.lgb_search import CachedSearch, brute_force_query, build_cache, tree_query

__all__ = ["BACKENDS", "LgbModel", "LgbResult", "lgb_fit", "lgb_generate", "lgb_resample"]

NeighbourSearch = Literal["cached", "kdtree", "brute"]

N_CANDIDATES = 256  # least K of the candidate cache for p = 1 (default: the larger of this and 3 k_max)
CACHE_BYTES = 200 * 2**20  # cap of the cache, S x K x 8 bytes
MEMO_BYTES = 64 * 2**20  # cap of the memo of revisited states in one generation
# Below this many states the compiled loop's grid is one cell, a scan of every state: that
# was 10 to 20 % faster on bench_lgb.py's 1,000 and 8,400 states, the grid 2 to 4 times
# faster from 27,000 (bench_growth.py); both give the same neighbours.
GRID_MIN_STATES = 20_000


@dataclass(frozen=True, eq=False)
class LgbModel:
    """The observed (state, successor) pairs of a trajectory, indexed for neighbour search.

    Attributes
    ----------
    frames : float array of shape (M, D), file unit
        The observed frames.
    states : float array of shape (S, p * D)
        Observed states ``Y_i = (X_i, X_{i-1}, ..., X_{i-p+1})``, newest frame first.
    state_frames : int array of shape (S, p)
        Row of ``frames`` of each frame of each state, newest first.
    successor_frames : int array of shape (S,)
        Row of ``frames`` of the observed successor ``X_{i+1}`` of each state.
    order : int
        ``p``.
    k_min, k_max : int
        Bounds of the neighbourhood size (already capped at ``S``).
    radius : float, file unit
        The global neighbourhood radius ``r0`` (see the module docstring).
    tree : scipy.spatial.cKDTree
        Over ``states``.
    states_t : float array of shape (p * D, S)
        ``states`` transposed (C-contiguous), for the hand-written distances.
    candidates : int32 array of shape (S, K), or None
        The candidate cache of the ``"cached"`` search: row ``s`` lists the ``K`` observed
        states nearest to state ``s``, nearest first (the first is ``s`` or a duplicate of
        it). None when disabled.
    limits : float32 array of shape (S, K + 1), file unit, or None
        ``limits[s, j]`` is a lower bound (float32 rounded down) of the distance from state
        ``s`` to ``candidates[s, j]``; ``limits[s, K]`` bounds the distance to any state
        outside ``candidates[s]`` (``inf`` when ``K = S``).
    next_state : int array of shape (S,)
        An observed state equal to the state that follows state ``i`` along its path,
        ``(X_{i+1}, X_i, ..., X_{i-p+2})`` (``i`` itself where the path ends there).
    """

    frames: np.ndarray
    states: np.ndarray
    state_frames: np.ndarray
    successor_frames: np.ndarray
    order: int
    k_min: int
    k_max: int
    radius: float
    tree: cKDTree
    states_t: np.ndarray
    candidates: np.ndarray | None
    limits: np.ndarray | None
    next_state: np.ndarray

    @property
    def n_dims(self) -> int:
        return int(self.frames.shape[1])

    @property
    def n_states(self) -> int:
        return int(self.states.shape[0])


@dataclass(frozen=True, eq=False)
class LgbResult:
    """A generated trajectory.

    Attributes
    ----------
    frames : float array of shape (N, D), file unit
        The new trajectory.
    source : int array of shape (N,)
        Row of the model's ``frames`` of the observed successor drawn at each step (for the
        first ``p`` frames, which copy an observed start state, the state's own rows); use
        it to carry data attached to the observations, such as the root pose.
    neighbours : int array of shape (N,)
        Neighbourhood size at each step (0 for the first ``p`` frames).
    cell_sizes : int array of shape (N,)
        Number of successors averaged into each frame (0 for the first ``p`` frames).
    searches : int
        Steps whose neighbourhood was searched: all of them, except, with ``"cached"``,
        those from a state already met (whose neighbourhood, kernel and grid are reused).
    fallbacks : int
        Searches of ``"cached"`` that the candidate cache could not certify, done by the
        kd-tree instead (0 for the other searches).
    previous : int array of shape (N,), or None
        Row of the model's ``frames`` of the drawn observation itself, the frame before
        ``source`` along its path (:func:`synthesis.lgb_dynamic.lgb_dynamic_generate`
        only): ``frames[source] - frames[previous]`` is the observed increment.
    """

    frames: np.ndarray
    source: np.ndarray
    neighbours: np.ndarray
    cell_sizes: np.ndarray
    searches: int = 0
    fallbacks: int = 0
    previous: np.ndarray | None = None


def _next_states(state_frames: np.ndarray, successor_frames: np.ndarray) -> np.ndarray:
    """For each pair, a state holding the frames of the state that follows it (or itself)."""
    n_states = len(state_frames)
    following = np.column_stack([successor_frames, state_frames[:, :-1]])
    keys, inverse = unique_rows(np.concatenate([state_frames, following]))
    holder = np.full(len(keys), -1, dtype=np.intp)
    holder[inverse[:n_states][::-1]] = np.arange(n_states)[::-1]  # lowest state per key
    nxt = holder[inverse[n_states:]]
    return np.where(nxt >= 0, nxt, np.arange(n_states))


def lgb_fit(
    frames: np.ndarray,
    paths: Sequence[np.ndarray] | None = None,
    *,
    order: int = 1,
    k_min: int = 50,
    k_max: int = 100,
    n_candidates: int | None = None,
    radius_sample: int = RADIUS_SAMPLE,
    rng: np.random.Generator | int | None = 0,
    workers: int = 1,
) -> LgbModel:
    """Collect the observed (state, successor) pairs of order ``p`` and index them.

    Parameters
    ----------
    frames : float array of shape (M, D), file unit
        Observed frames (e.g. ``ClosedTrajectories.frames[:, columns]``).
    paths : sequence of int arrays, optional
        Contiguous walks through ``frames`` (row indices); consecutive entries are observed
        successions. Default: ``frames`` is one sequence in row order. Pairs seen in several
        paths are kept once.
    order : int
        ``p``, the Markov order (section 5.2.1: 3 for the head, 1 for arms and legs).
    k_min, k_max : int
        Bounds of the neighbourhood size (50 and 100 in the paper), capped at the number
        of observed states.
    n_candidates : int, optional
        ``K``, states per entry of the candidate cache of the ``"cached"`` search (default
        ``max(256, 3 k_max)`` for ``p = 1``, none above: a state of several frames lies
        farther from the data, certifying it takes ~1,000 candidates, and building those
        costs more than the tree's queries they save; capped at ``S`` and at 200 MiB for the cache's ``8 S K``
        bytes); 0 disables the cache. Building it is one batched kd-tree query of ``K``
        neighbours per observed state, which costs about as much as generating ``S``
        frames: a larger ``K`` certifies more steps from the cache, but on 200 fps data
        (``S`` ~ 8,000) the fit then costs more than the generation saves
        (``bench/bench_lgb.py`` prints both).
    radius_sample : int
        Observed states whose ``(k_min + k_max) / 2``-th neighbour distance estimates the
        global radius ``r0`` when there are more (1,500; every state below that): the
        median of a seeded sample, within six percentiles of the full computation's
        distances but for a probability of 1e-4 (:mod:`synthesis.lgb_index`).
    rng : numpy.random.Generator, int or None
        Draws that sample (a fixed seed by default: the same data give the same model).
    workers : int
        Threads of the kd-tree queries of the fit (-1: every core).

    Returns
    -------
    LgbModel

    Examples
    --------
    >>> model = lgb_fit(np.arange(10.0)[:, None], order=2, k_min=2, k_max=4)
    >>> model.states[:2].tolist(), model.successor_frames[:2].tolist()
    ([[1.0, 0.0], [2.0, 1.0]], [2, 3])
    """
    frames, paths, order = _check_fit(frames, paths, order, k_min, k_max)
    if n_candidates is not None:
        _check_int("n_candidates", n_candidates, 0)
    rows = [
        sliding_window_view(path, order + 1)  # (n - p, p + 1): X_{i-p+1} .. X_i, X_{i+1}
        for path in paths
        if path.size > order
    ]
    if not rows:
        raise ValueError(f"no path is longer than `order` = {order}: no observed succession")
    pairs, _ = unique_rows(np.concatenate(rows, axis=0))
    state_frames = np.ascontiguousarray(pairs[:, -2::-1])  # newest first
    successor_frames = pairs[:, -1]
    states = frames[state_frames].reshape(len(pairs), -1)
    n_states = states.shape[0]
    k_min, k_max = min(k_min, n_states), min(k_max, n_states)
    tree = cKDTree(states)
    radius = global_radius(tree, states, (k_min + k_max) // 2, sample=radius_sample, rng=rng, workers=workers)
    if n_candidates is None:
        n_candidates = max(N_CANDIDATES, 3 * k_max) if order == 1 else 0
    n_candidates = min(n_candidates, n_states, CACHE_BYTES // (8 * n_states))
    candidates = limits = None
    if n_candidates > k_max or n_candidates == n_states:
        candidates, limits = build_cache(tree, states, n_candidates)
    return LgbModel(
        frames=frames,
        states=states,
        state_frames=state_frames,
        successor_frames=successor_frames,
        order=order,
        k_min=k_min,
        k_max=k_max,
        radius=radius,
        tree=tree,
        states_t=np.ascontiguousarray(states.T),
        candidates=candidates,
        limits=limits,
        next_state=_next_states(state_frames, successor_frames),
    )


def lgb_generate(
    model: LgbModel,
    n_frames: int,
    *,
    rng: np.random.Generator | int | None = None,
    subdivisions: int = 3,
    observed_columns: Sequence[int] = (),
    neighbour_search: NeighbourSearch = "cached",
    start: int | None = None,
    backend: str = "numba",
) -> LgbResult:
    """Generate ``n_frames`` frames of a new trajectory with the LGB (section 5.2.1).

    Parameters
    ----------
    model : LgbModel
        From :func:`lgb_fit`.
    n_frames : int
        ``N``, the output length in frames (any positive integer).
    rng : numpy.random.Generator, int or None
        Source of every random choice; an integer seeds a new Generator.
    subdivisions : int
        Grid cells per dimension (3 in the paper).
    observed_columns : sequence of int
        Columns (of ``D``) copied from the drawn observed successor instead of averaged
        over the cell.
    neighbour_search : {"cached", "kdtree", "brute"}
        How the ``k_max`` nearest observed states are found; all three find the same
        states at the same distances. ``"cached"`` (the default) searches the candidate
        cache of :func:`lgb_fit` and falls back to the kd-tree where it cannot certify
        the result; ``"kdtree"`` queries the kd-tree at every step; ``"brute"`` computes
        the distances to every observed state (the benchmark's baseline). ``"cached"``
        and ``"brute"`` order states at equal distances by row, so they give the same
        output; ``"kdtree"`` orders them as the tree's heap leaves them, so it parts from
        the other two at the first step where two neighbours tie (see
        :mod:`synthesis.lgb_search`).
    start : int, optional
        Index of the observed state the chain starts from; drawn at random by default.
    backend : {"numba", "numpy"}
        ``"numba"`` runs the generation loop compiled (:mod:`synthesis.lgb_kernels`) for
        the ``"cached"`` and ``"brute"`` searches: the same output, bit for bit, with
        candidate lists built as the chain needs them (the model's cache is not used, so
        :func:`lgb_fit` can skip it with ``n_candidates=0``); ``"numpy"`` runs the loop
        below, the reference. ``"kdtree"`` always runs in numpy.

    Returns
    -------
    LgbResult
        The first ``p`` frames copy the start state's frames; the others are generated.

    Examples
    --------
    >>> t = np.linspace(0, 20 * np.pi, 2000)
    >>> model = lgb_fit(np.c_[np.cos(t), np.sin(t)], order=1)
    >>> out = lgb_generate(model, 500, rng=0)
    >>> out.frames.shape, bool(np.abs(np.hypot(*out.frames.T) - 1).max() < 0.05)
    ((500, 2), True)
    """
    n_frames = _check_int("n_frames", n_frames, 1)
    subdivisions = _check_int("subdivisions", subdivisions, 1)
    if neighbour_search not in ("cached", "kdtree", "brute"):
        raise ValueError(
            f"`neighbour_search` must be 'cached', 'kdtree' or 'brute', got {neighbour_search!r}"
        )
    n_dims, order = model.n_dims, model.order
    if subdivisions**n_dims >= 2**53:
        raise ValueError(
            f"`subdivisions` ** D must stay below 2^53 (cell codes are exact floats), got "
            f"{subdivisions} ** {n_dims}"
        )
    observed, rng, start = _walk_arguments(model, observed_columns, backend, rng, start)
    uniforms = rng.random(n_frames)
    if backend == "numba" and neighbour_search != "kdtree":
        return _generate_compiled(model, uniforms, int(start), subdivisions, observed)

    first = model.state_frames[start, ::-1][:n_frames]  # oldest first
    states_t, successors = model.states_t, model.frames[model.successor_frames]
    successor_frames, tree, next_state = model.successor_frames, model.tree, model.next_state
    k_min, k_max, radius0 = model.k_min, model.k_max, model.radius
    half_cells = subdivisions / 2.0
    tiny = np.finfo(np.float64).tiny
    ceiling = float(subdivisions - 1)
    powers = float(subdivisions) ** np.arange(n_dims)
    magnitudes = np.empty((n_dims, k_max))
    k_query = k_max if k_max > 1 else [1]  # an int k of 1 would return scalars
    search = neighbour_search
    if search == "cached" and model.candidates is None:
        # The fourth mode: without a cache, "cached" asks the tree at every step, in the
        # cache's tie order (by row), so its output stays the brute force's.
        search = "tree-rows"
    if search == "cached":
        cached = CachedSearch(model.candidates, model.limits, states_t, tree, k_min, k_max, radius0)
    memo: dict[bytes, list] = {}
    memo_size = MEMO_BYTES // (24 * k_max + 400) if neighbour_search == "cached" else 0
    state = model.states[start]
    key = state.tobytes()  # the state's bytes: newest frame first
    tail = (order - 1) * n_dims * 8  # bytes of a state that stay in the next one
    anchor = start
    fallbacks = searches = 0
    frames, chosen_states, sizes, cell_counts = [], [], [], []
    uniform = uniforms.tolist()
    frombuffer = np.frombuffer
    maximum = np.maximum.reduce
    add_accumulate = np.add.accumulate
    # Ufunc calls with `out`, take() and dot products with ones instead of the ndarray
    # methods: this loop runs once per generated frame, and the wrappers and temporaries
    # would cost as much as the arithmetic on ~100 x D numbers.
    for t in range(order, n_frames):
        entry = memo.get(key) if memo_size else None
        if entry is None:
            searches += 1
            if tail:
                state = frombuffer(key)
            if search == "cached":
                distances, nearest, certified = cached.query(state, anchor)
                fallbacks += 0 if certified else 1
            elif search == "kdtree":
                distances, nearest = tree.query(state, k=k_query)
            elif search == "tree-rows":
                fallbacks += 1
                distances, nearest = tree_query(tree, states_t, state, k_max)
            else:
                distances, nearest = brute_force_query(states_t, state, k_max)
            k = int(distances.searchsorted(radius0, "right"))
            k = k_min if k < k_min else k_max if k > k_max else k
            if k < len(distances):
                distances, nearest = distances[:k], nearest[:k]
            radius = float(distances[-1])
            if radius > 0:
                cumulative = distances * distances
                np.multiply(cumulative, -0.5 / (radius * radius), out=cumulative)
                np.exp(cumulative, out=cumulative)
                np.add.accumulate(cumulative, out=cumulative)
            else:  # every neighbour duplicates the current state
                cumulative = np.arange(1.0, k + 1.0)
            deviation = successors.take(nearest, axis=0)
            # sums over neighbours in row order (a BLAS dot product adds in an order of its
            # own), so the compiled loop of synthesis.lgb_kernels matches to the last bit
            mean = add_accumulate(deviation, axis=0)[-1]
            np.divide(mean, float(k), out=mean)
            np.subtract(deviation, mean, out=deviation)
            # half-widths, reduced along a transposed copy (the contiguous axis is faster)
            scale = maximum(np.abs(deviation.T, out=magnitudes[:, :k]), axis=1)
            np.maximum(scale, tiny, out=scale)
            np.divide(half_cells, scale, out=scale)
            # Cell index per dimension in 0 .. subdivisions - 1 across [-half_width,
            # half_width], folded into one exact integer code per successor (a float < 2^53).
            np.multiply(deviation, scale, out=deviation)
            np.add(deviation, half_cells, out=deviation)
            np.floor(deviation, out=deviation)
            np.minimum(deviation, ceiling, out=deviation)
            codes = deviation @ powers
            entry = [cumulative, float(cumulative[-1]), codes, nearest, k, {}]
            if len(memo) < memo_size:
                memo[key] = entry
        cumulative, total, codes, nearest, k, cells = entry
        drawn = int(cumulative.searchsorted(uniform[t] * total, "right"))
        if drawn >= k:
            drawn = k - 1
        code = codes[drawn]
        cell = cells.get(code)
        if cell is None:
            members = successors.take(nearest[codes == code], axis=0)
            n_members = len(members)
            cells[code] = cell = (add_accumulate(members, axis=0)[-1] / n_members, n_members)
        frame, n_members = cell
        chosen = nearest[drawn]
        if observed.size:
            frame = frame.copy()
            frame[observed] = successors[chosen, observed]
        frames.append(frame)
        chosen_states.append(chosen)
        sizes.append(k)
        cell_counts.append(n_members)
        anchor = next_state[chosen]
        if tail:
            key = frame.tobytes() + key[:tail]
        else:
            key, state = frame.tobytes(), frame

    out = np.empty((n_frames, n_dims))
    source = np.empty(n_frames, dtype=np.int64)
    neighbours = np.zeros(n_frames, dtype=np.int64)
    cell_sizes = np.zeros(n_frames, dtype=np.int64)
    out[: len(first)] = model.frames[first]
    source[: len(first)] = first
    if frames:
        out[order:] = frames
        source[order:] = successor_frames[np.asarray(chosen_states, dtype=np.intp)]
        neighbours[order:] = sizes
        cell_sizes[order:] = cell_counts
    return LgbResult(
        frames=out,
        source=source,
        neighbours=neighbours,
        cell_sizes=cell_sizes,
        searches=searches,
        fallbacks=fallbacks,
    )


def _generate_compiled(
    model: LgbModel, uniforms: np.ndarray, start: int, subdivisions: int, observed: np.ndarray
) -> LgbResult:
    """:func:`lgb_generate` through the compiled loop (same output as ``"cached"``)."""
    from synthesis.lgb_kernels import lgb_generate_compiled  # heavy: loads numba

    n_frames, order = len(uniforms), model.order
    successors = np.ascontiguousarray(model.frames[model.successor_frames])
    n_candidates = min(max(N_CANDIDATES, 3 * model.k_max) * (4 if order > 1 else 1), model.n_states)
    memo_size = min(n_frames, MEMO_BYTES // (24 * model.k_max + 8 * model.states.shape[1] + 64))
    states = np.ascontiguousarray(model.states)
    grid = state_grid(states, model.radius if model.n_states >= GRID_MIN_STATES else np.finfo(np.float64).max)
    margin = 1e-9 * (float(np.abs(grid["projected"]).max()) + 1.0)
    grid_args = tuple(grid[name] for name in ("axes", "origin")) + (float(grid["side"][0]),)
    grid_args += tuple(grid[name] for name in ("shape", "start", "rows")) + (margin,)
    frames, chosen, sizes, counts, searches, fallbacks = lgb_generate_compiled(
        states,
        successors,
        model.next_state.astype(np.int64),
        start,
        uniforms,
        order,
        model.k_min,
        model.k_max,
        float(model.radius),
        subdivisions,
        observed.astype(np.int64),
        n_candidates,
        memo_size,
        grid_args,
    )
    first = model.state_frames[start, ::-1][:n_frames]  # oldest first
    out = np.empty((n_frames, model.n_dims))
    source = np.empty(n_frames, dtype=np.int64)
    neighbours = np.zeros(n_frames, dtype=np.int64)
    cell_sizes = np.zeros(n_frames, dtype=np.int64)
    out[: len(first)] = model.frames[first]
    source[: len(first)] = first
    out[order:], source[order:] = frames, model.successor_frames[chosen]
    neighbours[order:], cell_sizes[order:] = sizes, counts
    return LgbResult(
        frames=out,
        source=source,
        neighbours=neighbours,
        cell_sizes=cell_sizes,
        searches=int(searches),
        fallbacks=int(fallbacks),
    )


def lgb_resample(
    frames: np.ndarray,
    n_frames: int,
    *,
    paths: Sequence[np.ndarray] | None = None,
    order: int = 1,
    k_min: int = 50,
    k_max: int = 100,
    rng: np.random.Generator | int | None = None,
    subdivisions: int = 3,
    observed_columns: Sequence[int] = (),
    neighbour_search: NeighbourSearch = "cached",
    backend: str = "numba",
) -> LgbResult:
    """Fit and generate in one call: :func:`lgb_fit` then :func:`lgb_generate`.

    Parameters are those of the two functions; ``frames`` is (M, D) in the file unit. The
    candidate cache is built only for the ``"cached"`` search of the numpy backend (the
    compiled one builds its lists as it goes).
    """
    cache = neighbour_search == "cached" and backend == "numpy"
    model = lgb_fit(frames, paths, order=order, k_min=k_min, k_max=k_max, n_candidates=None if cache else 0)
    return lgb_generate(
        model,
        n_frames,
        rng=rng,
        subdivisions=subdivisions,
        observed_columns=observed_columns,
        neighbour_search=neighbour_search,
        backend=backend,
    )
