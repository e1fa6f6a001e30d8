"""Streamed CSV export of 1,000,000 responses: time and peak memory, against building it in memory.

Run: ``.venv/bin/python bench/bench_export.py [--rows 1000000]`` (a few minutes at 1 M rows).

It starts its own PostgreSQL cluster, seeds one live study through the ORM (one group of 10
real clips, one participant with one answered trial: the template), then clones it with SQL
``generate_series`` into ``--rows`` responses (50 per participant). Each measurement runs in
a fresh Python process (so its peak RSS is its own) on the same database:

- ``admin``: the admin's download view (``/admin/studies/study/<pk>/export/``, Django's test
  client, a logged-in superuser), its streamed body consumed chunk by chunk;
- ``command``: ``manage.py export_responses <slug> OUT.csv`` (in-process ``call_command``);
- ``baseline``: the whole CSV built in memory (a list of every row, ``csv.DictWriter`` into a
  ``StringIO``), as an export without streaming would.

Printed: wall and CPU seconds, resident memory before the export and the process's peak RSS
(``getrusage``; tracemalloc's tracing would slow the row loop several-fold),
and the CSV's size. Exits 0.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.support.processes import PrivatePostgres, migrate, server_env  # noqa: E402

SLUG = "export"
PER_PARTICIPANT = 50


def seed(rows: int) -> None:
    """The template through the ORM, then ``rows`` responses cloned from it in SQL."""
    import django

    django.setup()
    from django.db import connection
    from django.utils import timezone

    from studies.models import Participant, Response, Study, Trial
    from studies.services.participants import PlatformIds, participant_enrol

    study = Study.objects.get(slug=SLUG)
    participant, _ = participant_enrol(
        study=study, platform_ids=PlatformIds(worker_id="TEMPLATE"), consent=True, age=33, gender="female"
    )
    trial = Trial.objects.filter(participant=participant).order_by("position").first()
    Response.objects.create(
        trial=trial,
        participant=participant,
        clip=trial.clip,
        repetition=trial.repetition,
        position=trial.position,
        chosen_emotion="joy",
        valence=5,
        arousal=4,
        response_ms=2100,
        watched_to_end=True,
        too_fast=False,
        served_at=timezone.now(),
        browser="chrome",
    )
    n_people = max(1, rows // PER_PARTICIPANT)
    p_cols = [
        f.column
        for f in Participant._meta.concrete_fields
        if f.column not in ("id", "token", "pseudonym", "worker_id", "assignment_id")
    ]
    r_cols = [
        f.column
        for f in Response._meta.concrete_fields
        if f.column not in ("id", "trial_id", "participant_id", "position", "clip_id", "repetition")
    ]
    with connection.cursor() as cur:
        cur.execute(
            f"INSERT INTO studies_participant ({', '.join(p_cols)}, token, pseudonym, worker_id, "
            f"assignment_id) SELECT {', '.join(p_cols)}, 'bench' || g, 'ps' || g, 'W' || g, 'A' || g "
            "FROM studies_participant t, generate_series(1, %s) g WHERE t.id = %s",
            [n_people, participant.pk],
        )
        cur.execute(
            "INSERT INTO studies_trial (participant_id, clip_id, position, repetition, served_at) "
            "SELECT p.id, c.ids[1 + (pos - 1) %% array_length(c.ids, 1)], pos, 1 + (pos - 1) / 10, now() "
            "FROM studies_participant p, generate_series(1, %s) pos, "
            "(SELECT array_agg(id ORDER BY id) AS ids FROM studies_clip WHERE group_id = %s) c "
            "WHERE p.study_id = %s AND p.id <> %s",
            [PER_PARTICIPANT, participant.group_id, study.pk, participant.pk],
        )
        cur.execute(
            f"INSERT INTO studies_response ({', '.join(r_cols)}, trial_id, participant_id, position, "
            f"clip_id, repetition) SELECT {', '.join('r.' + c for c in r_cols)}, t.id, t.participant_id, "
            "t.position, t.clip_id, t.repetition FROM studies_trial t, studies_response r "
            "WHERE r.participant_id = %s AND t.participant_id <> %s "
            "ORDER BY t.id LIMIT %s",
            [participant.pk, participant.pk, rows - 1],
        )
        cur.execute("ANALYZE")
    print(json.dumps({"responses": Response.objects.filter(participant__study=study).count()}))


def measure(kind: str, out: Path) -> None:
    """One export in this process; print its figures as JSON."""
    import django

    django.setup()
    from django.contrib.auth import get_user_model
    from django.core.management import call_command
    from django.test import Client

    from studies.models import Study
    from studies.selectors import EXPORT_COLUMNS, response_rows, safe_row

    study = Study.objects.get(slug=SLUG)
    client = None
    if kind == "admin":
        admin, _ = get_user_model().objects.get_or_create(
            username="bench", defaults={"is_staff": True, "is_superuser": True}
        )
        client = Client(SERVER_NAME="127.0.0.1", HTTP_HOST="127.0.0.1")
        client.force_login(admin)
    rss_before = _rss_mb()
    wall, cpu = time.perf_counter(), time.process_time()
    size = 0
    if kind == "admin":
        response = client.get(f"/admin/studies/study/{study.pk}/export/")
        assert response.status_code == 200 and response.streaming, response.status_code
        for chunk in response.streaming_content:
            size += len(chunk)
    elif kind == "command":
        call_command("export_responses", SLUG, str(out), stderr=open(os.devnull, "w"))  # noqa: SIM115
        size = out.stat().st_size
    else:  # the baseline: every row in a list, the whole text in one buffer
        import csv
        import io

        rows = [safe_row(row) for row in response_rows(study=study)]
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=EXPORT_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
        size = len(buffer.getvalue().encode())
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    figures = {"wall": wall, "cpu": cpu, "before_mb": rss_before, "rss_mb": peak, "mb": size / 2**20}
    print(json.dumps(figures))


def _rss_mb() -> float:
    """This process's resident memory now (MB), from /proc (Linux)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _child(env: dict, *args: str) -> dict:
    done = subprocess.run(
        [sys.executable, __file__, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800
    )
    if done.returncode != 0:
        raise SystemExit(f"{args[0]} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=int, default=1_000_000, help="responses to seed and export")
    p.add_argument("--seed-only", dest="child", action="store_const", const="seed", help=argparse.SUPPRESS)
    p.add_argument("--measure", choices=("admin", "command", "baseline"), help=argparse.SUPPRESS)
    p.add_argument("--out", default="", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child == "seed":
        seed(args.rows)
        return 0
    if args.measure:
        measure(args.measure, Path(args.out))
        return 0
    if args.rows < 1:
        p.error("--rows must be positive")
    # A timeout's SIGTERM unwinds through the finally block: the cluster stops.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))

    work = Path(tempfile.mkdtemp(prefix="kinopsis-export-"))
    pg = PrivatePostgres(options="-c shared_buffers=128MB")
    pg.init()
    try:
        env = server_env(database=pg.url(), broker="", media_root=work / "media", KINOPSIS_LOG_LEVEL="ERROR")
        env.pop("CELERY_BROKER_URL")
        migrate(env)
        subprocess.run(
            [sys.executable, "-m", "tests.support.seed_study", SLUG, "--groups", "1", "--clips", "10"]
            + ["--target", "10000000", "--repetitions", "5"],
            cwd=ROOT,
            env=env,
            check=True,
            capture_output=True,
            timeout=180,
        )
        started = time.perf_counter()
        seeded = _child(env, "--seed-only", "--rows", str(args.rows))["responses"]
        print(f"seeded {seeded:,} responses in {time.perf_counter() - started:.0f} s (SQL generate_series)")
        load = os.getloadavg()
        print(f"load average: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs")
        print(f"{'export':<34}{'wall s':>8}{'CPU s':>8}{'RSS before':>11}{'peak RSS MB':>13}{'CSV MB':>8}")
        for kind, title in (
            ("admin", "admin download (streamed)"),
            ("command", "manage.py export_responses"),
            ("baseline", "baseline: whole CSV in memory"),
        ):
            r = _child(env, "--measure", kind, "--out", str(work / f"{kind}.csv"))
            print(
                f"{title:<34}{r['wall']:>8.1f}{r['cpu']:>8.1f}{r['before_mb']:>11.0f}{r['rss_mb']:>13.0f}"
                f"{r['mb']:>8.0f}"
            )
        load = os.getloadavg()
        print(f"load average after: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    finally:
        pg.remove()
    return 0


if __name__ == "__main__":
    sys.exit(main())
