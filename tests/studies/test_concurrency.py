"""Real concurrent HTTP requests against a live server (PostgreSQL in CI, SQLite WAL locally)."""

from __future__ import annotations

import json
import threading
import urllib.error
import urllib.request
from collections import Counter
from datetime import timedelta

import pytest
from django.db import connection
from django.utils import timezone

from studies.models import Participant, Response, Trial

pytestmark = pytest.mark.django_db(transaction=True)


def _post(url: str, body: dict) -> tuple[int, dict]:
    req = urllib.request.Request(
        url, data=json.dumps(body).encode(), method="POST", headers={"Content-Type": "application/json"}
    )
    try:
        with urllib.request.urlopen(req, timeout=60) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"{}")


def _get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=60) as resp:
        return json.loads(resp.read())


def _at_once(n: int, fn) -> list:
    barrier = threading.Barrier(n)
    results: list = [None] * n

    def run(i: int) -> None:
        barrier.wait()
        results[i] = fn(i)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    return results


def test_fifty_simultaneous_enrolments_end_balanced(live_server, make_live_study):
    study = make_live_study(n_groups=2, target_per_group=100)
    url = f"{live_server.url}/api/studies/{study.slug}/participants"
    results = _at_once(
        50, lambda i: _post(url, {"workerId": f"W{i:03d}", "consent": True, "age": 25, "gender": "male"})
    )
    statuses = Counter(status for status, _ in results)
    assert statuses == {201: 50}, (connection.vendor, results[:3])
    groups = Counter(body["group"] for _, body in results)
    assert sorted(groups.values()) == [25, 25], groups
    assert Participant.objects.filter(study=study).count() == 50
    # Every participant got a complete, distinct plan.
    assert Trial.objects.filter(participant__study=study).count() == 50 * 4


def test_same_worker_enrolling_twice_at_once_is_one_participant(live_server, make_live_study):
    study = make_live_study()
    url = f"{live_server.url}/api/studies/{study.slug}/participants"
    results = _at_once(
        8, lambda i: _post(url, {"workerId": "DOUBLE", "consent": True, "age": 40, "gender": "female"})
    )
    assert len({body["token"] for _, body in results}) == 1
    assert sorted(s for s, _ in results) == [200] * 7 + [201]
    assert Participant.objects.filter(study=study).count() == 1


def test_two_tabs_submitting_at_once_store_one_response(live_server, make_live_study):
    study = make_live_study()
    token = _post(
        f"{live_server.url}/api/studies/{study.slug}/participants",
        {"consent": True, "age": 33, "gender": "other"},
    )[1]["token"]
    trial = _get(f"{live_server.url}/api/participants/{token}/next")["trial"]
    Trial.objects.filter(pk=trial["id"]).update(served_at=timezone.now() - timedelta(seconds=5))
    url = f"{live_server.url}/api/participants/{token}/trials/{trial['id']}"
    body = {"emotion": "sadness", "valence": 2, "arousal": 3, "response_ms": 900, "watched_to_end": True}
    results = _at_once(6, lambda i: _post(url, body))
    assert sorted(s for s, _ in results) == [200] * 5 + [201]
    assert len({b["id"] for _, b in results}) == 1
    assert Response.objects.filter(trial_id=trial["id"]).count() == 1
