"""Background work that failed or that nobody will finish, queued again (the admin's retries).

Every kind of work (clip renders, re-sampling runs, reports, power analyses) is retried the
same way whether Celery runs eagerly (embedded) or on workers: failed work, and work the
broker never took or whose worker died (:func:`studies.dispatch.abandoned`), is queued
again; work a live worker holds is left to it.
"""

from __future__ import annotations

from django.db.models import Q, QuerySet

from studies.dispatch import BUILD_REPORT, RENDER_CLIP, RESAMPLE, abandoned
from studies.models import Report, ResampleRun, StimulusJob, Study
from studies.services.paper_studies import runs_after_resample
from studies.services.power import study_power_request
from studies.services.reports import report_retry
from studies.services.resampling import run_retry
from studies.services.stimuli import job_retry

__all__ = ["work_retryable", "work_retry", "resume_generation", "study_work_retry"]

# Per kind of work: its task, the field saying when its row last changed, how to retry one.
_KINDS = {
    StimulusJob: (RENDER_CLIP, "updated_at", lambda row: job_retry(job=row)),
    ResampleRun: (RESAMPLE, "updated_at", lambda row: run_retry(run=row)),
    Report: (BUILD_REPORT, "updated_at", lambda row: report_retry(report=row)),
}


def work_retryable(rows: QuerySet) -> QuerySet:
    """The rows of ``rows`` (clip jobs, re-sampling runs or reports) that a retry queues again."""
    task, since, _ = _KINDS[rows.model]
    lost = abandoned(rows, task, since=since).values("pk")
    return rows.filter(Q(status=rows.model.Status.FAILED) | Q(pk__in=lost))


def work_retry(*, rows: QuerySet) -> int:
    """Queue again the failed or abandoned rows of ``rows``; return how many."""
    *_, retry = _KINDS[rows.model]
    retried = list(work_retryable(rows))
    for row in retried:
        retry(row)
    return len(retried)


def resume_generation(*, study: Study) -> int:
    """Queue again the study's failed or abandoned re-sampling runs and clip renders (after an
    interrupted build, say); return how many clips. Once its runs are done the study is
    finalized (here, or by the worker that finishes the last run)."""
    runs = ResampleRun.objects.filter(clips__group__study=study).distinct()
    work_retry(rows=runs)
    if runs.exists():
        runs_after_resample(study=study)
    return work_retry(rows=StimulusJob.objects.filter(clip__group__study=study))


def study_work_retry(*, study: Study) -> dict[str, int]:
    """Queue again every failed or abandoned piece of ``study``'s work; return counts per kind."""
    runs = ResampleRun.objects.filter(clips__group__study=study).distinct()
    counts = {"resampling": work_retryable(runs).count()}
    counts["clips"] = resume_generation(study=study)  # the runs, then the clips they allow
    counts["reports"] = work_retry(rows=study.reports.all())
    counts["power"] = 0
    if (study.power_result or {}).get("status") == "failed":
        study_power_request(study=study)
        counts["power"] = 1
    return counts
