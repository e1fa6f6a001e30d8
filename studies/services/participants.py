"""Enrolment, progress and completion of participants."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from datetime import timedelta

import numpy as np
from django.db import IntegrityError, transaction
from django.db.models import Count, Exists, OuterRef, Q, Subquery
from django.db.models.functions import Coalesce
from django.utils import timezone

from studies.assignment import choose_group
from studies.codes import completion_code
from studies.models import Clip, Participant, Study, Trial
from studies.schedule import trial_plan
from studies.services import ServiceError

__all__ = [
    "PlatformIds",
    "participant_admission",
    "participant_enrol",
    "NextTrial",
    "participant_next_trial",
    "participant_completion_code",
    "participants_mark_abandoned",
    "hash_ip",
]

OCCUPYING = (Participant.Status.ACTIVE, Participant.Status.COMPLETED)
ACTIVITY_RESOLUTION = timedelta(seconds=30)


@dataclass(frozen=True)
class PlatformIds:
    """Identifiers a recruitment platform passes in the study link."""

    worker_id: str = ""
    assignment_id: str = ""
    hit_id: str = ""
    turk_submit_to: str = ""
    prolific_pid: str = ""
    prolific_study_id: str = ""
    prolific_session_id: str = ""

    def lookup(self) -> Q | None:
        if self.worker_id:
            return Q(worker_id=self.worker_id)
        if self.prolific_pid:
            return Q(prolific_pid=self.prolific_pid)
        return None


def hash_ip(ip: str, *, secret: str) -> str:
    """Return a keyed hash of an IP address (rate limits without storing the address)."""
    return hashlib.sha256(f"{secret}:{ip}".encode()).hexdigest()[:32]


def participants_mark_abandoned(*, study: Study) -> int:
    """Mark idle active participants of ``study`` abandoned; return how many."""
    cutoff = timezone.now() - study.abandon_after
    return Participant.objects.filter(
        study=study, status=Participant.Status.ACTIVE, last_activity_at__lt=cutoff
    ).update(status=Participant.Status.ABANDONED)


def _resume(participant: Participant) -> Participant:
    if participant.status == Participant.Status.ABANDONED:
        participant.status = Participant.Status.ACTIVE
    participant.last_activity_at = timezone.now()
    participant.save(update_fields=["status", "last_activity_at"])
    return participant


def _check_admission(study: Study, platform_ids: PlatformIds) -> Participant | None:
    """Return the returning participant, or None for a newcomer who may enrol; refuse otherwise."""
    lookup = platform_ids.lookup()
    if lookup is not None:
        existing = Participant.objects.filter(lookup, study=study).first()
        if existing is not None:
            return existing
        if Participant.objects.filter(lookup, study__in=study.exclusive_with.all()).exists():
            raise ServiceError(
                "You have already taken part in a related study, so you cannot take this one. "
                "Thank you for your interest.",
                status=403,
                code="excluded_by_other_study",
            )
    if not study.is_live:
        raise ServiceError("This study is not accepting participants.", status=409, code="not_live")
    if platform_ids.turk_submit_to and not platform_ids.turk_submit_to.startswith(("https://", "http://")):
        raise ServiceError("`turkSubmitTo` must be an http(s) URL.", code="bad_id")
    return None


def _open_slots(study: Study) -> tuple[list, dict[int, int]]:
    # Two correlated counts, not one join of participants x clips: that join grows with the
    # product and runs under the study's lock on every enrolment.
    occupied = (
        Participant.objects.filter(group=OuterRef("pk"), status__in=OCCUPYING)
        .order_by().values("group").annotate(n=Count("pk")).values("n")
    )
    has_clips = Clip.objects.filter(group=OuterRef("pk"))
    groups = list(
        study.groups.filter(is_open=True).annotate(
            occupied=Coalesce(Subquery(occupied), 0), has_clips=Exists(has_clips)
        )
    )
    occupancy = {g.pk: g.occupied for g in groups if g.has_clips and g.occupied < study.target_per_group}
    return groups, occupancy


def participant_admission(*, study: Study, platform_ids: PlatformIds) -> Participant | None:
    """Say, without writing, what a visitor meets: the returning participant, None, or a refusal.

    Returns the existing participant of a returning worker, or None when a newcomer may
    enrol; raises ServiceError (excluded by another study, not live, full) otherwise.
    """
    existing = _check_admission(study, platform_ids)
    if existing is None:
        cutoff = timezone.now() - study.abandon_after
        groups, occupancy = _open_slots(study)
        if not occupancy:
            idle = Participant.objects.filter(
                study=study, status=Participant.Status.ACTIVE, last_activity_at__lt=cutoff
            ).exists()
            if not idle:
                raise ServiceError(
                    "This study is full. Thank you for your interest.", status=409, code="full"
                )
    return existing


def participant_enrol(
    *,
    study: Study,
    platform_ids: PlatformIds,
    consent: bool,
    age: int | None,
    gender: str,
    user_agent: str = "",
    ip_hash: str = "",
    max_per_ip: int | None = None,
    rng: np.random.Generator | None = None,
) -> tuple[Participant, bool]:
    """Enrol a participant in the emptiest open group, or resume the returning one.

    Returns ``(participant, created)``. The study row is locked for the enrolment so
    concurrent enrolments are counted one after the other and stay balanced.
    """
    try:
        return _enrol_locked(study=study, platform_ids=platform_ids, consent=consent, age=age,
                             gender=gender, user_agent=user_agent, ip_hash=ip_hash,
                             max_per_ip=max_per_ip, rng=rng)
    except IntegrityError:
        # The unique (study, worker) constraint: only reachable by a writer that skipped the
        # study lock (the lock serialises enrolments on both engines). The stored one wins.
        lookup = platform_ids.lookup()
        existing = Participant.objects.filter(lookup, study=study).first() if lookup is not None else None
        if existing is None:
            raise
        return _resume(existing), False


@transaction.atomic
def _enrol_locked(*, study: Study, platform_ids: PlatformIds, consent: bool, age: int | None,
                  gender: str, user_agent: str, ip_hash: str, max_per_ip: int | None,
                  rng: np.random.Generator | None) -> tuple[Participant, bool]:
    rng = rng if rng is not None else np.random.default_rng()
    study = Study.objects.select_for_update().get(pk=study.pk)
    existing = _check_admission(study, platform_ids)
    if existing is not None:
        return _resume(existing), False
    if consent is not True:
        raise ServiceError("Consent is required to take part.", code="no_consent")
    if not isinstance(age, int) or isinstance(age, bool) or not 18 <= age <= 120:
        raise ServiceError("`age` must be a whole number from 18 to 120.", code="bad_age")
    gender = (gender or "").strip()
    if not gender or len(gender) > 40 or not gender.isprintable():
        raise ServiceError("`gender` must be given (at most 40 characters).", code="bad_gender")
    if max_per_ip and ip_hash:
        if Participant.objects.filter(study=study, ip_hash=ip_hash).count() >= max_per_ip:
            raise ServiceError("Too many enrolments from this address.", status=429, code="rate_limited")

    participants_mark_abandoned(study=study)
    groups, occupancy = _open_slots(study)
    if not occupancy:
        raise ServiceError("This study is full. Thank you for your interest.", status=409, code="full")
    chosen = choose_group(occupancy, rng=rng)
    group = next(g for g in groups if g.pk == chosen)
    seed = int(rng.integers(2**62))
    participant = Participant.objects.create(
        study=study,
        group=group,
        consent=True,
        age=age,
        gender=gender,
        seed=seed,
        worker_id=platform_ids.worker_id[:128],
        assignment_id=platform_ids.assignment_id[:128],
        hit_id=platform_ids.hit_id[:128],
        turk_submit_to=platform_ids.turk_submit_to[:200],
        prolific_pid=platform_ids.prolific_pid[:128],
        prolific_study_id=platform_ids.prolific_study_id[:128],
        prolific_session_id=platform_ids.prolific_session_id[:128],
        user_agent=user_agent[:400],
        ip_hash=ip_hash,
    )
    clip_ids = sorted(group.clips.values_list("pk", flat=True))
    plan = trial_plan(clip_ids, repetitions=study.repetitions, rng=np.random.default_rng(seed))
    Trial.objects.bulk_create(
        Trial(participant=participant, clip_id=t.clip_id, position=t.position, repetition=t.repetition)
        for t in plan
    )
    return participant, True


def participant_completion_code(participant: Participant) -> str:
    study = participant.study
    return completion_code(
        secret=study.code_secret, study_slug=study.slug, participant_token=participant.token
    )


@dataclass(frozen=True)
class NextTrial:
    """The trial to show now, with what the page needs around it."""

    trial: Trial
    total: int  # trials in the participant's plan
    upcoming: list[Trial]  # the next ones after ``trial`` (clip loaded), to preload


def participant_next_trial(*, participant: Participant, preload: int = 2) -> NextTrial | None:
    """Return the next unanswered trial (recording when it was first served), or None when done.

    One query reads the whole plan (tens of rows, with clips and answers): the page needs the
    current trial, the plan's length and the next clips, and this runs on every trial of
    every participant. Single-statement writes need no transaction; completing does.
    """
    plan = list(
        Trial.objects.select_related("clip", "response").filter(participant=participant).order_by("position")
    )
    pending = [t for t in plan if not hasattr(t, "response")]
    trial = pending[0] if pending else None
    now = timezone.now()
    if trial is not None and trial.served_at is None:
        Trial.objects.filter(pk=trial.pk, served_at__isnull=True).update(served_at=now)
        trial.served_at = now
    if trial is None and participant.status == Participant.Status.ACTIVE:
        from studies.services.studies import participant_complete

        with transaction.atomic():
            participant_complete(participant=participant)
    elif participant.status == Participant.Status.ABANDONED or (
        participant.status == Participant.Status.ACTIVE
        and now - participant.last_activity_at > ACTIVITY_RESOLUTION
    ):
        # Activity only matters at the scale of the abandonment timeout: skip the write on
        # most requests (a crowd's GET next would otherwise write twice every time).
        Participant.objects.filter(pk=participant.pk).update(
            last_activity_at=now, status=Participant.Status.ACTIVE
        )
    if trial is None:
        return None
    later = [t for t in plan if t.position > trial.position][:preload]
    return NextTrial(trial=trial, total=len(plan), upcoming=later)
