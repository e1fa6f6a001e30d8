"""Clip renders without a broker, over the machine's cores.

With no broker (the embedded default) every task runs in the process that sends it, so a
study's clips render one after the other on one core. ``make demo`` waits for the demo
study's renders before the study opens; this runs them over a few forked processes instead,
each running the same task a worker runs (``render_clip``, applied locally: its retries, failure
marking and file checks), so the outcome is the one a worker pool would give.

Fork, not spawn: a spawned child would pay Django's and the renderer's imports again (about
4 s each here); the parent has started no renderer threads by then (it has rendered nothing),
and each child opens database connections of its own (the parent's are closed first, since a
connection must not be shared across processes). SQLite takes the children's writes one at a
time (WAL, immediate transactions, a 20 s busy timeout).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import NamedTuple

from celery import current_app
from django.conf import settings
from django.db import connection, connections

from studies.dispatch import RENDER_CLIP, task_named
from studies.models import StimulusJob, Study

__all__ = ["LocalRenders", "local_render_workers", "study_render_locally"]


class LocalRenders(NamedTuple):
    """What :func:`study_render_locally` ran: renders, and the processes that ran them."""

    renders: int
    processes: int


def local_render_workers() -> int:
    """Processes for in-process renders: ``KINOPSIS_LOCAL_RENDER_WORKERS``, else the cores (at most 4)."""
    configured = settings.KINOPSIS_LOCAL_RENDER_WORKERS
    return max(1, int(configured) if configured else min(4, os.cpu_count() or 1))


def _render(job_id: int) -> int:
    """Run one render task here; return this process's id."""
    task_named(RENDER_CLIP).apply(args=(job_id,))
    return os.getpid()


def _shareable() -> bool:
    """Whether child processes can work on what this process sees: not inside a transaction
    (they would not see its rows, and closing the connection would end it), not an in-memory
    SQLite database (a test's, which lives in this process only)."""
    if connection.in_atomic_block:
        return False
    return not (connection.vendor == "sqlite" and connection.is_in_memory_db())


def study_render_locally(
    *, study: Study, workers: int | None = None, on_done: Callable[[], None] | None = None
) -> LocalRenders:
    """Render ``study``'s queued or failed clips of recorded motion, in this process's children.

    Only when tasks run in-process (no broker): with workers, the queue spreads them already.
    Clips of re-sampled motion wait for their run and are left to the run's own sequence.
    ``on_done`` is called in this process after each render (a progress bar's refresh).
    Each job's row says how it ended. Inside a transaction, or on an in-memory SQLite
    database (a test's), child processes cannot share the work, so the renders run here, one
    after the other.
    """
    on_done = on_done or (lambda: None)
    if not current_app.conf.task_always_eager:
        raise RuntimeError("renders run locally only without a broker (tasks in-process)")
    workers = workers or local_render_workers()
    ids = list(
        StimulusJob.objects.filter(
            clip__group__study=study,
            record__isnull=False,
            status__in=[StimulusJob.Status.QUEUED, StimulusJob.Status.FAILED],
        )
        .order_by("pk")
        .values_list("pk", flat=True)
    )
    if workers == 1 or len(ids) < 2 or not _shareable():
        pids = set()
        for pk in ids:
            pids.add(_render(pk))
            on_done()
        return LocalRenders(len(ids), len(pids))
    connections.close_all()
    context = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(max_workers=min(workers, len(ids)), mp_context=context) as pool:
        pids = set()
        for future in as_completed([pool.submit(_render, pk) for pk in ids]):
            pids.add(future.result())
            on_done()
    return LocalRenders(len(ids), len(pids))
