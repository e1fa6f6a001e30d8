"""Broker outages never fail the request that queues work; the work is sent again later."""

from __future__ import annotations

import pytest
from kombu.exceptions import OperationalError

from studies.dispatch import requeue_pending, send
from studies.models import Report
from studies.tasks import build_report

pytestmark = pytest.mark.django_db


def test_a_broker_outage_leaves_the_work_queued_and_requeue_sends_it(live_study, monkeypatch):
    report = Report.objects.create(study=live_study, trigger="test")
    sent = []

    def down(*args):
        raise OperationalError("Error 111 connecting to 127.0.0.1:6379. Connection refused.")

    monkeypatch.setattr(build_report, "delay", down)
    assert send(build_report, Report, report.pk) is False
    report.refresh_from_db()
    assert report.status == Report.Status.QUEUED and report.dispatched_at is None

    monkeypatch.setattr(build_report, "delay", lambda pk: sent.append(pk))
    assert requeue_pending() == {"reports": 1, "clips": 0, "resampling": 0}
    report.refresh_from_db()
    assert sent == [report.pk] and report.dispatched_at is not None
    # Work the broker took is not sent twice.
    assert requeue_pending() == {"reports": 0, "clips": 0, "resampling": 0}


def test_a_report_retried_long_after_its_creation_is_running_not_abandoned(live_study, settings):
    """Reports keep the work timing of every outbox row: a rebuild started now is judged by
    when it last changed, not by when the report was first created."""
    from datetime import timedelta

    from django.utils import timezone

    from studies.services.reports import report_retry
    from studies.services.work import work_retryable

    settings.CELERY_TASK_ALWAYS_EAGER = False  # a worker holds running rows
    report = Report.objects.create(study=live_study, trigger="test")
    long_ago = timezone.now() - timedelta(hours=2)
    Report.objects.filter(pk=report.pk).update(
        created_at=long_ago, queued_at=long_ago, updated_at=long_ago, status=Report.Status.FAILED
    )
    report_retry(report=report)  # queued again now (sent on commit, which a test never reaches)
    Report.objects.filter(pk=report.pk).update(status=Report.Status.RUNNING, dispatched_at=timezone.now())
    report.refresh_from_db()
    assert report.queued_at > long_ago
    # A worker took it a moment ago: not abandoned, so a "retry failed work" leaves it alone.
    Report.objects.filter(pk=report.pk).update(updated_at=timezone.now())
    assert not work_retryable(Report.objects.filter(pk=report.pk)).exists()
    # Running past the build's hard time limit since it last changed: its worker died.
    Report.objects.filter(pk=report.pk).update(updated_at=long_ago)
    assert work_retryable(Report.objects.filter(pk=report.pk)).exists()
