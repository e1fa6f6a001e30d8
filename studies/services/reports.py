"""Building the automated statistical report of a study (runs on a Celery worker)."""

from __future__ import annotations

import logging
from pathlib import Path

from django.utils import timezone

from studies import media_store
from studies.dispatch import BUILD_REPORT, enqueue_on_commit
from studies.models import Clip, Report, Study
from studies.selectors import responses_frame

__all__ = ["report_request", "report_build", "report_fail", "report_retry"]

logger = logging.getLogger(__name__)


def report_request(*, study: Study, trigger: str = "manual") -> Report:
    """Create a queued report and enqueue its build once the transaction commits."""
    report = Report.objects.create(study=study, trigger=trigger)
    enqueue_on_commit(BUILD_REPORT, Report, report.pk)
    return report


def report_fail(*, report_id: int, error: str) -> None:
    """Mark the report failed with the reason (its study page shows it; it can be retried)."""
    now = timezone.now()
    Report.objects.filter(pk=report_id).update(
        status=Report.Status.FAILED, error=error[:4000], finished_at=now, updated_at=now
    )


def report_retry(*, report: Report) -> None:
    """Queue the build of ``report`` again (after a failure, or a build a dead worker left)."""
    now = timezone.now()
    Report.objects.filter(pk=report.pk).update(
        status=Report.Status.QUEUED, error="", finished_at=None, queued_at=now, updated_at=now
    )
    enqueue_on_commit(BUILD_REPORT, Report, report.pk)


def stimuli_sentences(*, study: Study) -> list[str]:
    """What the methods paragraph must say of how the study's stimuli were made."""
    if not Clip.objects.filter(group__study=study, source=Clip.Source.RESAMPLED).exists():
        return []
    # Heavy (scipy): loaded by the worker that builds, not the web process.
    from synthesis.lgb_walk import METHODS_TEXT

    return [METHODS_TEXT]


def report_build(*, report: Report) -> Report:
    """Run the analysis on the study's responses and write the report files."""
    # Heavy (statsmodels, matplotlib): loaded by the worker that builds, not the web process.
    from analysis.pipeline import run_analysis
    from analysis.report import write_report

    report.status = Report.Status.RUNNING
    report.save(update_fields=["status", "updated_at"])
    study = report.study
    try:
        # Completed, non-pilot participants (abandoned sessions are partial), by pseudonym.
        frame = responses_frame(study=study, completed_only=True)
        result = run_analysis(
            frame,
            between="group",
            labels=list(study.emotion_labels),
            too_fast=study.too_fast_analysis,
            too_fast_max_share=study.too_fast_max_share,
            catch_min_share=study.gold_min_share,
        )
        rel = Path("reports") / study.slug / f"report-{report.pk}"
        # Written locally, then stored (moved into MEDIA_ROOT, or uploaded to the bucket).
        with media_store.staging_dir(rel.parent) as outdir:
            write_report(result, outdir, title=study.name, stimuli=stimuli_sentences(study=study))
            media_store.store_tree(rel, outdir, replace=True)
    except Exception as exc:  # the experimenter sees the reason in the admin
        report.status = Report.Status.FAILED
        report.error = f"{type(exc).__name__}: {exc}"
        report.finished_at = timezone.now()
        report.save(update_fields=["status", "error", "finished_at", "updated_at"])
        logger.exception("report %s of %s failed", report.pk, study.slug)
        return report
    report.status = Report.Status.DONE
    report.directory = str(rel)
    report.html.name = str(rel / "report.html")
    report.n_participants = frame["participant"].nunique() if len(frame) else 0
    report.error = ""
    report.finished_at = timezone.now()
    report.save()
    return report
