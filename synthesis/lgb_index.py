"""Indexing of the LGB's observed states at the paper's database size (:func:`synthesis.lgb.lgb_fit`).

Three steps of the fit that grew faster than the database and dominated it at the paper's
2.5 million frames (``bench/bench_growth.py``):

* :func:`unique_rows`: the observed (state, successor) pairs kept once, in the row order
  of :func:`numpy.unique` with ``axis=0`` (lexicographic), by an integer
  :func:`numpy.lexsort` instead of numpy's sort of one structured record per row, which
  cost twice the kd-tree's queries.
* :func:`global_radius`: the global radius ``r0``, the median over the observed states of
  the distance to their ``k``-th nearest observed state, from at most ``sample`` query
  states drawn without replacement from a seeded Generator (all of them below that size,
  so small models are unchanged to the bit). The tree still holds every state, so each
  sampled state's ``k``-th distance is exact; only the median is estimated. With
  ``backend="numba"`` (the dynamic fit's, every state queried) the distances come from
  :mod:`synthesis.lgb_radius` instead, the tree's to the bit, up to 7 times faster.
* :func:`state_grid`: a uniform grid over the states' first three principal coordinates,
  with which the compiled generation (:mod:`synthesis.lgb_kernels`) finds nearest states
  without scanning all of them.

Error bound of the sampled radius. The sample median of ``m`` of the ``n`` distances lies
between their population quantiles ``q(1/2 - e)`` and ``q(1/2 + e)`` unless more than
``m (1/2 + e)`` sampled values fall on one side; by Hoeffding's inequality (which holds for
sampling without replacement too) that happens with probability at most
``2 exp(-2 m e^2)``. With the default ``m = 1,500`` and ``e = 0.058`` that is 1e-4: the
radius is the median of the full computation up to six percentiles of the distances (on
databases of the demo actor and the synthetic 200 fps emotion of ``bench/bench_lgb.py``,
1-5 % in distance; ``tests/synthesis/test_lgb_index.py`` checks the bound on a database of
the demo actor). The sample was 50,000 until the exact distances of every state proved
to be most of the fit at 200 fps: a kd-tree query of the 75th neighbour costs 30-70
microseconds per state in the paper's 6-9 dimensions (0.2-0.6 s per process of 8,400
states, ``bench/bench_lgb.py``), against the target of one second for the fit and
generation of all four processes. :func:`synthesis.lgb_dynamic.lgb_dynamic_fit` keeps
every state by default (its docstring says why).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["RADIUS_SAMPLE", "global_radius", "radius_quantile_bound", "state_grid", "unique_rows"]

RADIUS_SAMPLE = 1_500  # query states of the global radius (all of them below this; docstring)
GRID_DIMS = 3  # principal coordinates of the compiled search's grid
GRID_CELLS = 2**22  # cap on the grid's cells (its start table is 8 bytes per cell)


def unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows of an integer array, sorted, and the inverse map.

    Parameters
    ----------
    rows : int array of shape (n, c)

    Returns
    -------
    keys : int array of shape (u, c)
        The distinct rows in lexicographic order, as ``np.unique(rows, axis=0)``.
    inverse : int array of shape (n,)
        ``keys[inverse] == rows``.

    Examples
    --------
    >>> keys, inverse = unique_rows(np.array([[2, 1], [0, 5], [2, 1]]))
    >>> keys.tolist(), inverse.tolist()
    ([[0, 5], [2, 1]], [1, 0, 1])
    """
    rows = np.asarray(rows)
    if rows.ndim != 2 or not np.issubdtype(rows.dtype, np.integer):
        raise ValueError(f"`rows` must be a 2-D integer array, got {rows.dtype} of shape {rows.shape}")
    order = np.lexsort(rows.T[::-1])  # the last key sorts first: column 0 leads
    ordered = rows[order]
    new = np.empty(len(rows), dtype=bool)
    new[:1] = True
    np.any(ordered[1:] != ordered[:-1], axis=1, out=new[1:])
    inverse = np.empty(len(rows), dtype=np.intp)
    inverse[order] = np.cumsum(new) - 1
    return ordered[new], inverse


def global_radius(
    tree: cKDTree | None,
    states: np.ndarray,
    k: int,
    *,
    sample: int = RADIUS_SAMPLE,
    rng: np.random.Generator | int | None = 0,
    workers: int = 1,
    backend: str = "kdtree",
) -> float:
    """The LGB's global radius ``r0``: the median distance of a state to its ``k``-th nearest state.

    Parameters
    ----------
    tree : scipy.spatial.cKDTree or None
        Over ``states`` (built here if None and the tree answers).
    states : float array of shape (S, m), file unit
    k : int
        The neighbour whose distance is taken (``(k_min + k_max) // 2``; the state itself
        counts as the first).
    sample : int
        Query states at most (module docstring: the error bound); ``S`` or more queries all.
    rng : numpy.random.Generator, int or None
        Draws the query states when ``S > sample`` (a fixed seed by default, so a fit is
        reproducible).
    workers : int
        Threads of the kd-tree's queries (-1: every core).
    backend : {"kdtree", "numba"}
        Who finds the ``k``-th distances: the tree's queries (the reference), or
        :func:`synthesis.lgb_radius.kth_distances`, the same distances bit for bit and
        up to 7 times faster when the queries are every state in row order (the dynamic
        fit); it hands over to the tree above :data:`synthesis.lgb_radius.MAX_STATES`
        states, where its cost, quadratic in ``S``, reaches the tree's.

    Returns
    -------
    float, file unit
    """
    if isinstance(sample, bool) or not isinstance(sample, int | np.integer) or sample < 1:
        raise ValueError(f"`sample` must be an integer >= 1, got {sample!r}")
    if backend not in ("kdtree", "numba"):
        raise ValueError(f"`backend` must be 'kdtree' or 'numba', got {backend!r}")
    n_states = len(states)
    chosen = np.arange(n_states)
    if n_states > sample:
        generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        chosen = np.sort(generator.choice(n_states, size=int(sample), replace=False))
    if backend == "numba":
        from synthesis.lgb_radius import MAX_STATES, kth_distances  # loads numba only here

        if n_states <= MAX_STATES:
            return float(np.median(kth_distances(states, chosen, k)))
    if tree is None:
        tree = cKDTree(states)
    # a list k returns only the k-th column: no (S, k) arrays
    distances, _ = tree.query(states[chosen], k=[k], workers=workers)
    return float(np.median(distances))


def radius_quantile_bound(sample: int, probability: float = 1e-4) -> float:
    """``e`` such that the sampled radius lies within the ``1/2 +- e`` quantiles with the probability.

    Hoeffding: ``2 exp(-2 m e^2) = probability``. E.g. 0.0099 for ``m = 50,000``.
    """
    return float(np.sqrt(np.log(2.0 / probability) / (2.0 * sample)))


def state_grid(states: np.ndarray, side: float) -> dict[str, np.ndarray]:
    """A uniform grid over the states' first principal coordinates, for exact nearest-state search.

    The coordinates are an orthonormal projection, so the distance between two projected
    states never exceeds theirs (up to rounding, which the search's margin covers): a cell
    box at projected distance ``b`` from a query holds no state nearer than ``b``.

    Parameters
    ----------
    states : float array of shape (S, m), file unit
    side : float, file unit
        Wanted cell side (enlarged if the grid would exceed ``GRID_CELLS`` cells).

    Returns
    -------
    dict with ``axes`` (m, 3) the projection, ``origin`` (3,) the corner, ``side`` (1,),
    ``shape`` (3,) cells per axis, ``start`` (C + 1,) the first position in ``rows`` of each
    cell (row-major cell index), ``rows`` (S,) the states sorted by cell, ``projected``
    (S, g) the projected states.
    """
    n_states, m = states.shape
    g = min(GRID_DIMS, m)
    centred = states - states.mean(axis=0)
    # principal axes from the (m, m) scatter: cheap for any S, and the largest spread first
    _, vectors = np.linalg.eigh(centred.T @ centred)
    axes = np.zeros((m, GRID_DIMS))  # below 3 dimensions the extra axes are 0: one cell wide
    axes[:, :g] = vectors[:, ::-1][:, :g]
    projected = np.ascontiguousarray(states @ axes)
    origin = projected.min(axis=0)
    extent = projected.max(axis=0) - origin
    side = float(side) if np.isfinite(side) and side > 0 else 1.0
    side = max(side, float(extent.max()) / GRID_CELLS, np.finfo(np.float64).tiny)
    while True:
        shape = np.floor(extent / side).astype(np.int64) + 1
        if int(np.prod(shape)) <= GRID_CELLS:
            break
        side *= 1.25
    cells = np.minimum(np.floor((projected - origin) / side).astype(np.int64), shape - 1)
    flat = np.ravel_multi_index(cells.T, shape)
    rows = np.argsort(flat, kind="stable")
    start = np.zeros(int(np.prod(shape)) + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=len(start) - 1), out=start[1:])
    return {
        "axes": axes,
        "origin": origin,
        "side": np.array([side]),
        "shape": shape,
        "start": start,
        "rows": rows.astype(np.int64),
        "projected": projected,
    }
