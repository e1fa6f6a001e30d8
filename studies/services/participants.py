"""Enrolment, progress and completion of participants."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from datetime import timedelta
from urllib.parse import urlsplit

import numpy as np
from django.conf import settings
from django.db import IntegrityError, transaction
from django.db.models import Case, Count, Q, QuerySet, Value, When
from django.utils import timezone

from studies.codes import completion_code
from studies.models import ConsentVersion, Participant, Response, Study, Trial
from studies.pseudonyms import pseudonym
from studies.quality import participant_is_too_fast
from studies.schedule import trial_plan
from studies.services import ServiceError
from studies.services.slots import FULL, address_lock, open_occupancy, slot_claim
from studies.services.studies import participant_complete

NOT_LIVE = "This study is not accepting participants."

__all__ = [
    "NOT_LIVE",
    "PlatformIds",
    "Visitor",
    "participant_admission",
    "participant_enrol",
    "NextTrial",
    "participant_next_trial",
    "participant_completion_code",
    "participant_too_fast",
    "with_answer_counts",
    "participant_gold_failures",
    "turk_submit_allowed",
    "participants_mark_abandoned",
    "hash_ip",
]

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

    def missing_for(self, platform: str) -> list[str]:
        """The link parameters a study on ``platform`` requires and this visitor lacks."""
        required = {
            Study.Platform.MTURK: (
                ("workerId", self.worker_id),
                ("assignmentId", self.assignment_id),
                ("hitId", self.hit_id),
                ("turkSubmitTo", self.turk_submit_to),
            ),
            Study.Platform.PROLIFIC: (
                ("PROLIFIC_PID", self.prolific_pid),
                ("STUDY_ID", self.prolific_study_id),
                ("SESSION_ID", self.prolific_session_id),
            ),
        }.get(platform, ())
        return [name for name, value in required if not value]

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


def _check_admission(study: Study, platform_ids: PlatformIds, *, pilot: bool = False) -> Participant | None:
    """Return the returning participant, or None for a newcomer who may enrol; refuse otherwise."""
    lookup = platform_ids.lookup()
    if lookup is not None:
        # One statement for both questions (this study's own record first, then the studies
        # it excludes): it runs on every enrolment and every landing.
        here = Case(When(study=study, then=Value(0)), default=Value(1))
        known = (
            Participant.objects.filter(lookup)
            .filter(Q(study=study) | Q(study__in=study.exclusive_with.all()))
            .order_by(here, "pk")
            .first()
        )
        if known is not None and known.study_id == study.pk:
            return known
        if known is not None:
            raise ServiceError(
                "You have already taken part in a related study, so you cannot take this one. "
                "Thank you for your interest.",
                code="excluded_by_other_study",
            )
    # A pilot (through the admin's pilot link) may try a draft before it goes live.
    if not (study.is_live or (pilot and study.status == Study.Status.DRAFT)):
        raise ServiceError(NOT_LIVE, code="not_live")
    if platform_ids.turk_submit_to and not turk_submit_allowed(platform_ids.turk_submit_to):
        raise ServiceError(
            "`turkSubmitTo` must be MTurk's site (https://www.mturk.com or the sandbox).", code="bad_id"
        )
    missing = platform_ids.missing_for(study.platform)
    if missing:
        where = "Mechanical Turk HIT" if study.platform == Study.Platform.MTURK else "Prolific study page"
        raise ServiceError(
            f"Please open this study from its {where}: the link lacks {', '.join(missing)}.",
            code="missing_platform_id",
        )
    return None


def turk_submit_allowed(url: str) -> bool:
    """Whether ``url`` (a ``turkSubmitTo``) is one of MTurk's sites or a configured origin.

    The completion code is posted there by the participant's browser: any other host would
    receive codes it could redeem.
    """
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc or parts.username or parts.password:
        return False
    return f"{parts.scheme}://{parts.netloc}".lower() in {
        o.lower() for o in settings.KINOPSIS_TURK_SUBMIT_HOSTS
    }


def participant_admission(
    *, study: Study, platform_ids: PlatformIds, pilot: bool = False
) -> Participant | None:
    """Say, without writing, what a visitor meets: the returning participant, None, or a refusal.

    Returns the existing participant of a returning worker, or None when a newcomer may
    enrol; raises ServiceError (excluded by another study, not live, full) otherwise.
    """
    existing = _check_admission(study, platform_ids, pilot=pilot)
    if existing is None:
        cutoff = timezone.now() - study.abandon_after
        if not open_occupancy(study, pilot=pilot or study.pilot_mode):
            idle = Participant.objects.filter(
                study=study, status=Participant.Status.ACTIVE, last_activity_at__lt=cutoff
            ).exists()
            if not idle:
                raise ServiceError(FULL, code="full")
    return existing


@dataclass(frozen=True)
class Visitor:
    """What the request tells about who enrols, besides their answers (from ``studies.api``)."""

    user_agent: str = ""
    ip_hash: str = ""
    max_per_ip: int | None = None
    subnet_hash: str = ""
    max_per_subnet: int | None = None
    screen: tuple[int, int] | None = None  # CSS pixels, as the landing page measured them
    pilot: bool = False  # enrolled through the admin's pilot link


def participant_enrol(
    *,
    study: Study,
    platform_ids: PlatformIds,
    consent: bool,
    age: int | None,
    gender: str,
    visitor: Visitor | None = None,
    rng: np.random.Generator | None = None,
    **visitor_fields,
) -> tuple[Participant, bool]:
    """Enrol a participant in the emptiest open group, or resume the returning one.

    Returns ``(participant, created)``. Only the chosen group's row is locked (see
    :mod:`studies.services.slots`), so enrolments into a study proceed in parallel and stay
    exactly balanced; enrolments from one address wait for each other only when a
    per-address limit applies. ``visitor``
    (or its fields as keywords: ``user_agent``, ``ip_hash``, ``max_per_ip``, ...) carries
    what the request says about the visitor.
    """
    visitor = visitor or Visitor(**visitor_fields)
    # Its own statement, before the enrolment's transaction: idle participants free their
    # slot now (the triggers move the counters), and the enrolment holds no lock meanwhile.
    participants_mark_abandoned(study=study)
    try:
        return _enrol_locked(
            study=study,
            platform_ids=platform_ids,
            consent=consent,
            age=age,
            gender=gender,
            visitor=visitor,
            rng=rng,
        )
    except IntegrityError:
        # The unique (study, worker) constraint: the same worker enrolling twice at once. The
        # loser's transaction, with the slot its insert took, is rolled back; the stored one wins.
        lookup = platform_ids.lookup()
        existing = Participant.objects.filter(lookup, study=study).first() if lookup is not None else None
        if existing is None:
            raise
        return _resume(existing), False


def _check_answers(study: Study, *, consent: bool, age: int | None, gender: str, visitor: Visitor) -> str:
    """Refuse an enrolment's answers or its screen; return the cleaned gender."""
    if consent is not True:
        raise ServiceError("Consent is required to take part.", code="no_consent")
    if isinstance(age, int) and not isinstance(age, bool) and 0 <= age < 18:
        raise ServiceError("You must be 18 or older to take part in this study.", code="bad_age")
    if not isinstance(age, int) or isinstance(age, bool) or not 18 <= age <= 120:
        raise ServiceError("`age` must be a whole number from 18 to 120.", code="bad_age")
    gender = (gender or "").strip()
    if not gender or len(gender) > 40 or not gender.isprintable():
        raise ServiceError("`gender` must be given (at most 40 characters).", code="bad_gender")
    need = (study.min_screen_width, study.min_screen_height)
    if any(need):
        if visitor.screen is None:
            raise ServiceError(
                f"This study needs a screen of at least {need[0]} x {need[1]} pixels, and yours could "
                "not be measured (is JavaScript on?).",
                code="screen_unknown",
            )
        if visitor.screen[0] < need[0] or visitor.screen[1] < need[1]:
            raise ServiceError(
                f"This study needs a screen of at least {need[0]} x {need[1]} pixels; yours is "
                f"{visitor.screen[0]} x {visitor.screen[1]}. Please open the link on a larger screen.",
                code="screen_too_small",
            )
    return gender


def _consent_version(study: Study) -> ConsentVersion:
    digest = hashlib.sha256(study.consent_text.encode()).hexdigest()
    version, _ = ConsentVersion.objects.get_or_create(
        study=study, sha256=digest, defaults={"text": study.consent_text}
    )
    return version


@transaction.atomic
def _enrol_locked(
    *,
    study: Study,
    platform_ids: PlatformIds,
    consent: bool,
    age: int | None,
    gender: str,
    visitor: Visitor,
    rng: np.random.Generator | None,
) -> tuple[Participant, bool]:
    rng = rng if rng is not None else np.random.default_rng()
    existing = _check_admission(study, platform_ids, pilot=visitor.pilot)
    if existing is not None:
        return _resume(existing), False
    gender = _check_answers(study, consent=consent, age=age, gender=gender, visitor=visitor)
    if visitor.max_per_ip and visitor.ip_hash:
        address_lock(study, visitor.ip_hash)
        if Participant.objects.filter(study=study, ip_hash=visitor.ip_hash).count() >= visitor.max_per_ip:
            raise ServiceError("Too many enrolments from this address.", code="rate_limited")
    if visitor.max_per_subnet and visitor.subnet_hash:
        address_lock(study, visitor.subnet_hash)
        same_subnet = Participant.objects.filter(study=study, subnet_hash=visitor.subnet_hash).count()
        if same_subnet >= visitor.max_per_subnet:
            raise ServiceError("Too many enrolments from this network.", code="rate_limited")

    pilot = visitor.pilot or study.pilot_mode
    consent_version = _consent_version(study)  # before the group's lock, which others may wait on
    group, clip_ids = slot_claim(study=study, pilot=pilot, rng=rng)
    seed = int(rng.integers(2**62))
    participant = Participant(
        study=study,
        group=group,
        consent=True,
        consent_version=consent_version,
        age=age,
        gender=gender,
        seed=seed,
        is_pilot=pilot,
        worker_id=platform_ids.worker_id,
        assignment_id=platform_ids.assignment_id,
        hit_id=platform_ids.hit_id,
        turk_submit_to=platform_ids.turk_submit_to[:200],
        prolific_pid=platform_ids.prolific_pid,
        prolific_study_id=platform_ids.prolific_study_id,
        prolific_session_id=platform_ids.prolific_session_id,
        user_agent=visitor.user_agent[:400],
        ip_hash=visitor.ip_hash,
        subnet_hash=visitor.subnet_hash,
    )
    identity = platform_ids.worker_id or platform_ids.prolific_pid or participant.token
    participant.pseudonym = pseudonym(secret=study.code_secret, identity=identity)
    participant.save(force_insert=True)
    plan = trial_plan(clip_ids, repetitions=study.repetitions, rng=np.random.default_rng(seed))
    Trial.objects.bulk_create(
        Trial(participant=participant, clip_id=t.clip_id, position=t.position, repetition=t.repetition)
        for t in plan
    )
    return participant, True


#: Annotations of :func:`with_answer_counts`, which the two rules below read when present.
_COUNTS = ("answers_n", "answers_fast", "gold_n", "gold_passed_n")


def with_answer_counts(participants: QuerySet) -> QuerySet:
    """``participants`` with their answer counts annotated, so that deciding on a batch of
    hundreds (MTurk's results CSV, Prolific's submissions) reads them in the same one query
    instead of two per participant."""
    return participants.select_related("study").annotate(
        answers_n=Count("responses"),
        answers_fast=Count("responses", filter=Q(responses__too_fast=True)),
        gold_n=Count("responses", filter=Q(responses__gold_passed__isnull=False)),
        gold_passed_n=Count("responses", filter=Q(responses__gold_passed=True)),
    )


def _answer_counts(participant: Participant) -> dict[str, int]:
    if all(hasattr(participant, name) for name in _COUNTS):
        return {name: getattr(participant, name) for name in _COUNTS}
    return Response.objects.filter(participant=participant).aggregate(
        answers_n=Count("pk"),
        answers_fast=Count("pk", filter=Q(too_fast=True)),
        gold_n=Count("pk", filter=Q(gold_passed__isnull=False)),
        gold_passed_n=Count("pk", filter=Q(gold_passed=True)),
    )


def participant_too_fast(participant: Participant) -> bool:
    """Whether the participant's share of too-fast answers exceeds the study's limit."""
    counts = _answer_counts(participant)
    return participant_is_too_fast(
        counts["answers_fast"], counts["answers_n"], max_share=participant.study.too_fast_max_share
    )


def participant_gold_failures(participant: Participant) -> tuple[int, int]:
    """``(failed, total)`` catch trials of the participant, and whether that fails the rule.

    Returns (failed, total) when the share passed is below the study's ``gold_min_share``,
    else (0, total): a failure is a flag for review, never an exclusion by itself.
    """
    counts = _answer_counts(participant)
    total, passed = counts["gold_n"], counts["gold_passed_n"]
    failing = total > 0 and passed / total < participant.study.gold_min_share
    return (total - passed if failing else 0), total


def participant_completion_code(participant: Participant, *, check_quality: bool = True) -> str | None:
    """The participant's completion code, or None when the study's too-fast policy withholds it."""
    study = participant.study
    if (
        check_quality
        and study.too_fast_policy == Study.TooFastPolicy.WITHHOLD
        and participant_too_fast(participant)
    ):
        return None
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
