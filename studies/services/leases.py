"""Periodic work that runs once per period however many schedulers send it.

Celery beat (one ``beat`` service) sends each periodic task on its schedule. A deployment
may still run two schedulers (two beat replicas, a worker started with ``--beat`` beside the
service, two machines): the task then takes the period's lease in the database before it
works, and only the first taker of a period works. The lease is one row per kind of work;
taking it is one conditional ``UPDATE`` (``due_at`` passed), which PostgreSQL applies to
one transaction at a time (the second re-reads the row and finds it no longer due), and
SQLite runs one writer at a time anyway.
"""

from __future__ import annotations

from datetime import timedelta

from django.db.models import F
from django.utils import timezone

from studies.models import PeriodicLease

__all__ = ["lease_take"]

# A period's lease lasts this share of the period: a schedule that fires a little early
# (beat's own drift, a restart) still finds it free, and two schedulers out of phase still
# run the work at most once in any period-long window plus that slack.
LEASE_SHARE = 0.9


def lease_take(*, name: str, period_s: float, now=None) -> bool:
    """Take the lease of periodic work ``name`` for this period; False if another holds it."""
    if period_s <= 0:
        raise ValueError(f"`period_s` must be positive, got {period_s!r}")
    now = now or timezone.now()
    # The row exists from the first call on; creating it races harmlessly (ignore_conflicts).
    PeriodicLease.objects.bulk_create([PeriodicLease(name=name, due_at=now)], ignore_conflicts=True)
    taken = PeriodicLease.objects.filter(name=name, due_at__lte=now).update(
        due_at=now + timedelta(seconds=period_s * LEASE_SHARE), last_run_at=now, runs=F("runs") + 1
    )
    return taken == 1
