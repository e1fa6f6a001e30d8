"""Fixtures shared by every test package.

Real data lives in ``../shared`` beside the project; a user's clone has none, so tests that
need it skip there. In CI (``CI=true``) a missing ``../shared`` is a failure, not a skip.
"""

from __future__ import annotations

import os
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
IN_CI = os.environ.get("CI", "").lower() in {"1", "true", "yes"}


def _shared_dir(*parts: str) -> Path:
    path = SHARED.joinpath(*parts)
    if not path.exists():
        if IN_CI:
            pytest.fail(f"{path} is missing: CI must run the tests on the shared real data")
        pytest.skip(f"{path} is absent (only present beside the project's own checkout)")
    return path


@pytest.fixture(scope="session")
def bandai_dir() -> Path:
    """The 20 real Bandai-Namco BVH files (30 fps, cm, ZXY, 6 channels per joint)."""
    return _shared_dir("mocap", "bandai-namco-1")


@pytest.fixture(scope="session")
def oracles_dir() -> Path:
    """Reference statistics (R / JASP outputs) for the analysis tests."""
    return _shared_dir("oracles")


def _service_problems() -> list[str]:
    """Return what is wrong with the real services CI must test against."""
    problems = []
    db_url = os.environ.get("DATABASE_URL", "")
    broker = os.environ.get("CELERY_BROKER_URL", "")
    if not db_url.startswith(("postgres://", "postgresql://")):
        problems.append("DATABASE_URL must point at PostgreSQL in CI")
    else:
        import psycopg

        try:
            # The server's maintenance database: the named one may not exist before the tests.
            parts = urlsplit(db_url)
            maintenance = urlunsplit((parts.scheme, parts.netloc, "/postgres", "", ""))
            psycopg.connect(maintenance, connect_timeout=5).close()
        except psycopg.Error as exc:
            problems.append(f"PostgreSQL unreachable at {db_url}: {exc}")
    if not broker.startswith("redis://"):
        problems.append("CELERY_BROKER_URL must point at Redis in CI")
    else:
        import redis

        try:
            redis.Redis.from_url(broker, socket_connect_timeout=5).ping()
        except redis.RedisError as exc:
            problems.append(f"Redis unreachable at {broker}: {exc}")
    return problems


def pytest_sessionstart(session: pytest.Session) -> None:
    if IN_CI:
        problems = _service_problems()
        if problems:
            raise pytest.UsageError("CI needs the real services: " + "; ".join(problems))


def xdist_worker_index() -> int:
    """0 in a serial run, N in pytest-xdist's worker ``gwN``."""
    name = os.environ.get("PYTEST_XDIST_WORKER", "")
    return int(name[2:]) if name[2:].isdigit() else 0


def redis_database(url: str, db: int) -> str:
    """``url`` on Redis database ``db`` (same server, a keyspace of its own)."""
    parts = urlsplit(url)
    return urlunsplit((parts.scheme, parts.netloc, f"/{db}", "", ""))


@pytest.fixture(scope="session")
def redis_url() -> str:
    """The real Redis broker URL; skips on a machine without one (fails in CI).

    Under pytest-xdist each worker gets a database of its own (15, 14, ...): workers started
    by one test process purge their queue and must not take another process's tasks.
    """
    url = os.environ.get("CELERY_BROKER_URL", "")
    if not url.startswith("redis://"):
        if IN_CI:
            pytest.fail("CELERY_BROKER_URL must point at Redis in CI")
        pytest.skip("no Redis broker configured (CELERY_BROKER_URL unset)")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return redis_database(url, 15 - xdist_worker_index())
    return url


@pytest.fixture(scope="session", autouse=True)
def _live_server_backlog() -> None:
    """Give Django's test server a listen backlog like gunicorn's (2048), not socketserver's 5.

    The concurrency tests open 50 connections at once; with a backlog of 5 the kernel resets
    the surplus before the server sees them, which says nothing about the app.
    """
    from django.core.servers.basehttp import ThreadedWSGIServer

    ThreadedWSGIServer.request_queue_size = 256


@pytest.fixture(autouse=True)
def _tasks_in_process():
    """Every test starts with Celery eager; a test that starts a worker switches it off itself.

    Restored after each test too, with fresh connection pools, so a test that failed while
    publishing to a broker cannot leave the next one publishing to a closed pool.
    """
    from webapp.celery import app

    app.conf.task_always_eager = True
    yield
    if not app.conf.task_always_eager:
        from kombu import pools

        app.conf.task_always_eager = True
        pools.reset()
        app._pool = None
        app.amqp._producer_pool = None


@pytest.fixture(scope="session")
def django_db_setup(django_db_setup, django_db_blocker):
    """pytest-django's test database, with PostgreSQL sessions left by servers closed at the end.

    Gunicorn, Celery and live-server threads started by the tests may keep a connection open
    until they exit; PostgreSQL refuses to drop a database in use, which left the test
    database behind.
    """
    yield
    from django.db import connection

    if connection.vendor != "postgresql":
        return
    with django_db_blocker.unblock(), connection.cursor() as cursor:
        cursor.execute(
            "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
            "WHERE datname = current_database() AND pid <> pg_backend_pid()"
        )


# -- media in a real S3 API (moto's standalone server) -------------------------------------------


def _s3_answers(endpoint: str) -> bool:
    import urllib.error
    import urllib.request

    try:
        urllib.request.urlopen(endpoint, timeout=2).close()
    except urllib.error.HTTPError:
        return True  # an S3 error document is an answer
    except OSError:
        return False
    return True


def _moto_server_command() -> str | None:
    import shutil
    import sys

    beside = Path(sys.executable).parent / "moto_server"
    return str(beside) if beside.exists() else shutil.which("moto_server")


@pytest.fixture(scope="session")
def s3_endpoint():
    """The URL of a real S3 API: ``KINOPSIS_TEST_S3_ENDPOINT`` (CI starts moto_server there).

    Without it, a ``moto_server`` of this session's own on a free port when the command is
    installed, else the test skips; in CI an endpoint that does not answer is a failure.
    """
    import socket
    import subprocess
    import time

    endpoint = os.environ.get("KINOPSIS_TEST_S3_ENDPOINT", "").rstrip("/")
    if endpoint and _s3_answers(endpoint):
        yield endpoint
        return
    if IN_CI:
        pytest.fail(f"CI needs an S3 API at KINOPSIS_TEST_S3_ENDPOINT (got {endpoint or 'nothing'})")
    command = _moto_server_command()
    if command is None:
        pytest.skip("no S3 API: set KINOPSIS_TEST_S3_ENDPOINT or install moto[server]")
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = subprocess.Popen(
        [command, "-H", "127.0.0.1", "-p", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    endpoint = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while not _s3_answers(endpoint):
            if server.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"moto_server did not start on {endpoint}")
            time.sleep(0.2)
        yield endpoint
    finally:
        server.terminate()
        server.wait(timeout=10)


@pytest.fixture
def s3_media(s3_endpoint, settings, monkeypatch, tmp_path):
    """Media in a fresh private bucket of the S3 API, for this test only.

    Sets boto3's standard environment (endpoint, keys, region) and ``KINOPSIS_MEDIA_BUCKET``,
    and the settings base.py derives from them (``STORAGES["default"]``, the CSP's media
    origins); returns a namespace with ``bucket``, ``endpoint`` and a boto3 ``client``.
    """
    import types
    import uuid

    import boto3

    from webapp.settings.base import media_origins, media_storage

    bucket = f"kinopsis-test-{uuid.uuid4().hex[:16]}"
    environ = {
        "AWS_ENDPOINT_URL_S3": s3_endpoint,
        "AWS_ACCESS_KEY_ID": "testing",
        "AWS_SECRET_ACCESS_KEY": "testing",
        "AWS_DEFAULT_REGION": "us-east-1",
        "KINOPSIS_MEDIA_BUCKET": bucket,
    }
    for name, value in environ.items():
        monkeypatch.setenv(name, value)
    for name in ("AWS_ENDPOINT_URL", "AWS_PROFILE", "AWS_SESSION_TOKEN", "KINOPSIS_MEDIA_ADDRESSING_STYLE"):
        monkeypatch.delenv(name, raising=False)
    client = boto3.client("s3", endpoint_url=s3_endpoint, region_name="us-east-1")
    client.create_bucket(Bucket=bucket)

    settings.KINOPSIS_MEDIA_BUCKET = bucket
    settings.KINOPSIS_MEDIA_CACHE_DIR = tmp_path / "media-cache"
    settings.STORAGES = {**settings.STORAGES, "default": media_storage(bucket)}
    origins = media_origins(bucket, environ=os.environ)
    directives = dict(settings.CONTENT_SECURITY_POLICY["DIRECTIVES"])
    directives["img-src"] = [*directives["img-src"], *origins]
    directives["media-src"] = [*directives["media-src"], *origins]
    settings.CONTENT_SECURITY_POLICY = {**settings.CONTENT_SECURITY_POLICY, "DIRECTIVES": directives}
    return types.SimpleNamespace(bucket=bucket, endpoint=s3_endpoint, client=client, origins=origins)
