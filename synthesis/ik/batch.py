"""IK of many motions at once (a database), split over processes.

:func:`synthesis.ik.reconstruct` solves one clip in one process; a database of thousands
of clips is work for every core. The split is by clip, never inside one: a clip's frames
depend on each other (the repair pass warm-starts from the frame before, the last pass
smooths in time), so cutting a clip would change its solution, while whole clips solved
in other processes give exactly the sequential result.
"""

from __future__ import annotations

import multiprocessing
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor

from synthesis.skeleton import Motion

__all__ = ["reconstruct_many"]


def _reconstruct(motion: Motion, options: dict) -> tuple[Motion, dict]:
    from synthesis.ik import reconstruct  # the package imports this module

    return reconstruct(motion, **options)


def reconstruct_many(
    motions: Iterable[Motion], *, workers: int = 1, **options
) -> Iterator[tuple[Motion, dict]]:
    """IK reconstruction of every motion, in order, over ``workers`` processes.

    Parameters
    ----------
    motions : iterable of Motion
        The clips (e.g. a motion database), each solved whole.
    workers : int
        Processes (1: this one, no pool). Each worker loads the compiled kernels from
        numba's disk cache once (``python -m synthesis compile-kernels`` fills it).
    **options
        Passed to :func:`synthesis.ik.reconstruct` (``chain_map``, ``limits``, ...).

    Yields
    ------
    (Motion, dict)
        What :func:`synthesis.ik.reconstruct` returns for each motion, in input order; the
        same to the bit whatever ``workers`` (but for the report's timings). At most
        ``2 workers`` clips are in flight, so a database is never copied whole.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"`workers` must be an integer >= 1, got {workers!r}")
    if workers == 1:
        for motion in motions:
            yield _reconstruct(motion, options)
        return
    # spawn: a fresh interpreter per worker, whatever threads this process runs
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        pending: deque[Future] = deque()
        for motion in motions:
            if not isinstance(motion, Motion):
                raise TypeError(f"`motions` must hold Motion objects, got {type(motion).__name__}")
            pending.append(pool.submit(_reconstruct, motion, options))
            if len(pending) >= 2 * workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
