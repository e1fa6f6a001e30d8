"""Real processes for the end-to-end, fault and load runs: gunicorn, a Celery worker, and
private Redis / PostgreSQL instances that a test may stop and restart.

The shared services on 5432 / 6379 are never stopped: a test that restarts a service starts
its own on a free port. The worker's environment follows ``tests/studies/test_worker.py``
(same settings module, database and media folder as the test process).
"""

from __future__ import annotations

import glob
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from kombu import pools as kombu_pools

__all__ = [
    "ROOT",
    "Proc",
    "free_port",
    "wait_for",
    "database_url",
    "server_env",
    "start_gunicorn",
    "start_worker",
    "PrivateRedis",
    "PrivatePostgres",
    "migrate",
    "celery_producer",
]

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Proc:
    """A child process in its own session, with its output in a log file."""

    def __init__(self, args: list[str], *, env: dict, log_path: Path, cwd: Path = ROOT) -> None:
        self.log_path = log_path
        self._log = open(log_path, "ab")  # noqa: SIM115 (closed in stop())
        self.popen = subprocess.Popen(
            args, cwd=cwd, env=env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self, tail: int = 4000) -> str:
        return self.log_path.read_text(errors="replace")[-tail:]

    def stop(self, timeout: float = 20.0) -> None:
        if self.alive():
            os.killpg(self.pid, signal.SIGTERM)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.pid, signal.SIGKILL)
                self.popen.wait(5)
        self._log.close()


def wait_for(
    predicate: Callable[[], bool],
    *,
    timeout: float,
    what: str,
    procs: tuple[Proc, ...] = (),
    interval: float = 0.25,
) -> None:
    """Poll ``predicate`` until true; fail early (with logs) if one of ``procs`` died."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        for proc in procs:
            if not proc.alive():
                raise AssertionError(f"{proc.popen.args[:3]} died while waiting for {what}\n{proc.log()}")
        time.sleep(interval)
    logs = "\n".join(p.log() for p in procs)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}\n{logs}")


def database_url(settings_dict: dict) -> str:
    """The ``DATABASE_URL`` of a PostgreSQL connection's settings (e.g. the test database)."""
    return (
        f"postgres://{settings_dict['USER'] or 'postgres'}@{settings_dict['HOST'] or '127.0.0.1'}:"
        f"{settings_dict['PORT'] or 5432}/{settings_dict['NAME']}"
    )


def server_env(
    *,
    database: str,
    broker: str,
    media_root: Path | str,
    settings: str = "webapp.settings.local",
    **extra: str,
) -> dict:
    """Environment of a server or worker process on the given database, broker and media folder."""
    env = {
        **os.environ,
        "DJANGO_SETTINGS_MODULE": settings,
        "DATABASE_URL": database,
        "CELERY_BROKER_URL": broker,
        "KINOPSIS_MEDIA_ROOT": str(media_root),
        "KINOPSIS_TEST_MEDIA_ROOT": str(media_root),
        "PYTHONPATH": str(ROOT),
        **extra,
    }
    env.pop("CELERY_TASK_ALWAYS_EAGER", None)
    return env


def _http_ok(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=2) as resp:
            return resp.status == 200
    except OSError:
        return False


def start_gunicorn(
    env: dict,
    *,
    log_dir: Path,
    workers: int = 2,
    threads: int = 1,
    timeout: int = 30,
    port: int | None = None,
    asgi: bool = False,
) -> tuple[Proc, str]:
    """Start gunicorn on 127.0.0.1 (a free port); return the process and its base URL.

    ``asgi=True`` runs the production command's worker class (uvicorn workers on the ASGI
    application, as the Dockerfile and compose file do); otherwise sync/threaded WSGI workers.
    """
    port = port or free_port()
    app = (
        ["webapp.asgi:application", "-k", "uvicorn_worker.UvicornWorker"]
        if asgi
        else ["webapp.wsgi:application", "--threads", str(threads)]
    )
    args = [
        sys.executable,
        "-m",
        "gunicorn",
        *app,
        "-b",
        f"127.0.0.1:{port}",
        "-w",
        str(workers),
        "--timeout",
        str(timeout),
        "--graceful-timeout",
        "5",
        "--backlog",
        "2048",
    ]
    proc = Proc(args, env=env, log_path=log_dir / f"gunicorn-{port}.log")
    base = f"http://127.0.0.1:{port}"
    wait_for(lambda: _http_ok(base + "/api/openapi.json"), timeout=60, what="gunicorn", procs=(proc,))
    return proc, base


def gunicorn_workers(proc: Proc) -> list[int]:
    """The pids of gunicorn's worker processes (children of the master)."""
    out = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def start_worker(
    env: dict, *, log_dir: Path, concurrency: int = 2, name: str = "e2e", beat: bool = True
) -> Proc:
    """Start ``celery worker`` on both queues and wait until it is ready.

    ``beat`` embeds the periodic scheduler (``-B``), as a one-machine deployment may: the
    re-send of work the broker missed runs every period. Several such workers still run it
    once per period (each tick takes the period's lease in the database).
    """
    args = [
        sys.executable,
        "-m",
        "celery",
        "-A",
        "webapp",
        "worker",
        "-Q",
        "default,synthesis",
        "-c",
        str(concurrency),
        "--pool",
        "prefork",
        "-l",
        "INFO",
        "--without-gossip",
        "--without-mingle",
        "-n",
        f"{name}-{os.getpid()}@%h",
        *(["-B", "-s", str(log_dir / f"beat-{name}-schedule")] if beat else []),
    ]
    proc = Proc(args, env=env, log_path=log_dir / f"worker-{name}.log")
    wait_for(
        lambda: "ready" in proc.log_path.read_text(errors="replace"),
        timeout=60,
        what="the Celery worker",
        procs=(proc,),
    )
    return proc


class PrivateRedis:
    """A Redis of our own (no persistence) on a free port, which a test may stop and restart."""

    def __init__(self, log_dir: Path, port: int | None = None, *, persist: bool = False) -> None:
        self.port, self.log_dir, self.proc, self.persist = port or free_port(), log_dir, None, persist

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        # With ``persist`` the queue survives a restart (append-only file), as a production
        # Redis configured for Celery should.
        self.proc = Proc(
            [
                "redis-server",
                "--port",
                str(self.port),
                "--bind",
                "127.0.0.1",
                "--save",
                "",
                "--dir",
                str(self.log_dir),
                "--appendonly",
                "yes" if self.persist else "no",
                "--appendfsync",
                "always",
                "--daemonize",
                "no",
            ],
            env=dict(os.environ),
            log_path=self.log_dir / f"redis-{self.port}.log",
        )
        wait_for(self.ping, timeout=20, what="the private Redis", procs=(self.proc,))

    def ping(self) -> bool:
        try:
            with socket.create_connection(("127.0.0.1", self.port), timeout=1) as s:
                s.sendall(b"PING\r\n")
                return s.recv(16).startswith(b"+PONG")
        except OSError:
            return False

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.stop()
            self.proc = None


class PrivatePostgres:
    """A PostgreSQL cluster of our own in a temporary folder (trust auth, user postgres)."""

    def __init__(self, port: int | None = None, *, options: str = "") -> None:
        bins = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
        if not bins:
            raise FileNotFoundError("no PostgreSQL server binaries under /usr/lib/postgresql")
        self.bin = Path(bins[-1]).parent
        self.port, self.options = port or free_port(), options
        # PostgreSQL refuses to run as root: then the cluster belongs to the postgres user, in
        # a folder of its own (pytest's tmp_path is private to root).
        self.folder = Path(tempfile.mkdtemp(prefix="kinopsis-pg-"))
        self._as = []
        if os.geteuid() == 0:
            shutil.chown(self.folder, "postgres", "postgres")
            self._as = ["runuser", "-u", "postgres", "--"]
        self.data = self.folder / "data"

    def url(self, name: str = "kinopsis") -> str:
        return f"postgres://postgres@127.0.0.1:{self.port}/{name}"

    def _ctl(self, *args: str) -> None:
        opts = f"-p {self.port} -k {self.folder} -c listen_addresses=127.0.0.1 {self.options}"
        subprocess.run(
            [
                *self._as,
                str(self.bin / "pg_ctl"),
                "-D",
                str(self.data),
                "-o",
                opts,
                "-w",
                "-l",
                str(self.folder / "postgres.log"),
                *args,
            ],
            check=True,
            capture_output=True,
            timeout=120,
        )

    def init(self, database: str = "kinopsis") -> None:
        subprocess.run(
            [
                *self._as,
                str(self.bin / "initdb"),
                "-D",
                str(self.data),
                "-U",
                "postgres",
                "--auth=trust",
                "-E",
                "UTF8",
            ],
            check=True,
            capture_output=True,
            timeout=120,
        )
        self._ctl("start")
        subprocess.run(
            [str(self.bin / "createdb"), "-h", "127.0.0.1", "-p", str(self.port), "-U", "postgres", database],
            check=True,
            capture_output=True,
            timeout=60,
        )

    def start(self) -> None:
        self._ctl("start")

    def postmaster_pid(self) -> int:
        """The server's main process (the parent of every backend)."""
        return int((self.data / "postmaster.pid").read_text().split()[0])

    def stop(self) -> None:
        if (self.data / "postmaster.pid").exists():
            self._ctl("stop", "-m", "fast")

    def remove(self) -> None:
        """Stop the cluster and delete its folder."""
        self.stop()
        shutil.rmtree(self.folder, ignore_errors=True)

    def restart(self) -> None:
        self._ctl("restart", "-m", "fast")


def migrate(env: dict) -> None:
    """Apply the migrations to the database of ``env``."""
    subprocess.run(
        [sys.executable, "manage.py", "migrate", "--noinput", "-v", "0"],
        cwd=ROOT,
        env=env,
        check=True,
        capture_output=True,
        timeout=300,
    )


@contextmanager
def celery_producer(url: str) -> Iterator[None]:
    """Make this process publish tasks (not run them eagerly) to the broker at ``url``.

    Celery's ``conf.broker_url`` reads the ``CELERY_BROKER_URL`` environment variable before
    any setting, and the producer pool keeps the URL it was created with; so both are reset.
    """
    from webapp.celery import app

    def reset_pool() -> None:
        # Celery takes its pools from kombu's process-wide registry, keyed by the broker
        # URL: closing one pool in place would leave it registered, and the next publish to
        # that URL would get it back ("Acquire on closed pool"). Reset the registry instead.
        kombu_pools.reset()
        app._pool = None
        app.amqp._producer_pool = None

    saved_env, saved_eager = os.environ.get("CELERY_BROKER_URL"), app.conf.task_always_eager
    os.environ["CELERY_BROKER_URL"] = url
    app.conf.task_always_eager = False
    reset_pool()
    try:
        yield
    finally:
        reset_pool()
        if saved_env is None:
            os.environ.pop("CELERY_BROKER_URL", None)
        else:
            os.environ["CELERY_BROKER_URL"] = saved_env
        app.conf.task_always_eager = saved_eager
