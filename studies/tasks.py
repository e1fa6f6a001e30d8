"""Celery tasks: thin, idempotent adapters that re-fetch by id and call one service."""

from __future__ import annotations

from celery import shared_task

from studies.models import Report
from studies.services.reports import report_build


@shared_task(
    name="kinopsis.reports.build", acks_late=True, reject_on_worker_lost=True,
    soft_time_limit=600, time_limit=660,
)
def build_report(report_id: int) -> str:
    report = Report.objects.select_related("study").get(pk=report_id)
    if report.status == Report.Status.DONE:
        return report.html.name
    return report_build(report=report).html.name
