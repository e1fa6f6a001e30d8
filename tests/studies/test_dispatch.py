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
