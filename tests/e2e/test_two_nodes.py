"""Two machines' worth of Kinopsis sharing only PostgreSQL, Redis and the media bucket.

Two web nodes (the production command: gunicorn with uvicorn workers) and two Celery workers,
each with an empty local media folder of its own, on a private PostgreSQL and Redis and one
S3 bucket (moto's standalone server). Clips are uploaded by a third process (the seeder), so
no node has them on disk. A crowd is split over both web nodes, fetches every clip from the
URL its node gives (presigned, straight from the bucket, with a range request), and answers;
midway, one web node and one worker are killed with SIGKILL. Participants of the dead node
carry on through the live one (as a proxy that drops a dead upstream would send them).

What must hold: every answer the server acknowledged is stored exactly once, every participant
completes, every clip fetched from either node matches its recorded checksum, the report is
built by the surviving worker into the bucket, and nothing was written to a node's own disk.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
import uuid
from dataclasses import dataclass, field

import boto3
import numpy as np
import psycopg
import pytest

from studies.crowd.simulate import ApiClient
from studies.models.common import default_emotions
from tests.e2e.test_faults import _need_binaries
from tests.support.processes import (
    ROOT,
    PrivatePostgres,
    PrivateRedis,
    Proc,
    migrate,
    server_env,
    start_gunicorn,
    start_worker,
    wait_for,
)

pytestmark = pytest.mark.services

PARTICIPANTS = 8  # 2 groups x 4: the study's target, so it closes and its report is built
TRIALS = 10  # 5 clips (one per emotion, so every cell of the report's analysis is filled) x 2
LABELS = default_emotions()


def _answer(rng: np.random.Generator) -> dict:
    """A varied answer: the report's outlier filter needs scores that differ between people."""
    return {
        "emotion": str(rng.choice(LABELS)),
        "valence": int(rng.integers(1, 8)),
        "arousal": int(rng.integers(1, 8)),
        "response_ms": int(rng.integers(600, 3000)),
        "watched_to_end": True,
    }


@dataclass
class Node:
    name: str
    web: Proc
    base_url: str
    worker: Proc


@dataclass
class Ledger:
    """What the crowd saw, shared by its threads."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    acknowledged: dict[int, int] = field(default_factory=dict)  # trial id -> HTTP status
    fetched: dict[str, set[str]] = field(default_factory=dict)  # node -> clip object names
    digests: dict[str, str] = field(default_factory=dict)  # clip object name -> SHA-256
    failovers: int = 0
    completed: int = 0
    errors: list[str] = field(default_factory=list)


def _fetch(url: str) -> bytes:
    """A clip as a browser's <video> gets it: a range request, answered 206 by the bucket."""
    request = urllib.request.Request(url, headers={"Range": "bytes=0-"})
    with urllib.request.urlopen(request, timeout=30) as resp:
        assert resp.status == 206, resp.status
        return resp.read()


def _participant(index: int, nodes: list[Node], slug: str, ledger: Ledger) -> None:
    """Enrol on node ``index % 2`` and answer every trial; on a dead node, go on through the other."""
    order = [nodes[index % 2], nodes[(index + 1) % 2]]
    rng = np.random.default_rng(index)

    def call(method: str, path: str, body: dict | None = None) -> tuple[str, int, dict]:
        last: Exception | None = None
        for attempt in range(6):
            node = order[0]
            try:
                status, payload = ApiClient(node.base_url, timeout=30).request(method, path, body)
                return node.name, status, payload
            except OSError as exc:  # the node is gone: the next request goes to the other one
                last = exc
                with ledger.lock:
                    ledger.failovers += 1
                order.reverse()
                time.sleep(0.2 * attempt)
        raise AssertionError(f"{method} {path}: no node answered: {last}")

    worker_id = f"TWO{index}"
    _, status, body = call(
        "POST",
        f"/api/studies/{slug}/participants",
        {"workerId": worker_id, "assignmentId": f"AS{worker_id}", "hitId": "H", "consent": True}
        | {"age": 30, "gender": "female"},
    )
    assert status in (200, 201), body
    token = body["token"]
    while True:
        node, status, body = call("GET", f"/api/participants/{token}/next")
        assert status == 200, body
        if body.get("done"):
            assert body.get("completion_code"), body
            with ledger.lock:
                ledger.completed += 1
            return
        trial = body["trial"]
        video = _fetch(trial["clip_url"])
        name = trial["clip_url"].split("?")[0].rsplit("/", 2)[-2:]
        with ledger.lock:
            ledger.fetched.setdefault(node, set()).add("/".join(name))
            ledger.digests["/".join(name)] = hashlib.sha256(video).hexdigest()
        time.sleep(float(trial["duration_s"]))  # watched to the end: the server refuses sooner
        _, status, stored = call("POST", f"/api/participants/{token}/trials/{trial['id']}", _answer(rng))
        assert status in (200, 201), stored
        with ledger.lock:
            ledger.acknowledged[trial["id"]] = status


def _member(index: int, nodes: list[Node], slug: str, ledger: Ledger) -> None:
    try:
        _participant(index, nodes, slug, ledger)
    except Exception as exc:  # noqa: BLE001 (reported, and asserted empty, by the test)
        with ledger.lock:
            ledger.errors.append(f"participant {index}: {type(exc).__name__}: {exc}")


def _kill(proc: Proc) -> None:
    """A machine gone at once: SIGKILL to the whole process group (master and children)."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.popen.wait(10)


@pytest.fixture
def bucket(s3_endpoint) -> dict[str, str]:
    """A fresh private bucket; the environment that points a node's media at it."""
    env = {
        "AWS_ENDPOINT_URL_S3": s3_endpoint,
        "AWS_ACCESS_KEY_ID": "testing",
        "AWS_SECRET_ACCESS_KEY": "testing",
        "AWS_DEFAULT_REGION": "us-east-1",
        "KINOPSIS_MEDIA_BUCKET": f"kinopsis-two-nodes-{uuid.uuid4().hex[:12]}",
    }
    _s3(env).create_bucket(Bucket=env["KINOPSIS_MEDIA_BUCKET"])
    return env


def _s3(env: dict[str, str]):
    return boto3.client(
        "s3",
        endpoint_url=env["AWS_ENDPOINT_URL_S3"],
        aws_access_key_id=env["AWS_ACCESS_KEY_ID"],
        aws_secret_access_key=env["AWS_SECRET_ACCESS_KEY"],
        region_name=env["AWS_DEFAULT_REGION"],
    )


def test_two_nodes_one_of_each_killed_mid_run(bucket, tmp_path):
    _need_binaries()
    pg, redis = PrivatePostgres(), PrivateRedis(tmp_path, persist=True)
    pg.init()
    redis.start()
    procs: list[Proc] = []
    folders = {name: tmp_path / name for name in ("seeder", "a", "b")}
    for folder in folders.values():
        folder.mkdir()

    def env(name: str) -> dict:
        # Each node's own disk: an empty media folder (which must stay empty) and a cache of
        # the objects it read.
        cache = str(tmp_path / f"cache-{name}")
        return server_env(
            database=pg.url(),
            broker=redis.url,
            media_root=folders[name],
            KINOPSIS_MEDIA_CACHE_DIR=cache,
            **bucket,
        )

    try:
        migrate(env("seeder"))
        seeded = subprocess.run(
            [sys.executable, "-m", "tests.support.seed_study", "two-nodes", "--groups", "2"]
            + ["--clips", "5", "--target", str(PARTICIPANTS // 2)],
            cwd=ROOT,
            env=env("seeder"),
            check=True,
            capture_output=True,
            text=True,
            timeout=120,
        )
        slug = "two-nodes"
        assert '"two-nodes"' in seeded.stdout
        nodes = []
        for name in ("a", "b"):
            web, base_url = start_gunicorn(env(name), log_dir=tmp_path, workers=2, asgi=True)
            procs.append(web)
            worker = start_worker(env(name), log_dir=tmp_path, concurrency=1, name=f"node-{name}")
            procs.append(worker)
            nodes.append(Node(name, web, base_url, worker))

        def sql(query: str, *params) -> list[tuple]:
            with psycopg.connect(pg.url(), connect_timeout=5, autocommit=True) as conn:
                return conn.execute(query, params).fetchall()

        ledger = Ledger()
        threads = [
            threading.Thread(target=_member, args=(i, nodes, slug, ledger), daemon=True)
            for i in range(PARTICIPANTS)
        ]
        for thread in threads:
            thread.start()
        # Driven by the crowd's progress: node a and its worker die once a quarter of the answers
        # are in, with participants in the middle of their trials on both nodes.
        stored = "SELECT count(*) FROM studies_response"
        wait_for(
            lambda: sql(stored)[0][0] >= PARTICIPANTS * TRIALS // 4,
            timeout=600,
            what="a quarter of the answers",
            procs=tuple(procs),
        )
        _kill(nodes[0].web)
        _kill(nodes[0].worker)
        for thread in threads:
            thread.join(600)
        assert not any(t.is_alive() for t in threads), "a participant never finished"
        assert ledger.errors == []
        assert ledger.completed == PARTICIPANTS
        assert ledger.failovers >= 1  # someone was on node a when it died

        # Every acknowledged answer is stored exactly once, and nothing else is.
        rows = sql("SELECT count(*), count(DISTINCT trial_id) FROM studies_response")[0]
        assert rows == (PARTICIPANTS * TRIALS, PARTICIPANTS * TRIALS) == (len(ledger.acknowledged),) * 2
        stored_trials = sorted(t for (t,) in sql("SELECT trial_id FROM studies_response"))
        assert stored_trials == sorted(ledger.acknowledged)

        # Every clip fetched from either node is the file that was recorded.
        recorded = dict(sql("SELECT video, checksum FROM studies_clip"))
        assert set(ledger.fetched) == {"a", "b"}
        assert ledger.digests == {name: recorded[name] for name in ledger.digests}
        assert len(ledger.digests) == len(recorded) == 10

        # The study closed at its target; the surviving worker built the report into the bucket.
        wait_for(
            lambda: bool(sql("SELECT 1 FROM studies_report WHERE status IN ('done', 'failed')")),
            timeout=600,
            what="the report",
            procs=(nodes[1].worker, nodes[1].web),
        )
        assert sql("SELECT status, error FROM studies_report") == [("done", "")]
        assert "kinopsis.reports.build" in nodes[1].worker.log(tail=100_000)
        (report_html,) = sql("SELECT html FROM studies_report")[0]
        head = _s3(bucket).head_object(Bucket=bucket["KINOPSIS_MEDIA_BUCKET"], Key=report_html)
        assert head["ContentLength"] > 1000

        # No node kept media of its own: everything went through the bucket.
        for name in ("a", "b"):
            assert [p for p in folders[name].rglob("*") if p.is_file()] == []
    finally:
        for proc in reversed(procs):
            proc.stop()
        redis.stop()
        pg.remove()
