"""Wall time of building the paper's two studies on 1 vs 2 Celery worker processes.

Run: ``.venv/bin/python bench/bench_paper_build.py [--workers 1,2] [--frames 30000]``
(about 25 min on the shared 2-core machine at the paper's 30,000 frames).

For each worker count, from the same starting point: a fresh PostgreSQL database
(``kinopsis_fanout_bench`` on the shared server, dropped and created again), a fresh media
folder (outputs are keyed by their inputs, so a folder kept from the previous run would make
every render instant), the demo actor's motion database imported (3 repetitions, as
``seed_demo`` writes it), then N real ``celery -A webapp worker -c 1`` processes on Redis
database 4 and ``manage.py build_paper_studies`` timed until its progress bars say both
studies' generation is finished (110 clip renders and 5 re-sampling runs). The numba kernels
are compiled once before the first run (``python -m synthesis compile-kernels``), so every
worker starts warm. The first worker count is the baseline the others are compared with.
Prints wall times, each study's time from the first work queued to its last item finished,
the speed-up, and the load average. Exits 0.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable
DB_NAME = "kinopsis_fanout_bench"
PG = "postgres://postgres@127.0.0.1:5432"
BROKER = "redis://127.0.0.1:6379/4"
DATABASE = "bench demo actor"

STUDY_TIMES = """
import json
from django.db.models import Max, Min
from studies.models import ResampleRun, StimulusJob, Study
out = {}
for study in Study.objects.order_by("slug"):
    jobs = StimulusJob.objects.filter(clip__group__study=study)
    runs = ResampleRun.objects.filter(clips__group__study=study).distinct()
    starts = [rows.aggregate(t=Min("queued_at"))["t"] for rows in (runs, jobs)]
    ends = [rows.aggregate(t=Max("finished_at"))["t"] for rows in (runs, jobs)]
    first, last = min(t for t in starts if t), max(t for t in ends if t)
    out[study.slug] = {
        "seconds": (last - first).total_seconds(),
        "done": jobs.filter(status="done").count(),
        "jobs": jobs.count(),
        "runs_done": runs.filter(status="done").count(),
        "runs": runs.count(),
    }
print(json.dumps(out))
"""


def _env(media: Path) -> dict:
    return {
        **os.environ,
        "DJANGO_SETTINGS_MODULE": "webapp.settings.local",
        "DATABASE_URL": f"{PG}/{DB_NAME}",
        "CELERY_BROKER_URL": BROKER,
        "KINOPSIS_VAR_DIR": str(media.parent),
        "KINOPSIS_MEDIA_ROOT": str(media),
        "PYTHONPATH": str(ROOT),
    }


def _run(args: list[str], env: dict, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=ROOT, env=env, check=True, **kwargs)


def _fresh_database() -> None:
    import psycopg

    with psycopg.connect(f"{PG}/postgres", autocommit=True) as conn:
        conn.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = %s", (DB_NAME,))
        conn.execute(f'DROP DATABASE IF EXISTS "{DB_NAME}"')
        conn.execute(f'CREATE DATABASE "{DB_NAME}"')


def _start_workers(n: int, env: dict, logs: Path) -> list[subprocess.Popen]:
    procs = []
    for i in range(n):
        log = open(logs / f"worker{i}.log", "w")  # noqa: SIM115 (closed with the process)
        procs.append(
            subprocess.Popen(
                [PYTHON, "-m", "celery", "-A", "webapp", "worker", "-Q", "default,synthesis", "-c", "1"]
                + ["--without-gossip", "--without-mingle", "-l", "INFO", "-n", f"bench{i}-{os.getpid()}@%h"],
                cwd=ROOT,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if all("ready" in (logs / f"worker{i}.log").read_text() for i in range(n)):
            return procs
        time.sleep(0.5)
    raise RuntimeError(f"workers not ready after 120 s (logs in {logs})")


def _stop(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
    for proc in procs:
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def one_run(n_workers: int, *, frames: int, source: Path, work: Path, timeout: float) -> dict:
    """Build both studies from scratch on ``n_workers`` worker processes; return the figures."""
    media = work / f"w{n_workers}" / "media"
    shutil.rmtree(media.parent, ignore_errors=True)
    media.mkdir(parents=True)
    env = _env(media)
    _fresh_database()
    _run([PYTHON, "manage.py", "migrate", "--noinput", "-v", "0"], env)
    _run(
        [PYTHON, "manage.py", "shell", "-c"]
        + [
            "from pathlib import Path; from studies.services.motion_db import motion_database_import_folder; "
            f"motion_database_import_folder(name={DATABASE!r}, folder=Path({str(source)!r}), "
            "labels='metadata.csv')"
        ],
        env,
    )
    _run([PYTHON, "-m", "celery", "-A", "webapp", "purge", "-f", "-Q", "default,synthesis"], env)
    procs = _start_workers(n_workers, env, media.parent)
    load_before = os.getloadavg()
    try:
        start = time.monotonic()
        with open(media.parent / "build.log", "w") as log:
            _run(
                [PYTHON, "manage.py", "build_paper_studies", DATABASE, "--frames", str(frames)],
                env,
                stdout=log,
                stderr=subprocess.STDOUT,
                timeout=timeout,
            )
        wall = time.monotonic() - start
    finally:
        _stop(procs)
    load_after = os.getloadavg()
    shell = _run([PYTHON, "manage.py", "shell", "-c", STUDY_TIMES], env, capture_output=True, text=True)
    studies = json.loads(shell.stdout.strip().splitlines()[-1])  # after the shell's own notes
    return {"workers": n_workers, "wall_s": wall, "studies": studies, "load": (load_before, load_after)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", default="1,2", help="worker process counts, the first is the baseline")
    parser.add_argument("--frames", type=int, default=30_000, help="study 2's re-sampled sequence length")
    parser.add_argument("--timeout", type=float, default=3600, help="seconds allowed per build")
    args = parser.parse_args()
    counts = [int(x) for x in args.workers.split(",")]
    work = Path(tempfile.mkdtemp(prefix="kinopsis-bench-paper-"))
    source = work / "demo-db"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t = time.monotonic()
    _run([PYTHON, "-m", "synthesis", "compile-kernels"], env, stdout=subprocess.DEVNULL)
    _run(
        [
            PYTHON,
            "-m",
            "synthesis",
            "demo-db",
            str(source),
            "--repetitions",
            "3",
            "--actors",
            "demo",
            "demo-b",
        ],
        env,
        stdout=subprocess.DEVNULL,
    )
    print(f"kernels compiled and demo database written in {time.monotonic() - t:.0f} s ({work})", flush=True)
    results = []
    for n in counts:
        result = one_run(n, frames=args.frames, source=source, work=work, timeout=args.timeout)
        results.append(result)
        s = result["studies"]
        print(
            f"{n} worker process(es): both studies {result['wall_s']:.0f} s wall; "
            + "; ".join(
                f"{slug} {v['seconds']:.0f} s ({v['done']}/{v['jobs']} clips, "
                f"{v['runs_done']}/{v['runs']} runs)"
                for slug, v in s.items()
            )
            + f"; load {result['load'][0][0]:.1f} -> {result['load'][1][0]:.1f}",
            flush=True,
        )
    base = results[0]["wall_s"]
    print("\n| worker processes | both studies, wall | speed-up | load average (1 min) at start / end |")
    print("|---:|---:|---:|---|")
    for r in results:
        print(
            f"| {r['workers']} | {r['wall_s'] / 60:.1f} min ({r['wall_s']:.0f} s) | "
            f"{base / r['wall_s']:.2f}x | {r['load'][0][0]:.1f} / {r['load'][1][0]:.1f} |"
        )
    print(f"\ntarget: both studies <= 300 s with 2 worker processes; frames {args.frames}; work in {work}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
