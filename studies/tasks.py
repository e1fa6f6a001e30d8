"""Celery tasks: thin, idempotent adapters that re-fetch by id and call one service.

Heavy work (rendering, re-sampling) is named ``kinopsis.synthesis.*`` and routed to the
``synthesis`` queue. Every task acknowledges late and is re-queued if its worker dies
(``acks_late`` + ``reject_on_worker_lost``); only transient errors (database or broker
connections) are retried, with exponential backoff; hard and soft time limits bound a
stuck render. A task that gives up (retries exhausted, or an error it does not handle)
marks its row failed with the reason (:class:`MarksFailure`), so nothing stays "running".
"""

from __future__ import annotations

import logging

from celery import Task, shared_task
from celery.exceptions import Retry
from celery.signals import worker_ready
from django.conf import settings
from django.db import DatabaseError, InterfaceError, OperationalError

from studies import dispatch
from studies.dispatch import requeue_pending
from studies.models import Report, ResampleRun, StimulusJob, Study
from studies.services.leases import lease_take
from studies.services.paper_studies import resample_run_finish
from studies.services.power import study_power_compute, study_power_fail
from studies.services.reports import report_build, report_fail
from studies.services.resampling import run_execute, run_fail
from studies.services.stimuli import job_fail, job_run

logger = logging.getLogger(__name__)
TRANSIENT = (OperationalError, InterfaceError, ConnectionError, TimeoutError)

# How each task records on its row that it gave up: (row id, reason) -> None.
FAILURES = {
    dispatch.BUILD_REPORT: lambda pk, error: report_fail(report_id=pk, error=error),
    dispatch.RENDER_CLIP: lambda pk, error: job_fail(job_id=pk, error=error),
    dispatch.RESAMPLE: lambda pk, error: run_fail(run_id=pk, error=error),
    dispatch.COMPUTE_POWER: lambda pk, error: study_power_fail(study_id=pk, error=error),
}


class MarksFailure(Task):
    """A task that marks its row failed, with the reason, when it gives up.

    It gives up on an error it does not retry, on a transient error once ``max_retries``
    are spent, and, when eager (embedded, no worker), on the first transient error: the
    retry would go back to the caller instead of running later.
    """

    def __call__(self, *args, **kwargs):
        try:
            return super().__call__(*args, **kwargs)
        except Retry as exc:
            if self.request.is_eager:
                self._mark_failed(args, kwargs, exc.exc, "not retried (no worker)")
            raise
        except Exception as exc:
            spent = isinstance(exc, TRANSIENT) and self.request.retries
            self._mark_failed(
                args, kwargs, exc, f"gave up after {self.request.retries} retries" if spent else ""
            )
            raise

    def _mark_failed(self, args, kwargs, exc, why: str) -> None:
        pk = args[0] if args else next(iter(kwargs.values()), None)  # every task takes one id
        reason = f"{type(exc).__name__}: {exc}"
        reason = f"{why}: {reason}" if why else reason
        try:
            FAILURES[self.name](pk, reason)
        except Exception:  # the database may be what failed: the worker log keeps the reason
            logger.exception("could not mark %s(%s) failed (%s)", self.name, pk, reason)


_HEAVY = dict(
    base=MarksFailure,
    acks_late=True,
    reject_on_worker_lost=True,
    autoretry_for=TRANSIENT,
    retry_backoff=5,
    retry_backoff_max=300,
    retry_jitter=True,
    max_retries=5,
)


@shared_task(
    name=dispatch.BUILD_REPORT,
    soft_time_limit=600,
    time_limit=dispatch.TIME_LIMIT_S[dispatch.BUILD_REPORT],
    **_HEAVY,
)
def build_report(report_id: int) -> str:
    report = Report.objects.select_related("study").get(pk=report_id)
    if report.status == Report.Status.DONE:
        return report.html.name
    return report_build(report=report).html.name


@shared_task(
    name=dispatch.RENDER_CLIP,
    soft_time_limit=900,
    time_limit=dispatch.TIME_LIMIT_S[dispatch.RENDER_CLIP],
    **_HEAVY,
)
def render_clip(job_id: int) -> str:
    job = StimulusJob.objects.select_related("clip", "record", "candidate__run").get(pk=job_id)
    if job.status == StimulusJob.Status.DONE and job.clip.is_ready:
        return job.clip.video.name
    try:
        return job_run(job=job).clip.video.name
    except TRANSIENT:
        raise
    except DatabaseError:
        raise
    except Exception as exc:  # a permanent failure: the experimenter sees it and can retry
        logger.exception("render of clip %s failed", job.clip_id)
        job_fail(job_id=job_id, error=f"{type(exc).__name__}: {exc}")
        return ""


@shared_task(
    name=dispatch.RESAMPLE,
    soft_time_limit=1800,
    time_limit=dispatch.TIME_LIMIT_S[dispatch.RESAMPLE],
    **_HEAVY,
)
def resample(run_id: int) -> str:
    run = ResampleRun.objects.get(pk=run_id)
    if run.status == ResampleRun.Status.DONE and run.output:
        return run.output
    try:
        output = run_execute(run=run).output
    except TRANSIENT:
        raise
    except Exception as exc:
        logger.exception("re-sampling run %s failed", run_id)
        run_fail(run_id=run_id, error=f"{type(exc).__name__}: {exc}")
        return ""
    resample_run_finish(run=run)
    return output


def _requeue_in_lease() -> dict[str, int] | None:
    """Send the work the broker never took, if this period's lease is ours (else None)."""
    if not lease_take(name=dispatch.REQUEUE, period_s=settings.KINOPSIS_REQUEUE_EVERY_S):
        return None
    counts = requeue_pending()
    if any(counts.values()):
        logger.info("requeued pending work: %s", counts)
    return counts


@shared_task(name=dispatch.REQUEUE, ignore_result=True, soft_time_limit=60, time_limit=90)
def requeue() -> dict[str, int] | None:
    """Periodic (celery beat, ``CELERY_BEAT_SCHEDULE``): once per period across every worker."""
    return _requeue_in_lease()


@worker_ready.connect
def _requeue_at_start(sender=None, **_kwargs) -> None:
    """Send what waited while the broker was down as soon as a worker is up (under the same
    lease, so a fleet starting together sends it once); beat sends the later periods."""
    try:
        _requeue_in_lease()
    except Exception:  # a database hiccup must not stop the worker from starting
        logger.exception("requeue_pending failed")


@shared_task(
    name=dispatch.COMPUTE_POWER,
    soft_time_limit=1800,
    time_limit=dispatch.TIME_LIMIT_S[dispatch.COMPUTE_POWER],
    **_HEAVY,
)
def compute_power(study_id: int) -> dict:
    return study_power_compute(study=Study.objects.get(pk=study_id))
