"""Handing work to the Celery workers without ever failing the request that asks for it.

A task is sent once the transaction commits. If the broker is down at that moment (Redis
restarting, say), the participant or experimenter whose request triggered the work must not
see an error: the work's row stays ``queued`` in the database, which is the source of truth,
its ``dispatched_at`` stays empty, and :func:`requeue_pending` sends it again: every worker
runs it when it starts and then every 30 seconds, and ``python manage.py requeue_pending``
runs it by hand. Only work the broker never took is sent again, so a long queue is not
duplicated; tasks are idempotent, so a rare duplicate is harmless.
"""

from __future__ import annotations

import logging

from django.db import transaction
from django.utils import timezone
from kombu.exceptions import OperationalError as BrokerError

__all__ = ["enqueue_on_commit", "send", "requeue_pending"]

logger = logging.getLogger(__name__)
BROKER_ERRORS = (BrokerError, ConnectionError, OSError)


def send(task, model, pk: int) -> bool:
    """Send ``task(pk)`` now and stamp the row's ``dispatched_at``; on a broker failure log
    it, leave the row undispatched and return False."""
    model.objects.filter(pk=pk).update(dispatched_at=None)
    try:
        task.delay(pk)
    except BROKER_ERRORS as exc:
        logger.warning("broker unavailable, %s(%s) stays queued: %s", task.name, pk, exc)
        return False
    model.objects.filter(pk=pk, dispatched_at__isnull=True).update(dispatched_at=timezone.now())
    return True


def enqueue_on_commit(task, model, pk: int) -> None:
    """Send ``task(pk)`` for a row of ``model`` when the transaction commits (see :func:`send`)."""
    transaction.on_commit(lambda: send(task, model, pk))


def requeue_pending() -> dict[str, int]:
    """Send the queued reports, clips and re-sampling runs the broker never took."""
    from studies.models import Report, ResampleRun, StimulusJob
    from studies.tasks import build_report, render_clip, resample

    counts = {}
    for name, model, task in (
        ("reports", Report, build_report),
        ("clips", StimulusJob, render_clip),
        ("resampling", ResampleRun, resample),
    ):
        ids = list(
            model.objects.filter(status=model.Status.QUEUED, dispatched_at__isnull=True).values_list(
                "pk", flat=True
            )
        )
        counts[name] = sum(send(task, model, pk) for pk in ids)
    return counts
