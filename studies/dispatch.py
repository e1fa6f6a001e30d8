"""Handing work to the Celery workers without ever failing the request that asks for it.

A task is sent once the transaction commits. If the broker is down at that moment (Redis
restarting, say), the participant or experimenter whose request triggered the work must not
see an error: the work's row stays ``queued`` in the database, which is the source of truth,
its ``dispatched_at`` stays empty, and :func:`requeue_pending` sends it again: the first
worker to start runs it, then the periodic task :data:`REQUEUE` every
``KINOPSIS_REQUEUE_EVERY_S`` seconds (celery beat sends it; a lease in the database makes it
run once per period however many schedulers or workers there are, see
``studies.services.leases``), and ``python manage.py requeue_pending`` runs it by hand.
Embedded (eager, no broker) a task runs in-process when it is sent, so nothing waits for a
broker and nothing needs sending again. Only work the broker never took is sent again, so a long queue is not
duplicated; tasks are idempotent, so a rare duplicate is harmless.
"""

from __future__ import annotations

import logging
from datetime import timedelta

from celery import current_app
from django.conf import settings
from django.db import transaction
from django.db.models import Q, QuerySet
from django.utils import timezone
from kombu.exceptions import OperationalError as BrokerError

from studies.models import Report, ResampleRun, StimulusJob

__all__ = [
    "BUILD_REPORT",
    "RENDER_CLIP",
    "RESAMPLE",
    "COMPUTE_POWER",
    "REQUEUE",
    "OUTBOX",
    "TIME_LIMIT_S",
    "task_named",
    "abandoned",
    "deliver",
    "send",
    "enqueue_on_commit",
    "requeue_pending",
]

logger = logging.getLogger(__name__)
BROKER_ERRORS = (BrokerError, ConnectionError, OSError)

# The tasks' stable names: the services ask for work by these, so nothing below
# ``studies.tasks`` imports it (the tasks import the services they run).
BUILD_REPORT = "kinopsis.reports.build"
RENDER_CLIP = "kinopsis.synthesis.render_clip"
RESAMPLE = "kinopsis.synthesis.resample"
COMPUTE_POWER = "kinopsis.analysis.power"
REQUEUE = "kinopsis.dispatch.requeue_pending"  # periodic: see webapp.settings CELERY_BEAT_SCHEDULE

# Hard time limits (seconds): a task running longer is killed, so a row still "running"
# after its limit has lost its worker (see :func:`abandoned`).
TIME_LIMIT_S = {BUILD_REPORT: 660, RENDER_CLIP: 960, RESAMPLE: 1900, COMPUTE_POWER: 1860}

# The kinds of work whose row is the outbox: (name in the counts, model, task name).
OUTBOX = (
    ("reports", Report, BUILD_REPORT),
    ("clips", StimulusJob, RENDER_CLIP),
    ("resampling", ResampleRun, RESAMPLE),
)


def task_named(name: str):
    """The registered Celery task called ``name`` (in eager mode it runs in-process)."""
    tasks = current_app.tasks
    if name not in tasks:
        # Celery's autodiscovery (webapp.celery) registers studies.tasks on first need.
        current_app.loader.import_default_modules()
    return tasks[name]


def _name(task) -> str:
    return task if isinstance(task, str) else task.name


def deliver(task, pk: int) -> bool:
    """Hand ``task(pk)`` to the broker now; on a broker failure log it and return False."""
    name = _name(task)
    try:
        task_named(name).delay(pk)
    except BROKER_ERRORS as exc:
        logger.warning("broker unavailable, %s(%s) stays queued: %s", name, pk, exc)
        return False
    return True


def send(task, model, pk: int) -> bool:
    """Send the task named ``task`` (or a task) for row ``pk`` of ``model`` now and stamp the
    row's ``dispatched_at``; on a broker failure leave the row undispatched and return False."""
    model.objects.filter(pk=pk).update(dispatched_at=None)
    if not deliver(task, pk):
        return False
    model.objects.filter(pk=pk, dispatched_at__isnull=True).update(dispatched_at=timezone.now())
    return True


def enqueue_on_commit(task, model, pk: int) -> None:
    """Send ``task`` for a row of ``model`` when the transaction commits (see :func:`send`)."""
    name = _name(task)
    transaction.on_commit(lambda: send(name, model, pk))


# A clip or run queued less than this long ago is still being sent by its own commit (a
# build sends its 80 renders one after another): the timer leaves it, or the task would run
# twice. Past it, an unsent row is one the broker refused, and is sent again. A report's
# commit sends that one row at once, so a report needs no grace (and one queued during a
# broker outage goes out at the next tick).
SEND_GRACE_S = 60
_GRACE_S = {Report: 0, StimulusJob: SEND_GRACE_S, ResampleRun: SEND_GRACE_S}


def requeue_pending() -> dict[str, int]:
    """Send the queued reports, clips and re-sampling runs the broker never took."""
    counts = {}
    now = timezone.now()
    for kind, model, name in OUTBOX:
        settled = now - timedelta(seconds=_GRACE_S[model])
        rows = model.objects.filter(
            status=model.Status.QUEUED, dispatched_at__isnull=True, queued_at__lte=settled
        )
        ids = list(rows.values_list("pk", flat=True))
        counts[kind] = sum(send(name, model, pk) for pk in ids)
    return counts


def abandoned(rows: QuerySet, task: str, *, since: str = "updated_at", now=None) -> QuerySet:
    """The queued or running rows of ``rows`` (``status``, ``dispatched_at``, and ``since``:
    when the row last changed) that no worker will finish: never taken by the broker, or
    running for longer than ``task``'s hard time limit (its worker died). In eager mode no
    worker ever holds a row, so every queued or running row is abandoned (an embedded run
    was interrupted)."""
    model = rows.model
    unfinished = rows.filter(status__in=[model.Status.QUEUED, model.Status.RUNNING])
    if settings.CELERY_TASK_ALWAYS_EAGER:
        return unfinished
    stale = (now or timezone.now()) - timedelta(seconds=TIME_LIMIT_S[task])
    return unfinished.filter(
        Q(status=model.Status.QUEUED, dispatched_at__isnull=True)
        | Q(status=model.Status.RUNNING, **{f"{since}__lt": stale})
    )
