"""Local Grid Bootstrap (LGB): new trajectories from a Markov model of observed ones.

Section 5.2.1 of Carreno-Medrano, Gibet & Marteau (2018) resamples a trajectory as a
Markov chain of order ``p`` over the states ``Y_t = (X_t, X_{t-1}, ..., X_{t-p+1})``
(``X_t`` a D-dimensional frame, e.g. the 3D head position). One step, from the current
*generated* state ``y``:

1. **Neighbourhood.** Find the observed states ``Y_i`` near ``y`` with a kd-tree
   (:class:`scipy.spatial.cKDTree`). The radius adapts so the neighbourhood holds between
   ``k_min = 50`` and ``k_max = 100`` observations: a global radius ``r0`` (the median,
   over the observed states, of the distance to their ``(k_min + k_max) / 2``-th nearest
   observed state) is used where it holds between ``k_min`` and ``k_max`` states; where it
   holds fewer it grows to the ``k_min``-th neighbour, where it holds more it shrinks to the
   ``k_max``-th. This is one ``query(y, k=k_max)`` per step, and unlike a fixed ``k`` it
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
is inherent to a Markov chain; the per-step work is one kd-tree query and a few numpy
operations on at most ``k_max x D`` numbers, and all random numbers are drawn up front
from the one :class:`numpy.random.Generator`, so the same seed gives the same output.

The grid-and-kernel step is written by hand: no library implements the LGB; the
neighbour search is scipy's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.spatial import cKDTree

__all__ = ["LgbModel", "LgbResult", "lgb_fit", "lgb_generate", "lgb_resample"]

NeighbourSearch = Literal["kdtree", "brute"]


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
    """

    frames: np.ndarray
    source: np.ndarray
    neighbours: np.ndarray
    cell_sizes: np.ndarray


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_fit(frames: np.ndarray, paths: Sequence[np.ndarray] | None, order: int,
               k_min: int, k_max: int) -> tuple[np.ndarray, list[np.ndarray], int]:
    order = _check_int("order", order, 1)
    _check_int("k_min", k_min, 1)
    if _check_int("k_max", k_max, 1) < k_min:
        raise ValueError(f"`k_max` must be >= `k_min`, got {k_max!r} < {k_min!r}")
    frames = np.asarray(frames, dtype=np.float64)
    if frames.ndim != 2 or frames.shape[0] == 0 or frames.shape[1] == 0:
        raise ValueError(f"`frames` must have shape (M, D) with M, D > 0, got {frames.shape}")
    if not np.all(np.isfinite(frames)):
        raise ValueError("`frames` holds non-finite values")
    if paths is None:
        paths = [np.arange(frames.shape[0])]
    checked = []
    for k, path in enumerate(paths):
        path = np.asarray(path)
        if path.ndim != 1 or not np.issubdtype(path.dtype, np.integer):
            raise ValueError(f"`paths[{k}]` must be a 1-D integer array")
        if path.size and (path.min() < 0 or path.max() >= frames.shape[0]):
            raise ValueError(f"`paths[{k}]` indexes rows outside `frames`")
        checked.append(path.astype(np.int64))
    return frames, checked, order


def lgb_fit(
    frames: np.ndarray,
    paths: Sequence[np.ndarray] | None = None,
    *,
    order: int = 1,
    k_min: int = 50,
    k_max: int = 100,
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
    rows = [
        sliding_window_view(path, order + 1)  # (n - p, p + 1): X_{i-p+1} .. X_i, X_{i+1}
        for path in paths
        if path.size > order
    ]
    if not rows:
        raise ValueError(f"no path is longer than `order` = {order}: no observed succession")
    pairs = np.unique(np.concatenate(rows, axis=0), axis=0)
    state_frames = pairs[:, -2::-1]  # newest first
    successor_frames = pairs[:, -1]
    states = frames[state_frames].reshape(len(pairs), -1)
    n_states = states.shape[0]
    k_min, k_max = min(k_min, n_states), min(k_max, n_states)
    tree = cKDTree(states)
    k_mid = (k_min + k_max) // 2
    distances, _ = tree.query(states, k=[k_mid])
    return LgbModel(
        frames=frames,
        states=states,
        state_frames=np.ascontiguousarray(state_frames),
        successor_frames=successor_frames,
        order=order,
        k_min=k_min,
        k_max=k_max,
        radius=float(np.median(distances)),
        tree=tree,
    )


def _as_generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (isinstance(rng, int | np.integer) and not isinstance(rng, bool)):
        return np.random.default_rng(rng)
    raise ValueError(f"`rng` must be a numpy Generator, an integer seed or None, got {rng!r}")


def _brute_force_query(states: np.ndarray, y: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The baseline for the kd-tree: distances to every state, then the k smallest."""
    distances = np.sqrt(np.square(states - y).sum(axis=1))
    nearest = np.argpartition(distances, k - 1)[:k] if k < len(distances) else np.arange(k)
    nearest = nearest[np.lexsort((nearest, distances[nearest]))]  # as the tree: by distance
    return distances[nearest], nearest


def lgb_generate(
    model: LgbModel,
    n_frames: int,
    *,
    rng: np.random.Generator | int | None = None,
    subdivisions: int = 3,
    observed_columns: Sequence[int] = (),
    neighbour_search: NeighbourSearch = "kdtree",
    start: int | None = None,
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
    neighbour_search : {"kdtree", "brute"}
        ``"brute"`` computes distances to every observed state: the benchmark's baseline.
    start : int, optional
        Index of the observed state the chain starts from; drawn at random by default.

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
    if neighbour_search not in ("kdtree", "brute"):
        raise ValueError(
            f"`neighbour_search` must be 'kdtree' or 'brute', got {neighbour_search!r}"
        )
    n_dims, order = model.n_dims, model.order
    if subdivisions**n_dims >= 2**53:
        raise ValueError(
            f"`subdivisions` ** D must stay below 2^53 (cell codes are exact floats), got "
            f"{subdivisions} ** {n_dims}"
        )
    observed = np.asarray(observed_columns, dtype=np.int64)
    if observed.size and (observed.min() < 0 or observed.max() >= n_dims):
        raise ValueError(f"`observed_columns` must lie in [0, {n_dims}), got {observed.tolist()}")
    rng = _as_generator(rng)
    if start is None:
        start = int(rng.integers(model.n_states))
    elif not 0 <= int(start) < model.n_states:
        raise ValueError(f"`start` must lie in [0, {model.n_states}), got {start!r}")
    uniforms = rng.random(n_frames)

    out = np.empty((n_frames, n_dims))
    source = np.empty(n_frames, dtype=np.int64)
    neighbours = np.zeros(n_frames, dtype=np.int64)
    cell_sizes = np.zeros(n_frames, dtype=np.int64)
    first = model.state_frames[start, ::-1][:n_frames]  # oldest first
    out[: len(first)] = model.frames[first]
    source[: len(first)] = first

    states, successors = model.states, model.frames[model.successor_frames]
    successor_frames, tree = model.successor_frames, model.tree
    k_min, k_max, radius0 = model.k_min, model.k_max, model.radius
    half_cells = subdivisions / 2.0
    tiny = np.finfo(np.float64).tiny
    ceiling = float(subdivisions - 1)
    powers = float(subdivisions) ** np.arange(n_dims)
    ones = np.ones(k_max)
    state = model.states[start].copy()
    k_query = k_max if k_max > 1 else [1]  # an int k of 1 would return scalars
    brute = neighbour_search == "brute"
    # Ufunc reductions, take() and dot products with ones instead of the ndarray methods:
    # this loop runs once per generated frame, and the methods' wrappers would cost as much
    # as the arithmetic on ~100 x D numbers.
    maximum, minimum = np.maximum.reduce, np.minimum
    for t in range(order, n_frames):
        if brute:
            distances, nearest = _brute_force_query(states, state, k_max)
        else:
            distances, nearest = tree.query(state, k=k_query)
        k = min(max(int(distances.searchsorted(radius0, side="right")), k_min), k_max)
        if k < len(distances):
            distances, nearest = distances[:k], nearest[:k]
        radius = distances[-1]
        if radius > 0:
            cumulative = np.exp(distances * distances * (-0.5 / (radius * radius))).cumsum()
        else:  # every neighbour duplicates the current state
            cumulative = np.arange(1.0, k + 1.0)
        drawn = min(int(cumulative.searchsorted(uniforms[t] * cumulative[-1], side="right")),
                    k - 1)
        succ = successors.take(nearest, axis=0)
        deviation = succ - (ones[:k] @ succ) / k
        half_width = maximum(np.abs(deviation), axis=0)
        scale = half_cells / np.maximum(half_width, tiny)
        # Cell index per dimension in 0 .. subdivisions - 1 across [-half_width, half_width],
        # folded into one exact integer code per successor (a float, < 2^53).
        codes = minimum(np.floor(deviation * scale + half_cells), ceiling) @ powers
        members = (codes == codes[drawn]).nonzero()[0]
        n_members = len(members)
        frame = (ones[:n_members] @ succ.take(members, axis=0)) / n_members
        if observed.size:
            frame[observed] = succ[drawn, observed]
        out[t] = frame
        source[t] = successor_frames[nearest[drawn]]
        neighbours[t] = k
        cell_sizes[t] = n_members
        if order > 1:
            state[n_dims:] = state[:-n_dims].copy()
        state[:n_dims] = frame
    return LgbResult(frames=out, source=source, neighbours=neighbours, cell_sizes=cell_sizes)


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
    neighbour_search: NeighbourSearch = "kdtree",
) -> LgbResult:
    """Fit and generate in one call: :func:`lgb_fit` then :func:`lgb_generate`.

    Parameters are those of the two functions; ``frames`` is (M, D) in the file unit.
    """
    model = lgb_fit(frames, paths, order=order, k_min=k_min, k_max=k_max)
    return lgb_generate(model, n_frames, rng=rng, subdivisions=subdivisions,
                        observed_columns=observed_columns, neighbour_search=neighbour_search)
