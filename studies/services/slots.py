"""Group slots and per-address limits under concurrent enrolment, without a study-wide lock.

Each group row carries its occupancy (``Group.occupied``, ``Group.pilot_occupied``), kept
by database triggers on the participant table (migration ``0013_group_occupancy``), so it
moves in the same transaction as whatever changes a participant's slot. An enrolment reads
the open groups' counters without a lock, picks the emptiest (:func:`studies.assignment.choose_group`)
and locks only that group's row *if its counter still holds the value read and is below the
target*. A concurrent enrolment that took the same group meanwhile changed the counter, so
the lock finds no row and the enrolment reads again: every slot is taken by a transaction
that saw the current counts, so assignment is as balanced as one-at-a-time, the target is
never exceeded, and enrolments into different groups proceed in parallel.

On PostgreSQL the per-address limits count under a transaction-level advisory lock keyed
on the study and the address hash: only enrolments from one address (or network) wait for
each other. SQLite runs one write transaction at a time (``transaction_mode=IMMEDIATE``),
which serialises enrolments already.
"""

from __future__ import annotations

import numpy as np
from django.db import connection, transaction
from django.db.models import Count, OuterRef, Subquery
from django.db.models.functions import Coalesce

from studies.assignment import choose_group
from studies.models import Clip, Group, Participant, Study
from studies.services import ServiceError

__all__ = ["FULL", "open_occupancy", "slot_claim", "address_lock", "groups_recount", "groups_miscounted"]

FULL = "This study is full. Thank you for your interest."
OCCUPYING = (Participant.Status.ACTIVE, Participant.Status.COMPLETED)
# Each failed attempt means another enrolment took a slot, so this bounds only a pathological
# storm; the study's own participants cannot exhaust it by arriving together.
MAX_ATTEMPTS = 200


class _Taken(Exception):
    """The chosen group's counter moved since it was read: read again."""


def _counter(pilot: bool) -> str:
    # Pilots are balanced among themselves and never take (nor are refused for want of) a
    # real participant's slot.
    return "pilot_occupied" if pilot else "occupied"


def _open_groups(study: Study, *, pilot: bool) -> dict[int, tuple[int, list[int]]]:
    # One statement per attempt: each open group with clips, its counter and its clip ids
    # (the trial plan's input), from the clips' side (tens of rows), so a group without
    # clips never appears.
    field = _counter(pilot)
    rows = Clip.objects.filter(group__study=study, group__is_open=True).order_by("group_id", "pk")
    if not pilot:
        rows = rows.filter(group__occupied__lt=study.target_per_group)
    groups: dict[int, tuple[int, list[int]]] = {}
    for group_id, occupied, clip_id in rows.values_list("group_id", f"group__{field}", "pk"):
        groups.setdefault(group_id, (occupied, []))[1].append(clip_id)
    return groups


def open_occupancy(study: Study, *, pilot: bool = False) -> dict[int, int]:
    """Occupied slots of each open group with clips and a free slot (pilots: no target)."""
    return {pk: occupied for pk, (occupied, _) in _open_groups(study, pilot=pilot).items()}


def slot_claim(*, study: Study, pilot: bool, rng: np.random.Generator) -> tuple[Group, list[int]]:
    """Lock the row of the emptiest open group (ties at random); return it and its clip ids.

    Raises "full" when no open group has a free slot. Call inside the enrolment's
    transaction and insert the participant in it: the insert's trigger takes the slot, and
    the row stays locked until commit.
    """
    field = _counter(pilot)
    for _ in range(MAX_ATTEMPTS):
        groups = _open_groups(study, pilot=pilot)
        if not groups:
            raise ServiceError(FULL, code="full")
        chosen = choose_group({pk: n for pk, (n, _) in groups.items()}, rng=rng)
        occupied, clip_ids = groups[chosen]
        try:
            # A savepoint per attempt: under READ COMMITTED a row another transaction changed
            # meanwhile is re-checked against this WHERE once that transaction ends, and a
            # stale counter finds no row, but PostgreSQL keeps the row locked all the same.
            # Holding it while trying the next group would let two enrolments wait for each
            # other (a deadlock); rolling the savepoint back releases it.
            with transaction.atomic():
                group = (
                    Group.objects.select_for_update()
                    .filter(pk=chosen, is_open=True, **{field: occupied})
                    .first()
                )
                if group is None:
                    raise _Taken
        except _Taken:
            continue
        return group, clip_ids
    raise ServiceError("Too many people are enrolling at once; please try again.", code="rate_limited")


def _lock_key(study: Study, digest: str) -> tuple[int, int]:
    # pg_advisory_xact_lock(int4, int4): the study, then 32 bits of the (hex) keyed hash.
    # A collision of two addresses only makes them wait for each other.
    return study.pk % 2**31, int(digest[:8], 16) - 2**31


def address_lock(study: Study, digest: str) -> None:
    """Hold, until the transaction ends, the lock of enrolments into ``study`` from ``digest``."""
    if connection.vendor != "postgresql" or not digest:
        return
    with connection.cursor() as cursor:
        cursor.execute("SELECT pg_advisory_xact_lock(%s, %s)", _lock_key(study, digest))


def _true_counts() -> dict[str, Subquery]:
    def held(pilot: bool) -> Subquery:
        counted = (
            Participant.objects.filter(group=OuterRef("pk"), status__in=OCCUPYING, is_pilot=pilot)
            .order_by()
            .values("group")
            .annotate(n=Count("pk"))
            .values("n")
        )
        return Coalesce(Subquery(counted), 0)

    return {"true_occupied": held(False), "true_pilot_occupied": held(True)}


def groups_miscounted(*, study: Study | None = None) -> list[tuple[int, int, int, int, int]]:
    """``(group, occupied, counted, pilot_occupied, pilot counted)`` of every group whose
    counters differ from its participants (empty when the triggers kept them exact)."""
    groups = Group.objects.all() if study is None else Group.objects.filter(study=study)
    rows = groups.annotate(**_true_counts()).values_list(
        "pk", "occupied", "true_occupied", "pilot_occupied", "true_pilot_occupied"
    )
    return [row for row in rows if (row[1], row[3]) != (row[2], row[4])]


def groups_recount(*, study: Study | None = None) -> int:
    """Set the groups' counters from their participants; return how many were wrong.

    The triggers keep them exact; this is for rows written with the triggers absent (a
    database copied without them, say). One statement, so it reads one snapshot.
    """
    wrong = [row[0] for row in groups_miscounted(study=study)]
    if wrong:
        counts = _true_counts()
        Group.objects.filter(pk__in=wrong).update(
            occupied=counts["true_occupied"], pilot_occupied=counts["true_pilot_occupied"]
        )
    return len(wrong)
