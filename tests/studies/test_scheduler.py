"""Periodic work runs once per period however many schedulers send it.

``studies/services/leases.py`` and the periodic task ``kinopsis.dispatch.requeue_pending``
(``studies/tasks.py``, scheduled by ``CELERY_BEAT_SCHEDULE``). The end-to-end test starts two
real Celery workers, each with its own embedded beat (``--beat``: two schedulers, the
misconfiguration the lease is for), on Redis and the test database.
"""

from __future__ import annotations

import re
import sys
import time
from datetime import timedelta

import pytest
import yaml
from django.db import connection
from django.utils import timezone

from studies.models import PeriodicLease, Report
from studies.services.leases import LEASE_SHARE, lease_take
from studies.tasks import requeue
from tests.conftest import IN_CI, redis_database, xdist_worker_index
from tests.support.processes import ROOT, Proc, database_url, server_env, wait_for

PERIOD_S = 2.0


@pytest.mark.django_db
def test_a_lease_is_taken_once_per_period():
    now = timezone.now()
    assert lease_take(name="job", period_s=10, now=now)
    assert not lease_take(name="job", period_s=10, now=now)
    assert not lease_take(name="job", period_s=10, now=now + timedelta(seconds=5))
    assert lease_take(name="job", period_s=10, now=now + timedelta(seconds=10 * LEASE_SHARE))
    assert lease_take(name="other", period_s=10, now=now)  # one lease per kind of work
    assert PeriodicLease.objects.get(name="job").runs == 2
    with pytest.raises(ValueError, match="period_s"):
        lease_take(name="job", period_s=0)


@pytest.mark.django_db
def test_embedded_the_periodic_task_runs_in_process():
    # Eager (no broker): a send runs the task at once, so nothing ever waits to be re-sent;
    # the task still works when called (``manage.py requeue_pending`` does the same by hand).
    assert requeue.delay().get() == {"reports": 0, "clips": 0, "resampling": 0}
    assert requeue.delay().get() is None  # the same period: the lease is taken


def test_beat_is_one_service_and_workers_run_without_it():
    services = yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]
    assert services["beat"]["command"].startswith("celery -A webapp beat")
    assert "--beat" not in services["worker"]["command"] and " -B" not in services["worker"]["command"]
    assert services["beat"]["depends_on"]["migrate"] == {"condition": "service_completed_successfully"}


@pytest.fixture
def broker_db6(redis_url) -> str:
    """This test process's own Redis database (6 for gw5, as tests/e2e's own broker)."""
    return redis_database(redis_url, 11 - xdist_worker_index())


def _worker(env: dict, tmp_path, name: str) -> Proc:
    args = [
        sys.executable,
        "-m",
        "celery",
        "-A",
        "webapp",
        "worker",
        "--beat",
        "--schedule",
        str(tmp_path / f"beat-{name}"),
        "-Q",
        "default",
        "-c",
        "1",
        "--pool",
        "solo",
        "-l",
        "INFO",
        "--without-gossip",
        "--without-mingle",
        "-n",
        f"{name}@%h",
    ]
    return Proc(args, env=env, log_path=tmp_path / f"{name}.log")


@pytest.mark.services
@pytest.mark.django_db(transaction=True)
def test_two_workers_with_two_schedulers_run_the_periodic_work_once_per_period(broker_db6, tmp_path):
    if connection.vendor != "postgresql":
        if IN_CI:
            pytest.fail("the scheduler test must run on PostgreSQL in CI")
        pytest.skip("needs PostgreSQL (DATABASE_URL unset)")
    env = server_env(
        database=database_url(connection.settings_dict),
        broker=broker_db6,
        media_root=tmp_path / "media",
        settings="webapp.settings.test",
        KINOPSIS_REQUEUE_EVERY_S=str(PERIOD_S),
    )
    workers = [_worker(env, tmp_path, f"sched{i}") for i in range(2)]
    try:
        for w in workers:
            wait_for(lambda w=w: "ready" in w.log(), timeout=90, what="a worker", procs=tuple(workers))
        began = time.monotonic()
        time.sleep(8 * PERIOD_S)
        elapsed = time.monotonic() - began
    finally:
        for w in workers:
            w.stop()
    logs = [w.log(10**7) for w in workers]
    ticks = [len(re.findall(r"Scheduler: Sending due task requeue-pending", log)) for log in logs]
    # Celery logs each task's result: the counts of what it re-sent when it ran the work,
    # None when it found the period's lease taken.
    done = r"Task kinopsis\.dispatch\.requeue_pending\[[^\]]+\] succeeded in [0-9.]+s: "
    ran = sum(len(re.findall(done + r"\{", log)) for log in logs)
    skipped = sum(len(re.findall(done + "None", log)) for log in logs)
    assert all(ticks), f"each embedded beat must send its ticks: {ticks}"
    # Two schedulers sent about two ticks a period; the work ran at most once a period
    # (plus the run at each worker's start, which the lease also makes one).
    periods = elapsed / PERIOD_S
    assert sum(ticks) >= 1.5 * periods - 2, (ticks, periods)
    assert skipped >= periods / 2, (ran, skipped, ticks)
    print(f"{periods:.1f} periods: ticks {ticks}, ran {ran}, found the lease taken {skipped}")
    assert periods / LEASE_SHARE + 2 >= ran >= periods / 2, (ran, skipped, ticks, periods)
    assert PeriodicLease.objects.get(name="kinopsis.dispatch.requeue_pending").runs >= ran
    assert Report.objects.count() == 0  # nothing was pending: the work itself sent nothing
