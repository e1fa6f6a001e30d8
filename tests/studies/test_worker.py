"""The stimulus pipeline on a real Celery worker consuming from Redis.

A worker process is started against the test database and the same media folder. Tests:
both paper studies fan out over the worker's two pool processes, each render and run once;
a worker child killed with SIGKILL in the middle of a render leaves no broken clip, and the
re-delivered task produces it.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from django.conf import settings
from django.core.management import call_command
from django.db import connection

from studies.models import Clip, ResampleRun, StimulusJob, Study
from studies.services.paper_studies import demo_study_build
from studies.services.stimuli import media_path
from synthesis.encode import probe_video
from tests.support.processes import celery_producer
from webapp.celery import app as celery_app

pytestmark = [pytest.mark.django_db(transaction=True), pytest.mark.services]
ROOT = Path(__file__).resolve().parents[2]


def _worker_env(redis_url: str) -> dict:
    env = {
        **os.environ,
        "DJANGO_SETTINGS_MODULE": "webapp.settings.test",
        "CELERY_BROKER_URL": redis_url,
        "KINOPSIS_TEST_MEDIA_ROOT": str(settings.MEDIA_ROOT),
        "KINOPSIS_TEST_WORKER": "1",  # the worker sends the tasks its tasks start (not eager)
        "PYTHONPATH": str(ROOT),
    }
    db = connection.settings_dict
    if connection.vendor == "postgresql":
        env["DATABASE_URL"] = (
            f"postgres://{db['USER'] or 'postgres'}@{db['HOST'] or '127.0.0.1'}:"
            f"{db['PORT'] or 5432}/{db['NAME']}"
        )
    else:
        env.pop("DATABASE_URL", None)
        env["KINOPSIS_SQLITE_PATH"] = db["NAME"]
    return env


@pytest.fixture
def worker(redis_url, tmp_path):
    """Start ``celery worker`` (2 pool processes) on both queues; stop it afterwards."""
    with celery_producer(redis_url):
        celery_app.control.purge()
        log = open(tmp_path / "worker.log", "w")  # noqa: SIM115
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "celery",
                "-A",
                "webapp",
                "worker",
                "-Q",
                "default,synthesis",
                "-c",
                "2",
                "--pool",
                "prefork",
                "-l",
                "INFO",
                "--without-gossip",
                "--without-mingle",
                "-n",
                f"test-{os.getpid()}@%h",
            ],
            cwd=ROOT,
            env=_worker_env(redis_url),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        proc.log_path = tmp_path / "worker.log"
        try:
            deadline = time.monotonic() + 60
            while "ready" not in proc.log_path.read_text() and time.monotonic() < deadline:
                assert proc.poll() is None, proc.log_path.read_text()
                time.sleep(0.3)
            yield proc
        finally:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(20)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
            log.close()


def _wait(predicate, *, timeout: float, worker=None, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        if worker is not None:
            assert worker.poll() is None, worker.log_path.read_text()[-3000:]
        time.sleep(0.25)
    log = worker.log_path.read_text()[-3000:] if worker is not None else ""
    raise AssertionError(f"timed out waiting for {what}\n{log}")


def _all_done(study) -> bool:
    jobs = StimulusJob.objects.filter(clip__group__study=study)
    return jobs.exists() and not jobs.exclude(status=StimulusJob.Status.DONE).exists()


def _assert_playable(study) -> None:
    for clip in Clip.objects.filter(group__study=study):
        assert clip.is_ready, clip
        info = probe_video(media_path(clip.video.name))
        assert info.n_frames > 10 and abs(info.duration_s - clip.duration_s) < 1e-6


def test_both_paper_studies_fan_out_over_the_worker_processes_once(worker, demo_database):
    # The command queues both studies and follows the workers until their work is finished.
    err = io.StringIO()
    call_command(
        "build_paper_studies",
        demo_database.name,
        frames=2_000,
        size="160x120",
        timeout=900,
        stdout=io.StringIO(),
        stderr=err,
    )
    one, two = Study.objects.get(slug="study1-representation"), Study.objects.get(slug="study2-source")
    assert _all_done(one) and _all_done(two), err.getvalue()[-2000:]
    assert one.groups.count() == 10 and two.groups.count() == 3
    assert Clip.objects.filter(group__study=two).count() == 30
    _assert_playable(one)
    _assert_playable(two)
    # Every piece of work ran once: one render per clip, one run per emotion, none repeated
    # (study 2's renders are started once however its five runs finish).
    jobs = StimulusJob.objects.filter(clip__group__study__in=[one, two])
    assert jobs.count() == 110 and set(jobs.values_list("attempts", flat=True)) == {1}
    runs = ResampleRun.objects.all()
    assert runs.count() == 5 and {r.status for r in runs} == {ResampleRun.Status.DONE}
    log = worker.log_path.read_text()
    succeeded = re.findall(r"/(ForkPoolWorker-\d+)\] Task (kinopsis\.synthesis\.\w+)\[[^]]+\] succeeded", log)
    tasks = Counter(name for _, name in succeeded)
    assert tasks == {"kinopsis.synthesis.render_clip": 110, "kinopsis.synthesis.resample": 5}, tasks
    assert len({process for process, _ in succeeded}) == 2  # fanned out over both pool processes
    # The progress lines reached the totals: 80 renders; 30 renders and 5 runs.
    assert "study1-representation: 80/80 finished" in err.getvalue()
    assert "study2-source: 35/35 finished" in err.getvalue()


def _pool_children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def test_a_worker_killed_mid_render_leaves_no_broken_clip(worker, demo_database, client):
    # A size no other test renders: outputs are keyed by their parameters, and a finished
    # file from an earlier test would make every render instant.
    study = demo_study_build(database=demo_database, slug="kill-test", size=(720, 540))
    stimuli = Path(settings.MEDIA_ROOT) / "clips"  # renders are written next to their public name
    _wait(
        lambda: any(stimuli.rglob(".*.part*")) or any(stimuli.rglob("*.part")),
        timeout=120,
        worker=worker,
        what="a render in progress",
    )
    running = StimulusJob.objects.filter(clip__group__study=study, status=StimulusJob.Status.RUNNING).first()
    assert running is not None
    half = running.clip
    assert not half.is_ready  # nothing is served while the file is being written
    for child in _pool_children(worker.pid):
        os.kill(child, signal.SIGKILL)
    _wait(lambda: _all_done(study), timeout=600, worker=worker, what="the re-delivered renders")
    _assert_playable(study)
    half.refresh_from_db()
    assert half.is_ready and StimulusJob.objects.get(clip=half).attempts >= 2
    # The killed process may leave its hidden temporary file behind: it is never served.
    for stray in stimuli.rglob(".*.part*"):
        assert client.get(f"/media/{stray.relative_to(settings.MEDIA_ROOT)}").status_code == 404
    log = worker.log_path.read_text()
    assert "WorkerLostError" in log or "SIGKILL" in log or "signal 9" in log
