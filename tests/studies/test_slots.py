"""Group slots without a study-wide lock (``studies/services/slots.py``, migration 0013).

The counters are moved by database triggers on every change of a participant's slot; the
concurrent tests run real threads, each on its own database connection, against PostgreSQL
(in CI; skipped on SQLite, which runs one writer at a time anyway).
"""

from __future__ import annotations

import threading
from collections import Counter
from datetime import timedelta

import numpy as np
import pytest
from django.db import connection, connections, transaction
from django.utils import timezone

from studies.models import Group, Participant
from studies.services import ServiceError
from studies.services.participants import PlatformIds, Visitor, participant_enrol, participants_mark_abandoned
from studies.services.privacy import participant_withdraw
from studies.services.slots import groups_miscounted, groups_recount, open_occupancy
from studies.services.studies import participant_complete, participant_exclude
from tests.conftest import IN_CI


def _enrol(study, worker: str, *, rng=None, visitor: Visitor | None = None, **ids):
    return participant_enrol(
        study=study,
        platform_ids=PlatformIds(worker_id=worker, **ids),
        consent=True,
        age=30,
        gender="female",
        visitor=visitor or Visitor(),
        rng=rng,
    )


def _occupied(study) -> dict[str, tuple[int, int]]:
    return {g.name: (g.occupied, g.pilot_occupied) for g in Group.objects.filter(study=study)}


@pytest.mark.django_db
def test_the_counters_follow_every_change_of_a_slot(make_live_study):
    study = make_live_study(n_groups=2, target_per_group=10)
    people = [_enrol(study, f"W{i}", rng=np.random.default_rng(i))[0] for i in range(4)]
    assert sorted(n for n, _ in _occupied(study).values()) == [2, 2]
    assert groups_miscounted(study=study) == []

    first, second, third, fourth = people
    participant_exclude(participant=first, reason="test")  # frees the slot
    Participant.objects.filter(pk=second.pk).update(last_activity_at=timezone.now() - timedelta(days=1))
    assert participants_mark_abandoned(study=study) == 1  # a bulk UPDATE frees it too
    assert sum(n for n, _ in _occupied(study).values()) == 2
    with transaction.atomic():
        participant_complete(participant=third)  # completed still holds its slot
    assert sum(n for n, _ in _occupied(study).values()) == 2
    _enrol(study, "W1")  # the abandoned one comes back: the slot is taken again
    assert sum(n for n, _ in _occupied(study).values()) == 3

    other = Group.objects.filter(study=study).exclude(pk=fourth.group_id).get()
    before = _occupied(study)
    Participant.objects.filter(pk=fourth.pk).update(group=other)  # moved by hand (the admin)
    after = _occupied(study)
    assert after[other.name][0] == before[other.name][0] + 1
    assert sum(n for n, _ in after.values()) == 3
    participant_withdraw(study=study, identifier=fourth.worker_id)  # deleted
    assert sum(n for n, _ in _occupied(study).values()) == 2

    pilot = _enrol(study, "P1", visitor=Visitor(pilot=True))[0]
    assert pilot.is_pilot and sum(p for _, p in _occupied(study).values()) == 1
    assert sum(n for n, _ in _occupied(study).values()) == 2  # pilots never take a real slot
    assert groups_miscounted(study=study) == []


@pytest.mark.django_db
def test_recount_repairs_counters_written_without_the_triggers(make_live_study):
    study = make_live_study(n_groups=2, target_per_group=10)
    for i in range(3):
        _enrol(study, f"W{i}")
    Group.objects.filter(study=study).update(occupied=7)
    assert len(groups_miscounted(study=study)) == 2
    assert groups_recount(study=study) == 2
    assert sorted(n for n, _ in _occupied(study).values()) == [1, 2]
    assert groups_recount(study=study) == 0


@pytest.mark.django_db
def test_a_full_study_refuses_and_a_freed_slot_admits_again(make_live_study):
    study = make_live_study(n_groups=2, target_per_group=1)
    a, _ = _enrol(study, "A")
    _enrol(study, "B")
    assert open_occupancy(study) == {}
    with pytest.raises(ServiceError) as exc:
        _enrol(study, "C")
    assert exc.value.code == "full"
    participant_exclude(participant=a, reason="test")
    c, created = _enrol(study, "C")
    assert created and c.group_id == a.group_id


@pytest.fixture
def postgres(transactional_db) -> None:
    if connection.vendor != "postgresql":
        if IN_CI:
            pytest.fail("the concurrent enrolment tests must run on PostgreSQL in CI")
        pytest.skip("needs PostgreSQL (DATABASE_URL unset); SQLite runs one writer at a time")


def _at_once(n: int, fn) -> list:
    """Run ``fn(i)`` in ``n`` threads released together; each thread has its own connection."""
    barrier = threading.Barrier(n)
    results: list = [None] * n

    def run(i: int) -> None:
        try:
            barrier.wait()
            results[i] = fn(i)
        except ServiceError as exc:
            results[i] = exc.code
        except Exception as exc:  # recorded, so the assertion shows it
            results[i] = repr(exc)
        finally:
            connections.close_all()

    threads = [threading.Thread(target=run, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    return results


def test_concurrent_enrolments_are_exactly_balanced(postgres, make_live_study):
    study = make_live_study(n_groups=3, target_per_group=1000)
    results = _at_once(45, lambda i: _enrol(study, f"W{i:03d}")[0].group_id)
    assert all(isinstance(r, int) for r in results), results
    assert sorted(Counter(results).values()) == [15, 15, 15]
    assert groups_miscounted(study=study) == []


def test_concurrent_enrolments_never_exceed_the_target(postgres, make_live_study):
    study = make_live_study(n_groups=3, target_per_group=8)
    results = _at_once(40, lambda i: _enrol(study, f"W{i:03d}")[0].group_id)
    assert Counter(r for r in results if not isinstance(r, int)) == {"full": 16}, results
    assert sorted(Counter(r for r in results if isinstance(r, int)).values()) == [8, 8, 8]
    assert Participant.objects.filter(study=study).count() == 24
    assert groups_miscounted(study=study) == []


def test_concurrent_enrolments_from_one_address_stop_at_its_limit(postgres, make_live_study):
    study = make_live_study(n_groups=2, target_per_group=1000)
    same = Visitor(ip_hash="ab" * 16, max_per_ip=5, subnet_hash="cd" * 16, max_per_subnet=7)
    results = _at_once(16, lambda i: _enrol(study, f"W{i:03d}", visitor=same)[0].pk)
    assert Counter(r for r in results if not isinstance(r, int)) == {"rate_limited": 11}, results
    assert Participant.objects.filter(study=study, ip_hash=same.ip_hash).count() == 5


def test_an_enrolment_in_progress_does_not_hold_up_one_into_another_group(postgres, make_live_study):
    """Two enrolments into different groups run side by side: nothing study-wide is locked."""
    study = make_live_study(n_groups=2, target_per_group=1000)
    warm, _ = _enrol(study, "WARM")  # the consent version exists, so neither waits to create it
    participant_exclude(participant=warm, reason="test")  # both groups at 0 again
    held, release, done = threading.Event(), threading.Event(), threading.Event()
    picked = {}

    def first() -> None:
        try:
            with transaction.atomic():  # the enrolment's locks are held until this commits
                picked["first"] = _enrol(study, "FIRST", rng=np.random.default_rng(1))[0].group_id
                held.set()
                release.wait(30)
        finally:
            connections.close_all()

    def second() -> None:
        try:
            picked["second"] = _enrol(study, "SECOND", rng=np.random.default_rng(0))[0].group_id
            done.set()
        finally:
            connections.close_all()

    one = threading.Thread(target=first)
    one.start()
    assert held.wait(30)
    two = threading.Thread(target=second)
    two.start()
    finished = done.wait(10)
    release.set()
    one.join(30)
    two.join(30)
    assert finished, "the second enrolment waited for the first one's transaction"
    assert picked["first"] != picked["second"]  # the seeds break the 0-0 tie apart
