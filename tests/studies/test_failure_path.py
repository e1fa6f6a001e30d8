"""Work that fails says so on its row, and every kind can be retried, eager or on workers.

The tasks run eagerly here (``CELERY_TASK_ALWAYS_EAGER``, as in every test without a broker):
a transient error is retried in-process up to ``max_retries``, then the task gives up.
"With workers" is the same code with eager mode off and the broker replaced by a recorder.
"""

from __future__ import annotations

from datetime import timedelta

import pytest
from celery.exceptions import Retry
from django.db import IntegrityError, OperationalError
from django.urls import reverse
from django.utils import timezone

from studies import tasks
from studies.dispatch import TIME_LIMIT_S
from studies.models import Clip, MotionDatabase, MotionRecord, Report, ResampleRun, StimulusJob, Study
from studies.services.work import resume_generation, study_work_retry, work_retry, work_retryable

pytestmark = pytest.mark.django_db

FAILED, DONE, QUEUED, RUNNING = "failed", "done", "queued", "running"


def _down(*args, **kwargs):
    raise OperationalError("server closed the connection unexpectedly")


@pytest.fixture
def database(db) -> MotionDatabase:
    database = MotionDatabase.objects.create(name="db", directory="motion/db")
    MotionRecord.objects.create(
        database=database,
        file="motion/db/a.bvh",
        actor="A",
        emotion="happiness",
        action="walk",
        fps=60,
        n_frames=120,
        checksum="0" * 64,
    )
    return database


@pytest.fixture
def make_job(live_study, database):
    """Factory: a clip of ``live_study`` made from the recording, with its job in ``status``."""
    group, record = live_study.groups.first(), database.records.first()
    counter = iter(range(10_000))

    def make(status: str = QUEUED, **fields) -> StimulusJob:
        clip = Clip.objects.create(
            group=group,
            name=f"mocap {next(counter)}",
            intended_emotion="happiness",
            source=Clip.Source.MOCAP,
            source_record=record,
        )
        return StimulusJob.objects.create(clip=clip, record=record, status=status, **fields)

    return make


@pytest.fixture
def make_run(database):
    counter = iter(range(10_000))

    def make(status: str = QUEUED, **fields) -> ResampleRun:
        return ResampleRun.objects.create(
            database=database, actor="A", emotion="happiness", seed=next(counter), status=status, **fields
        )

    return make


def _done_job(*, job):
    StimulusJob.objects.filter(pk=job.pk).update(status=DONE, error="")
    job.refresh_from_db()
    return job


def _done_run(*, run):
    ResampleRun.objects.filter(pk=run.pk).update(status=DONE, output="resampled/x", error="")
    run.refresh_from_db()
    return run


def _done_report(*, report):
    Report.objects.filter(pk=report.pk).update(status=DONE, error="")
    report.refresh_from_db()
    return report


# -- a task that gives up marks its row failed, with the reason ---------------------------------


@pytest.fixture
def retries_run_in_process():
    """As on a worker, each retry runs (here at once, in-process) until max_retries are spent:
    eager errors do not propagate, so ``apply`` runs the retries itself."""
    conf = tasks.render_clip.app.conf
    before, conf.task_eager_propagates = conf.task_eager_propagates, False
    yield
    conf.task_eager_propagates = before


def _flaky_render(attempts: list):
    def flaky(*, job):
        StimulusJob.objects.filter(pk=job.pk).update(status=RUNNING)  # as job_run does first
        attempts.append(job.pk)
        _down()

    return flaky


def test_a_render_that_runs_out_of_retries_is_failed_not_left_running(
    make_job, monkeypatch, retries_run_in_process
):
    job, attempts = make_job(), []
    monkeypatch.setattr(tasks, "job_run", _flaky_render(attempts))
    result = tasks.render_clip.apply(args=[job.pk])
    assert result.state == "FAILURE" and len(attempts) == 1 + tasks.render_clip.max_retries
    job.refresh_from_db()
    assert job.status == FAILED
    assert job.error == "gave up after 5 retries: OperationalError: server closed the connection unexpectedly"


def test_eager_a_transient_error_fails_the_render_at_once(make_job, monkeypatch):
    """Embedded (no worker), the retry would only go back to the caller: the row says why."""
    job, attempts = make_job(), []
    monkeypatch.setattr(tasks, "job_run", _flaky_render(attempts))
    with pytest.raises(Retry):
        tasks.render_clip.delay(job.pk)
    job.refresh_from_db()
    assert len(attempts) == 1 and job.status == FAILED
    assert job.error == "not retried (no worker): OperationalError: server closed the connection unexpectedly"


def test_an_unexpected_database_error_fails_the_render_with_its_reason(make_job, monkeypatch):
    job = make_job()

    def broken(*, job):
        raise IntegrityError("NOT NULL constraint failed: studies_clip.name")

    monkeypatch.setattr(tasks, "job_run", broken)
    with pytest.raises(IntegrityError):
        tasks.render_clip.delay(job.pk)
    job.refresh_from_db()
    assert (job.status, job.error) == (
        FAILED,
        "IntegrityError: NOT NULL constraint failed: studies_clip.name",
    )


def test_a_resampling_run_that_runs_out_of_retries_is_failed(make_run, monkeypatch, retries_run_in_process):
    run = make_run()
    monkeypatch.setattr(tasks, "run_execute", _down)
    assert tasks.resample.apply(args=[run.pk]).state == "FAILURE"
    run.refresh_from_db()
    assert run.status == FAILED and run.error.startswith("gave up after 5 retries: OperationalError")


def test_a_report_that_runs_out_of_retries_is_failed(live_study, monkeypatch, retries_run_in_process):
    report = Report.objects.create(study=live_study)
    monkeypatch.setattr(tasks, "report_build", _down)
    assert tasks.build_report.apply(args=[report.pk]).state == "FAILURE"
    report.refresh_from_db()
    assert report.status == FAILED and report.finished_at is not None
    assert report.error.startswith("gave up after 5 retries: OperationalError")


def test_a_power_analysis_that_runs_out_of_retries_is_failed(live_study, monkeypatch, retries_run_in_process):
    Study.objects.filter(pk=live_study.pk).update(power_result={"status": "queued"})
    monkeypatch.setattr(tasks, "study_power_compute", _down)
    assert tasks.compute_power.apply(args=[live_study.pk]).state == "FAILURE"
    result = Study.objects.get(pk=live_study.pk).power_result
    assert result["status"] == "failed" and result["error"].startswith("gave up after 5 retries")


# -- what a retry takes: failed work, and work nobody will finish ---------------------------------


def test_eager_every_unfinished_row_is_retryable(make_job):
    jobs = {status: make_job(status) for status in (QUEUED, RUNNING, FAILED, DONE)}
    retryable = set(work_retryable(StimulusJob.objects.all()))
    assert retryable == {jobs[QUEUED], jobs[RUNNING], jobs[FAILED]}  # no worker holds anything


@pytest.fixture
def with_workers(settings, monkeypatch):
    """Eager mode off; the broker records what it is sent, per task name."""
    settings.CELERY_TASK_ALWAYS_EAGER = False
    sent: dict[str, list[int]] = {}
    for task in (tasks.render_clip, tasks.resample, tasks.build_report, tasks.compute_power):
        monkeypatch.setattr(task, "delay", lambda pk, name=task.name: sent.setdefault(name, []).append(pk))
    return sent


def _long_ago(model, row, task: str, field: str = "updated_at") -> None:
    model.objects.filter(pk=row.pk).update(
        **{field: timezone.now() - timedelta(seconds=TIME_LIMIT_S[task] + 60)}
    )


def test_with_workers_a_retry_leaves_work_a_worker_holds(
    make_job, with_workers, django_capture_on_commit_callbacks
):
    now = timezone.now()
    failed = make_job(FAILED, error="RuntimeError: ffmpeg died")
    held = make_job(RUNNING)  # a worker is rendering it right now
    lost = make_job(RUNNING)  # its worker died: running past the task's time limit
    _long_ago(StimulusJob, lost, tasks.render_clip.name)
    taken = make_job(QUEUED, dispatched_at=now)  # in the broker's queue
    never_sent = make_job(QUEUED)  # the broker was down
    make_job(DONE)
    with django_capture_on_commit_callbacks(execute=True):
        assert work_retry(rows=StimulusJob.objects.all()) == 3
    assert sorted(with_workers[tasks.render_clip.name]) == sorted([failed.pk, lost.pk, never_sent.pk])
    assert StimulusJob.objects.get(pk=failed.pk).error == ""
    assert {j.pk: j.status for j in StimulusJob.objects.filter(pk__in=[held.pk, taken.pk])} == {
        held.pk: RUNNING,
        taken.pk: QUEUED,
    }


def test_with_workers_resume_generation_queues_failed_and_abandoned_work(
    live_study, make_job, make_run, with_workers, django_capture_on_commit_callbacks
):
    group = live_study.groups.first()
    runs = {"failed": make_run(FAILED), "held": make_run(RUNNING), "lost": make_run(RUNNING)}
    _long_ago(ResampleRun, runs["lost"], tasks.resample.name)
    for slot, run in enumerate(runs.values()):
        Clip.objects.create(
            group=group,
            name=f"re-sampled {slot}",
            intended_emotion="happiness",
            source=Clip.Source.RESAMPLED,
            resample_run=run,
            resample_slot=0,
            selection=Clip.Selection.AUTOMATIC,
        )
    failed_job, held_job = make_job(FAILED), make_job(RUNNING)
    with django_capture_on_commit_callbacks(execute=True):
        assert resume_generation(study=live_study) == 1
    assert sorted(with_workers[tasks.resample.name]) == sorted([runs["failed"].pk, runs["lost"].pk])
    assert with_workers[tasks.render_clip.name] == [failed_job.pk]
    assert ResampleRun.objects.get(pk=runs["held"].pk).status == RUNNING
    assert StimulusJob.objects.get(pk=held_job.pk).status == RUNNING


def test_with_workers_a_study_retry_covers_reports_and_power(
    live_study, with_workers, django_capture_on_commit_callbacks
):
    failed = Report.objects.create(study=live_study, status=FAILED, error="ValueError: no data")
    Report.objects.create(study=live_study, status=DONE)
    lost = Report.objects.create(study=live_study, status=RUNNING)
    _long_ago(Report, lost, tasks.build_report.name)  # last changed before the build limit
    Study.objects.filter(pk=live_study.pk).update(power_result={"status": "failed", "error": "queue down"})
    live_study.refresh_from_db()
    with django_capture_on_commit_callbacks(execute=True):
        counts = study_work_retry(study=live_study)
    assert counts == {"resampling": 0, "clips": 0, "reports": 2, "power": 1}
    assert sorted(with_workers[tasks.build_report.name]) == sorted([failed.pk, lost.pk])
    assert with_workers[tasks.compute_power.name] == [live_study.pk]


# -- the admin's retry action, for every kind of work ----------------------------------------------


def _retry(client, model: str, pks: list[int]):
    return client.post(
        reverse(f"admin:studies_{model}_changelist"),
        {"action": "retry_work", "_selected_action": [str(pk) for pk in pks]},
        follow=True,
    )


def test_the_admin_retries_every_kind_of_work_eagerly(
    client, staff_user, live_study, make_job, make_run, monkeypatch, django_capture_on_commit_callbacks
):
    monkeypatch.setattr(tasks, "job_run", _done_job)
    monkeypatch.setattr(tasks, "run_execute", _done_run)
    monkeypatch.setattr(tasks, "report_build", _done_report)
    job, run = make_job(FAILED, error="x"), make_run(FAILED, error="x")
    report = Report.objects.create(study=live_study, status=FAILED, error="x")
    client.force_login(staff_user)
    for model, row in (("stimulusjob", job), ("resamplerun", run), ("report", report)):
        with django_capture_on_commit_callbacks(execute=True):
            page = _retry(client, model, [row.pk])
        assert page.status_code == 200
        assert "Queued again: 1 of 1" in page.content.decode()
        row.refresh_from_db()
        assert (row.status, row.error) == (DONE, ""), model
    with django_capture_on_commit_callbacks(execute=True):
        page = _retry(client, "study", [live_study.pk])
    assert "Queued again: nothing" in page.content.decode()


def test_the_admin_retry_needs_the_change_permission(client, staff_user, make_job):
    job = make_job(FAILED, error="x")
    staff_user.user_permissions.remove(*staff_user.user_permissions.filter(codename="change_stimulusjob"))
    client.force_login(staff_user)
    page = client.get(reverse("admin:studies_stimulusjob_changelist"))
    assert page.status_code == 200 and "retry_work" not in page.content.decode()
    _retry(client, "stimulusjob", [job.pk])
    assert StimulusJob.objects.get(pk=job.pk).status == FAILED
