"""Arrival-burst benchmark: a HIT batch grabbed at once, against the production server command.

Run: ``.venv/bin/python bench/bench_burst.py [--arrivals 200] [--window 6] [--workers 4]``
(about 2-3 min: two runs of about a minute each, plus setup).

It starts its own PostgreSQL cluster (never the shared one), seeds two live studies (2 groups
x 4 clips, 2 repetitions: 8 trials per participant) and, for each server configuration in
turn, starts gunicorn and lets ``--arrivals`` participants arrive within ``--window`` seconds
(uniformly at random, each from an address of its own behind one trusted proxy, so the
per-address limits of the production settings apply). Each participant enrols, then per
trial: ``next``, downloads the clip (GET with ``Range: bytes=0-``, the whole body read), thinks
2-6 s, submits; to completion. The configurations:

1. the production command (the Dockerfile's CMD): gunicorn with uvicorn ASGI workers,
   production settings (PostgreSQL through Django's psycopg pool);
2. baseline: gunicorn with 4 sync WSGI workers on the same settings.

Printed per run: client-side p50/p95/p99 per endpoint (enrolment, next, submit, clip),
server-side latency buckets from the app's own Prometheus histogram (``/metrics``), errors,
CPU seconds of server, PostgreSQL and client, and a database check: every acknowledged answer
stored exactly once, no trial answered twice, groups balanced (and their occupancy counters
equal to their participants). Then SQL statements per request. Exits 0.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_api_load import ANSWER, CpuMeter, Recorder, queries_per_request  # noqa: E402

from tests.support.processes import PrivatePostgres, migrate, server_env, start_gunicorn  # noqa: E402

HOST = "127.0.0.1"
ENDPOINTS = ("enrol", "next", "clip", "submit")
ROUTES = {"api-enrol": "enrol", "api-next": "next", "media": "clip", "api-submit": "submit"}
TARGETS_MS = {"enrol": 250.0, "next": 100.0, "submit": 100.0}  # p99, this 2-core machine
METRICS_TOKEN = "bench-burst"


async def fetch(
    port: int, method: str, path: str, *, body: dict | None = None, headers: dict | None = None
) -> tuple[int, dict[str, str], bytes]:
    """One HTTP/1.1 request on its own connection; return status, headers and the whole body."""
    data = json.dumps(body).encode() if body is not None else b""
    extra = "".join(f"{k}: {v}\r\n" for k, v in (headers or {}).items())
    head = (
        f"{method} {path} HTTP/1.1\r\nHost: {HOST}:{port}\r\nConnection: close\r\n{extra}"
        f"Content-Type: application/json\r\nContent-Length: {len(data)}\r\n\r\n"
    ).encode()
    reader, writer = await asyncio.wait_for(asyncio.open_connection(HOST, port), 30)
    try:
        writer.write(head + data)
        raw = await asyncio.wait_for(reader.read(-1), 30)
    finally:
        writer.close()
    header, _, payload = raw.partition(b"\r\n\r\n")
    lines = header.decode("latin-1").split("\r\n")
    status = int(lines[0].split(" ", 2)[1])
    fields = {k.strip().lower(): v.strip() for k, _, v in (line.partition(":") for line in lines[1:])}
    if fields.get("transfer-encoding", "").lower() == "chunked":
        chunks, rest = [], payload
        while rest:
            size_line, _, rest = rest.partition(b"\r\n")
            size = int(size_line.split(b";")[0], 16)
            if size == 0:
                break
            chunks.append(rest[:size])
            rest = rest[size + 2 :]
        payload = b"".join(chunks)
    return status, fields, payload


async def timed(rec: Recorder, port: int, endpoint: str, method: str, path: str, **kw):
    start = time.perf_counter()
    try:
        status, fields, payload = await fetch(port, method, path, **kw)
    except (TimeoutError, OSError, ValueError, IndexError) as exc:
        rec.add(endpoint, time.perf_counter() - start, False, f"{type(exc).__name__}: {exc}")
        return 0, {}, b""
    ok = 200 <= status < 300
    if endpoint == "clip":
        ok = status == 206 and len(payload) == int(fields.get("content-length", -1))
    rec.add(endpoint, time.perf_counter() - start, ok, f"HTTP {status} {payload[:160]!r}")
    return status, fields, payload


async def participant(rec: Recorder, port: int, slug: str, i: int, at: float, rng: np.random.Generator):
    """Arrive at ``at`` (monotonic), enrol, answer every trial; record what was acknowledged."""
    await asyncio.sleep(max(0.0, at - time.monotonic()))
    # Each participant behind its own address: the proxy (KINOPSIS_PROXY_HOPS=1) appends it.
    me = {"X-Forwarded-For": f"10.{i // 250 % 250}.{i % 250}.7"}
    person = {"workerId": f"B{i:05d}", "assignmentId": f"A{i:05d}", "hitId": "HBURST"}
    status, _, raw = await timed(
        rec,
        port,
        "enrol",
        "POST",
        f"/api/studies/{slug}/participants",
        body={**person, "consent": True, "age": 30, "gender": "female"},
        headers=me,
    )
    if status not in (200, 201):
        return
    token = json.loads(raw)["token"]
    while True:
        status, _, raw = await timed(rec, port, "next", "GET", f"/api/participants/{token}/next", headers=me)
        if status != 200:
            return
        body = json.loads(raw)
        if body.get("done"):
            rec.completed += 1
            return
        trial = body["trial"]
        await timed(rec, port, "clip", "GET", trial["clip_url"], headers={**me, "Range": "bytes=0-"})
        await asyncio.sleep(float(rng.uniform(2.0, 6.0)))
        status, _, raw = await timed(
            rec,
            port,
            "submit",
            "POST",
            f"/api/participants/{token}/trials/{trial['id']}",
            body=ANSWER,
            headers=me,
        )
        if status == 201:
            rec.created_ids.append(json.loads(raw)["id"])
        elif status != 200:
            return


async def burst(rec: Recorder, port: int, slug: str, *, arrivals: int, window: float, seed: int) -> float:
    rng = np.random.default_rng(seed)
    start = time.monotonic()
    offsets = np.sort(rng.uniform(0.0, window, arrivals))
    await asyncio.gather(
        *(
            participant(rec, port, slug, i, start + float(t), np.random.default_rng(rng.integers(2**32)))
            for i, t in enumerate(offsets)
        )
    )
    return time.monotonic() - start


async def warm_up(port: int, slug: str, *, n: int) -> None:
    """A few participants through every endpoint first: a server in production has been
    running, so each worker's first-request costs (lazy imports, the pool) are paid here."""
    rec = Recorder()
    rec.completed = 0

    async def one(i: int) -> None:
        me = {"X-Forwarded-For": f"10.250.{i}.1"}
        status, _, raw = await timed(
            rec,
            port,
            "enrol",
            "POST",
            f"/api/studies/{slug}/participants",
            body={"workerId": f"WARM{i}", "consent": True, "age": 30, "gender": "male"},
            headers=me,
        )
        if status in (200, 201):
            token = json.loads(raw)["token"]
            _, _, raw = await timed(rec, port, "next", "GET", f"/api/participants/{token}/next", headers=me)
            clip = json.loads(raw)["trial"]["clip_url"]
            await timed(rec, port, "clip", "GET", clip, headers={**me, "Range": "bytes=0-"})

    await asyncio.gather(*(one(i) for i in range(n)))


async def scrape(port: int) -> str:
    _, _, payload = await fetch(port, "GET", "/metrics", headers={"Authorization": f"Bearer {METRICS_TOKEN}"})
    return payload.decode()


def server_buckets(text: str) -> dict[str, tuple[int, float, float, float]]:
    """Per endpoint: (n, p50, p95, p99 upper bucket bounds in ms) from the app's histogram."""
    buckets: dict[str, list[tuple[float, float]]] = defaultdict(list)
    pattern = re.compile(
        r'kinopsis_http_request_duration_seconds_bucket\{le="([^"]+)",route="([^"]+)"\} (\S+)'
    )
    for le, route, count in pattern.findall(text):
        if route in ROUTES:
            buckets[ROUTES[route]].append((float("inf") if le == "+Inf" else float(le), float(count)))
    out = {}
    for endpoint, rows in buckets.items():
        rows.sort()
        total = rows[-1][1]

        def bound(q: float, rows=rows, total=total) -> float:
            return next(le for le, n in rows if n >= q * total) * 1000

        out[endpoint] = (int(total), bound(0.50), bound(0.95), bound(0.99))
    return out


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) * 1000 if values else float("nan")


def print_run(title: str, rec: Recorder, wall: float, server: dict, arrivals: int) -> None:
    print(f"\n== {title}: {arrivals} arrivals, {rec.completed} completed, {wall:.0f} s")
    print(
        f"{'endpoint':<10}{'n':>6}{'p50 ms':>9}{'p95 ms':>9}{'p99 ms':>9}{'errors':>8}   server (buckets, ms)"
    )
    for endpoint in ENDPOINTS:
        lat = rec.lat.get(("run", endpoint), [])
        n, s50, s95, s99 = server.get(endpoint, (0, float("nan"), float("nan"), float("nan")))
        target = TARGETS_MS.get(endpoint)
        mark = "" if target is None else (" ok" if _pct(lat, 99) < target else f" > {target:.0f} target")
        print(
            f"{endpoint:<10}{len(lat):>6}{_pct(lat, 50):>9.1f}{_pct(lat, 95):>9.1f}{_pct(lat, 99):>9.1f}"
            f"{rec.err[('run', endpoint)]:>8}   n {n}, p50 <= {s50:g}, p95 <= {s95:g}, p99 <= {s99:g}{mark}"
        )
    errors = sum(rec.err.values())
    print(f"errors: {errors}")
    for sample in rec.err_samples:
        print("  error:", sample)


def check_database(pg: PrivatePostgres, slug: str, created_ids: list[int]) -> None:
    import psycopg

    with psycopg.connect(pg.url(), autocommit=True) as conn:
        study = conn.execute("SELECT id FROM studies_study WHERE slug = %s", (slug,)).fetchone()[0]
        stored, trials = conn.execute(
            "SELECT count(*), count(DISTINCT r.trial_id) FROM studies_response r "
            "JOIN studies_participant p ON p.id = r.participant_id WHERE p.study_id = %s",
            (study,),
        ).fetchone()
        found = conn.execute(
            "SELECT count(*) FROM studies_response WHERE id = ANY(%s)", (created_ids,)
        ).fetchone()[0]
        groups = conn.execute(
            "SELECT g.name, g.occupied, count(p.id) FILTER (WHERE p.status IN ('active', 'completed')), "
            "count(p.id) FILTER (WHERE p.status = 'completed') FROM studies_group g "
            "LEFT JOIN studies_participant p ON p.group_id = g.id WHERE g.study_id = %s "
            "GROUP BY g.id ORDER BY g.id",
            (study,),
        ).fetchall()
    acked = len(set(created_ids))
    sizes = [held for _, _, held, _ in groups]
    print(
        f"database: {stored} answers stored, {acked} acknowledged (201); acknowledged but missing: "
        f"{acked - found}; stored but not acknowledged: {stored - found}; trials answered twice: "
        f"{stored - trials}; acknowledged twice: {len(created_ids) - acked}"
    )
    print(
        "groups (slots held / counter / completed): "
        + ", ".join(f"{name} {held}/{counter}/{done}" for name, counter, held, done in groups)
        + f"; balanced: {max(sizes) - min(sizes) <= 1}"
        + f"; counters exact: {all(counter == held for _, counter, held, _ in groups)}"
    )


def run_once(args, pg, env, work, *, title: str, slug: str, asgi: bool, workers: int, seed: int):
    run_env = {**env, "PROMETHEUS_MULTIPROC_DIR": str(Path(tempfile.mkdtemp(dir=work)))}
    web, base = start_gunicorn(run_env, log_dir=work, workers=workers, timeout=60, asgi=asgi)
    port = int(base.rsplit(":", 1)[1])
    try:
        asyncio.run(warm_up(port, "warmup", n=4 * workers))
        rec = Recorder()
        rec.completed = 0
        rec.phase = "run"
        cpu = CpuMeter(web.pid, pg.postmaster_pid())
        wall = cpu.measure(
            title,
            lambda: asyncio.run(
                burst(rec, port, slug, arrivals=args.arrivals, window=args.window, seed=seed)
            ),
        )
        # The histogram counts the warm-up too (a few requests among thousands).
        server = server_buckets(asyncio.run(scrape(port)))
    finally:
        web.stop()
    print_run(title, rec, wall, server, args.arrivals)
    cpu.print()
    check_database(pg, slug, rec.created_ids)
    return rec


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arrivals", type=int, default=200, help="participants arriving in the window")
    p.add_argument("--window", type=float, default=6.0, help="seconds over which they arrive")
    p.add_argument("--workers", type=int, default=4, help="gunicorn ASGI workers (the Dockerfile's 4)")
    p.add_argument(
        "--runs",
        default="production,baseline",
        help="which runs, comma-separated: production (ASGI), baseline (4 sync workers)",
    )
    args = p.parse_args()
    runs = set(args.runs.split(","))
    if not runs or not runs <= {"production", "baseline"}:
        p.error("--runs takes production, baseline or both")
    # A timeout's SIGTERM unwinds through the finally blocks: gunicorn and the cluster stop.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    if args.arrivals < 1 or args.window <= 0:
        p.error("--arrivals must be positive and --window more than 0")

    work = Path(tempfile.mkdtemp(prefix="kinopsis-burst-"))
    pg = PrivatePostgres(options="-c max_connections=200 -c shared_buffers=128MB")
    pg.init()
    try:
        seed_env = server_env(
            database=pg.url(), broker="", media_root=work / "media", KINOPSIS_LOG_LEVEL="ERROR"
        )
        seed_env.pop("CELERY_BROKER_URL")  # no broker: the participant path must not need one
        migrate(seed_env)
        for slug in ("burst", "burst-baseline", "warmup"):
            subprocess.run(
                [sys.executable, "-m", "tests.support.seed_study", slug, "--groups", "2", "--clips", "4"]
                + ["--target", "100000", "--repetitions", "2"],
                cwd=ROOT,
                env=seed_env,
                check=True,
                capture_output=True,
                timeout=180,
            )
        env = {
            **seed_env,
            "DJANGO_SETTINGS_MODULE": "webapp.settings.production",
            "DJANGO_SECRET_KEY": "bench-burst-secret-key-not-for-production-use-0123456789",
            "DJANGO_ALLOWED_HOSTS": HOST,
            "DJANGO_SECURE_SSL_REDIRECT": "0",
            "KINOPSIS_PROXY_HOPS": "1",
            "KINOPSIS_METRICS_TOKEN": METRICS_TOKEN,
            "KINOPSIS_LOG_LEVEL": "WARNING",
        }
        load = os.getloadavg()
        print(
            f"{os.cpu_count()} CPUs shared with the load client; load average before: "
            f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; private PostgreSQL on {pg.port}"
        )
        if "production" in runs:
            run_once(
                args,
                pg,
                env,
                work,
                title=f"production: gunicorn, {args.workers} uvicorn ASGI workers",
                slug="burst",
                asgi=True,
                workers=args.workers,
                seed=1,
            )
        if "baseline" in runs:
            run_once(
                args,
                pg,
                env,
                work,
                title="baseline: gunicorn, 4 sync WSGI workers",
                slug="burst-baseline",
                asgi=False,
                workers=4,
                seed=1,
            )
        load = os.getloadavg()
        print(f"\nload average after: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
        os.environ.update(
            DJANGO_SETTINGS_MODULE="webapp.settings.local",
            DATABASE_URL=pg.url(),
            KINOPSIS_MEDIA_ROOT=str(work / "media"),
        )
        os.environ.pop("CELERY_BROKER_URL", None)
        counts, _ = queries_per_request("burst")
        print("SQL statements per request (one of each, Django's test client):", counts)
    finally:
        pg.remove()
    return 0


if __name__ == "__main__":
    sys.exit(main())
