"""Study 2's chain (re-sampling runs, then its renders) under parallel completion, the
command line's progress when the work runs in-process, and the re-send timer never
sending twice what a build is still sending.

The real workers' fan-out (both studies on two pool processes, each piece of work once) is
in ``tests/studies/test_worker.py``, beside the worker fixture.
"""

from __future__ import annotations

import io
import re
import threading
from datetime import timedelta

import pytest
from django.core.management import call_command
from django.db import connection
from django.utils import timezone

from studies.dispatch import SEND_GRACE_S, requeue_pending
from studies.models import Clip, ResampleRun, StimulusJob, Study
from studies.services.paper_studies import STUDY2_SLUG, demo_study_build, resample_run_finish

pytestmark = pytest.mark.django_db(transaction=True)


def _build_study2(database) -> str:
    err = io.StringIO()
    call_command(
        "build_paper_studies",
        database.name,
        study="2",
        frames=2_000,
        size="160x120",
        stdout=io.StringIO(),
        stderr=err,
    )
    return err.getvalue()


def test_the_command_shows_study_2s_progress_while_it_builds_in_process(demo_database):
    output = _build_study2(demo_database)
    # 5 re-sampling runs, then 30 renders. Not a terminal: one line per item finished, each
    # written as the in-process task ends (refreshed from Celery's task_postrun signal).
    lines = re.findall(rf"^{STUDY2_SLUG}: (\d+)/35 (.*)$", output, flags=re.MULTILINE)
    counts = [int(n) for n, _ in lines]
    # (The fifth run's own line is skipped: the renders it starts finish inside its task.)
    assert counts == sorted(set(counts)) and counts[0] == 1 and counts[-1] == 35, output[-2000:]
    assert len(counts) >= 30, counts
    assert lines[-1][1] == "finished"
    assert any(eta.startswith("about ") for _, eta in lines[6:-1]), lines  # an estimate once renders run
    assert StimulusJob.objects.filter(status=StimulusJob.Status.DONE).count() == 30


def test_two_runs_finishing_at_once_start_study_2s_renders_once(demo_database):
    _build_study2(demo_database)
    study = Study.objects.get(slug=STUDY2_SLUG)
    # Back to the moment before the last runs finished: every run done, no render yet.
    StimulusJob.objects.filter(clip__group__study=study).delete()
    runs = list(ResampleRun.objects.filter(clips__group__study=study).distinct()[:2])
    barrier = threading.Barrier(2)
    errors: list[BaseException] = []

    def finish(run: ResampleRun) -> None:
        try:
            barrier.wait()
            resample_run_finish(run=run)
        except BaseException as exc:  # noqa: BLE001 (the test reports every thread's error)
            errors.append(exc)
        finally:
            connection.close()

    threads = [threading.Thread(target=finish, args=(run,)) for run in runs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    assert errors == []
    jobs = StimulusJob.objects.filter(clip__group__study=study)
    assert jobs.count() == Clip.objects.filter(group__study=study).count() == 30
    assert set(jobs.values_list("status", flat=True)) == {StimulusJob.Status.DONE}
    assert not ResampleRun.objects.filter(status=ResampleRun.Status.FAILED).exists()


def test_the_resend_timer_leaves_work_still_being_sent_and_resends_what_the_broker_missed(demo_database):
    # A study's renders queued, unsent (as while a build's commit is still sending them one
    # by one): the workers' 30 s timer must not send them a second time...
    study = demo_study_build(database=demo_database, slug="resend", size=(160, 120), enqueue=False)
    jobs = StimulusJob.objects.filter(clip__group__study=study)
    assert jobs.count() == 10 and not jobs.exclude(dispatched_at=None).exists()
    assert requeue_pending()["clips"] == 0
    # ...but two whose send failed a while ago (the broker was down) are sent again.
    missed = list(jobs.order_by("pk")[:2])
    StimulusJob.objects.filter(pk__in=[j.pk for j in missed]).update(
        queued_at=timezone.now() - timedelta(seconds=SEND_GRACE_S + 1)
    )
    assert requeue_pending()["clips"] == 2
    assert set(jobs.filter(status=StimulusJob.Status.DONE).values_list("pk", flat=True)) == {
        j.pk for j in missed
    }
