"""Recruitment on Amazon Mechanical Turk through its API (boto3's ``mturk`` client).

Publish a study as an ``ExternalQuestion`` HIT, keep workers of exclusive studies from even
accepting it (a qualification they hold, required absent), review the submitted assignments
against the server's record, approve or reject, pay bonuses, and sync the HIT's state.

Credentials come only from boto3's standard configuration (environment, ``~/.aws``, an
instance role) and are never stored. ``AWS_ENDPOINT_URL_MTURK``, when set, takes precedence
over both built-in endpoints (production and sandbox) so a test double can stand in.
Transient failures (throttling, 5xx, dropped connections) are retried by botocore's
``standard`` retry mode; a call that still fails leaves the study as it was, with the reason
in ``Study.recruitment_error`` (shown in the admin), and raises ``ServiceError``.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import timedelta
from decimal import Decimal, InvalidOperation
from typing import Any
from xml.sax.saxutils import escape

import boto3
from botocore.config import Config
from botocore.exceptions import BotoCoreError, ClientError
from django.db import transaction
from django.db.models import Count, Sum
from django.utils import timezone

from studies.models import BonusPayment, Clip, Participant, PlatformSubmission, Study
from studies.services import ServiceError
from studies.services.mturk import mturk_row_verdict  # the CSV review's rules
from studies.services.participants import participant_gold_failures, with_answer_counts
from studies.services.studies import study_missing_clips

__all__ = [
    "PRODUCTION_ENDPOINT",
    "SANDBOX_ENDPOINT",
    "MIN_REWARD",
    "mturk_endpoint",
    "mturk_client",
    "external_question",
    "study_time_estimate_s",
    "PublishResult",
    "mturk_publish",
    "mturk_exclusion_sync",
    "ReviewSummary",
    "mturk_review",
    "submission_approve",
    "submission_reject",
    "SyncSummary",
    "mturk_sync",
    "bonus_create",
    "bonuses_for_gold_passed",
    "bonus_pay",
    "worker_url",
]

PRODUCTION_ENDPOINT = "https://mturk-requester.us-east-1.amazonaws.com"
SANDBOX_ENDPOINT = "https://mturk-requester-sandbox.us-east-1.amazonaws.com"
MIN_REWARD = Decimal("0.01")  # MTurk's smallest reward per assignment, in USD
MAX_ASSIGNMENTS = 1_000_000
FRAME_HEIGHT = 0  # 0: MTurk sizes the frame to the worker's window
_QUESTION_NS = (
    "http://mechanicalturk.amazonaws.com/AWSMechanicalTurkDataSchemas/2006-07-14/ExternalQuestion.xsd"
)
_ANSWER_NS = (
    "{http://mechanicalturk.amazonaws.com/AWSMechanicalTurkDataSchemas/2005-10-01/QuestionFormAnswers.xsd}"
)
_TIMEOUTS = Config(connect_timeout=10, read_timeout=30)
_SECONDS_PER_ANSWER = 12.0  # reading the three questions and answering, on top of the clip
_OVERHEAD_S = 180.0  # consent, instructions, demographics, the completion page


def mturk_endpoint(*, sandbox: bool) -> str:
    """The requester endpoint: ``AWS_ENDPOINT_URL_MTURK`` if set, else sandbox or production."""
    return os.environ.get("AWS_ENDPOINT_URL_MTURK") or (SANDBOX_ENDPOINT if sandbox else PRODUCTION_ENDPOINT)


def mturk_client(*, sandbox: bool, attempts: int = 5) -> Any:
    """A boto3 ``mturk`` client with botocore's standard retries; ServiceError without credentials."""
    session = boto3.session.Session()
    if session.get_credentials() is None:
        raise ServiceError(
            "No AWS credentials: configure them as boto3 reads them (AWS_ACCESS_KEY_ID and "
            "AWS_SECRET_ACCESS_KEY, or ~/.aws/credentials, or AWS_PROFILE).",
            code="no_credentials",
        )
    return session.client(
        "mturk",
        region_name="us-east-1",
        endpoint_url=mturk_endpoint(sandbox=sandbox),
        config=_TIMEOUTS.merge(Config(retries={"mode": "standard", "total_max_attempts": attempts})),
    )


def worker_url(*, hit_type_id: str, sandbox: bool) -> str:
    """Where workers find the HIT."""
    host = "https://workersandbox.mturk.com" if sandbox else "https://worker.mturk.com"
    return f"{host}/projects/{hit_type_id}/tasks"


def external_question(url: str, *, frame_height: int = FRAME_HEIGHT) -> str:
    """The ``ExternalQuestion`` XML that shows ``url`` in MTurk's frame."""
    return (
        f'<ExternalQuestion xmlns="{_QUESTION_NS}"><ExternalURL>{escape(url)}</ExternalURL>'
        f"<FrameHeight>{int(frame_height)}</FrameHeight></ExternalQuestion>"
    )


def study_time_estimate_s(*, study: Study) -> float:
    """Seconds a participant of the longest group needs: clips, answers and the pages around them."""
    per_group = (
        Clip.objects.filter(group__study=study).values("group").annotate(s=Sum("duration_s"), n=Count("pk"))
    )
    longest = max(
        (study.repetitions * ((row["s"] or 0.0) + row["n"] * _SECONDS_PER_ANSWER) for row in per_group),
        default=0.0,
    )
    return longest + _OVERHEAD_S


def _fail(study: Study, what: str, exc: Exception) -> ServiceError:
    """Record why a platform call failed on the study and return the error to raise."""
    if isinstance(exc, ClientError):
        err = exc.response.get("Error", {})
        detail = f"{err.get('Code', 'error')}: {err.get('Message', '')}".strip()
    else:
        detail = str(exc) or type(exc).__name__
    message = f"MTurk {what} failed: {detail}"
    Study.objects.filter(pk=study.pk).update(recruitment_error=message[:2000])
    study.recruitment_error = message[:2000]
    return ServiceError(message, code="platform_error")


def _ok(study: Study) -> None:
    if study.recruitment_error:
        Study.objects.filter(pk=study.pk).update(recruitment_error="")
        study.recruitment_error = ""


def _check_publish(study: Study, *, reward: Decimal, assignments: int, public_url: str) -> Decimal:
    if study.platform != Study.Platform.MTURK:
        raise ServiceError(f"The study's platform is {study.get_platform_display()}, not MTurk.")
    if study.status != Study.Status.LIVE:
        raise ServiceError(f"The study is {study.get_status_display().lower()}: launch it before publishing.")
    problems = study_missing_clips(study=study)
    if problems:
        raise ServiceError("Cannot publish: " + "; ".join(problems) + ".", code="not_ready")
    if study.mturk_hit_id:
        raise ServiceError(f"The study is already published as HIT {study.mturk_hit_id}.")
    try:
        reward = Decimal(str(reward)).quantize(Decimal("0.01"))
    except InvalidOperation:
        raise ServiceError(f"`reward` must be an amount in USD, got {reward!r}.") from None
    if reward < MIN_REWARD:
        raise ServiceError(f"`reward` must be at least MTurk's minimum of ${MIN_REWARD}, got ${reward}.")
    if not 1 <= assignments <= MAX_ASSIGNMENTS:
        raise ServiceError(f"`assignments` must be from 1 to {MAX_ASSIGNMENTS}, got {assignments}.")
    if not public_url.startswith("https://"):
        raise ServiceError(f"`public_url` must be an https:// address MTurk can frame, got {public_url!r}.")
    return reward


@dataclass(frozen=True)
class PublishResult:
    hit_id: str
    hit_type_id: str
    worker_url: str
    excluded_workers: int


def _excluded_workers(study: Study) -> set[str]:
    return set(
        Participant.objects.filter(study__in=study.exclusive_with.all())
        .exclude(worker_id="")
        .values_list("worker_id", flat=True)
    )


def mturk_exclusion_sync(*, study: Study, client: Any) -> int:
    """Give the study's exclusion qualification to every worker of its exclusive studies.

    Creates the qualification type once (its id is stored at once, so a retry reuses it).
    Returns how many workers hold it. Granting is idempotent on MTurk's side.
    """
    workers = _excluded_workers(study)
    if not workers:
        return 0
    if not study.mturk_qualification_type_id:
        try:
            qual = client.create_qualification_type(
                Name=f"Kinopsis: took part in a study related to {study.slug}",
                Description="Workers who took part in a related study cannot take this one.",
                QualificationTypeStatus="Active",
                Keywords="kinopsis,exclusion",
            )
        except (ClientError, BotoCoreError) as exc:
            raise _fail(study, "creating the exclusion qualification", exc) from exc
        study.mturk_qualification_type_id = qual["QualificationType"]["QualificationTypeId"]
        Study.objects.filter(pk=study.pk).update(
            mturk_qualification_type_id=study.mturk_qualification_type_id
        )
    for worker in sorted(workers):
        try:
            client.associate_qualification_with_worker(
                QualificationTypeId=study.mturk_qualification_type_id,
                WorkerId=worker,
                IntegerValue=1,
                SendNotification=False,
            )
        except (ClientError, BotoCoreError) as exc:
            raise _fail(study, f"excluding worker {worker}", exc) from exc
    return len(workers)


def mturk_publish(
    *,
    study: Study,
    client: Any,
    reward: Decimal | str,
    assignments: int,
    public_url: str,
    sandbox: bool,
    lifetime_hours: float = 72.0,
    duration_minutes: int | None = None,
) -> PublishResult:
    """Create the study's HIT and record its id and type on the study.

    ``public_url`` is the site's public origin (the landing link is appended). The HIT's
    assignment duration defaults to three times the time estimate, at least 30 minutes.
    """
    base = (public_url or "").rstrip("/")
    reward = _check_publish(study, reward=reward, assignments=assignments, public_url=base)
    if lifetime_hours <= 0:
        raise ServiceError(f"`lifetime_hours` must be positive, got {lifetime_hours}.")
    estimate_min = math.ceil(study_time_estimate_s(study=study) / 60)
    duration_minutes = duration_minutes or max(30, 3 * estimate_min)
    if duration_minutes < estimate_min:
        raise ServiceError(
            f"`duration_minutes` ({duration_minutes}) is shorter than the study takes (about {estimate_min})."
        )
    excluded = mturk_exclusion_sync(study=study, client=client)
    requirements = []
    if study.mturk_qualification_type_id:
        requirements.append(
            {
                "QualificationTypeId": study.mturk_qualification_type_id,
                "Comparator": "DoesNotExist",
                "ActionsGuarded": "DiscoverPreviewAndAccept",
            }
        )
    if not study.mturk_publish_token:
        # Kept until the HIT is recorded: a retry after an unknown outcome cannot create a second HIT.
        study.mturk_publish_token = f"kinopsis-{study.pk}-{timezone.now():%Y%m%d%H%M%S}"
        Study.objects.filter(pk=study.pk).update(mturk_publish_token=study.mturk_publish_token)
    description = (
        f"Watch short clips of body movement and say which emotion each shows (about {estimate_min} minutes)."
    )
    params = {
        "MaxAssignments": assignments,
        "LifetimeInSeconds": int(lifetime_hours * 3600),
        "AssignmentDurationInSeconds": int(duration_minutes * 60),
        "AutoApprovalDelayInSeconds": 7 * 24 * 3600,
        "Reward": f"{reward:.2f}",
        "Title": f"{study.title} (about {estimate_min} minutes)"[:128],
        "Keywords": "emotion, perception, video, movement, survey",
        "Description": description[:2000],
        "Question": external_question(f"{base}/s/{study.slug}/"),
        "RequesterAnnotation": f"kinopsis:{study.slug}"[:255],
        "UniqueRequestToken": study.mturk_publish_token,
    }
    if requirements:
        params["QualificationRequirements"] = requirements
    try:
        hit = client.create_hit(**params)["HIT"]
    except (ClientError, BotoCoreError) as exc:
        # An earlier attempt with this token may have created the HIT and lost the answer.
        hit = _published_hit(client, study) if isinstance(exc, ClientError) else None
        if hit is None:
            raise _fail(study, "creating the HIT", exc) from exc
    with transaction.atomic():
        Study.objects.filter(pk=study.pk).update(
            mturk_hit_id=hit["HITId"],
            mturk_hit_type_id=hit["HITTypeId"],
            mturk_sandbox=sandbox,
            mturk_hit_status=hit.get("HITStatus", ""),
            mturk_publish_token="",
            recruitment_error="",
        )
    study.refresh_from_db()
    return PublishResult(
        hit["HITId"], hit["HITTypeId"], worker_url(hit_type_id=hit["HITTypeId"], sandbox=sandbox), excluded
    )


def _published_hit(client: Any, study: Study) -> dict | None:
    """The study's HIT on MTurk, found by its annotation (None when there is none or MTurk fails)."""
    annotation = f"kinopsis:{study.slug}"[:255]
    try:
        for page in client.get_paginator("list_hits").paginate(PaginationConfig={"PageSize": 100}):
            for hit in page["HITs"]:
                if hit.get("RequesterAnnotation") == annotation and hit.get("HITStatus") != "Disposed":
                    return hit
    except (ClientError, BotoCoreError):
        return None
    return None


def _answer_code(answer_xml: str) -> str:
    """The completion code in an assignment's ``QuestionFormAnswers`` XML ('' when none)."""
    try:
        root = ET.fromstring(answer_xml or "<x/>")
    except ET.ParseError:
        return ""
    for answer in root.iter():
        if answer.tag.removeprefix(_ANSWER_NS) != "Answer":
            continue
        ident = (
            answer.findtext(f"{_ANSWER_NS}QuestionIdentifier") or answer.findtext("QuestionIdentifier") or ""
        )
        text = answer.findtext(f"{_ANSWER_NS}FreeText") or answer.findtext("FreeText") or ""
        if ident.lower() in {"surveycode", "completion_code", "code"}:
            return text.strip()[:80]
    return ""


def _assignments(client: Any, hit_id: str, statuses: list[str]) -> Iterator[dict]:
    for page in client.get_paginator("list_assignments_for_hit").paginate(
        HITId=hit_id, AssignmentStatuses=statuses, PaginationConfig={"PageSize": 100}
    ):
        yield from page["Assignments"]


@dataclass
class ReviewSummary:
    approved: int = 0
    to_review: int = 0
    already_seen: int = 0
    errors: list[str] = field(default_factory=list)


def _require_hit(study: Study) -> None:
    if not study.mturk_hit_id:
        raise ServiceError("The study has no HIT: publish it first (python manage.py mturk publish).")


def mturk_review(*, study: Study, client: Any) -> ReviewSummary:
    """Verify every submitted assignment (all pages); approve valid ones, list the rest for review.

    A missing server record is never an automatic rejection (it may be our loss): it waits
    for the experimenter with the other doubtful ones.
    """
    _require_hit(study)
    summary = ReviewSummary()
    try:
        submitted = list(_assignments(client, study.mturk_hit_id, ["Submitted"]))
    except (ClientError, BotoCoreError) as exc:
        raise _fail(study, "listing the assignments", exc) from exc
    workers = {a["WorkerId"] for a in submitted}
    participants = {
        p.worker_id: p
        for p in with_answer_counts(Participant.objects.filter(study=study, worker_id__in=workers))
    }
    for a in submitted:
        code = _answer_code(a.get("Answer", ""))
        p = participants.get(a["WorkerId"])
        row = {"WorkerId": a["WorkerId"], "AssignmentId": a["AssignmentId"], "code": code}
        verdict = mturk_row_verdict(study, row, "code", participants)
        kind = "approve" if verdict.approve else "review" if verdict.review else "reject"
        reason = verdict.reason
        if p is None:
            kind, reason = "review", "We have no record of this worker: it may be our loss, decide by hand."
        sub, created = PlatformSubmission.objects.get_or_create(
            study=study,
            platform=Study.Platform.MTURK,
            assignment_id=a["AssignmentId"],
            defaults={
                "participant": p,
                "worker_id": a["WorkerId"],
                "code": code,
                "platform_status": a.get("AssignmentStatus", "Submitted"),
                "verdict": kind,
                "reason": reason[:200],
                "submitted_at": a.get("SubmitTime"),
            },
        )
        if sub.decision != PlatformSubmission.Decision.PENDING:
            summary.already_seen += 1
            continue
        if sub.verdict != PlatformSubmission.Verdict.APPROVE:
            summary.to_review += 1
            continue
        try:
            submission_approve(submission=sub, client=client)
            summary.approved += 1
        except ServiceError as exc:
            summary.errors.append(exc.message)
    if not summary.errors:
        _ok(study)
    return summary


def _decide(submission: PlatformSubmission, decision: str, call, what: str) -> PlatformSubmission:
    if submission.decision not in (PlatformSubmission.Decision.PENDING,):
        raise ServiceError(f"Assignment {submission.assignment_id} is already {submission.decision}.")
    try:
        call()
    except (ClientError, BotoCoreError) as exc:
        error = _fail(submission.study, f"{what} assignment {submission.assignment_id}", exc)
        PlatformSubmission.objects.filter(pk=submission.pk).update(error=error.message[:2000])
        submission.error = error.message
        raise error from exc
    submission.decision = decision
    submission.decided_at = timezone.now()
    submission.error = ""
    submission.save(update_fields=["decision", "decided_at", "error"])
    return submission


def submission_approve(*, submission: PlatformSubmission, client: Any) -> PlatformSubmission:
    """Approve a submitted assignment on MTurk and record it."""
    return _decide(
        submission,
        PlatformSubmission.Decision.APPROVED,
        lambda: client.approve_assignment(
            AssignmentId=submission.assignment_id, RequesterFeedback="Thank you for taking part."
        ),
        "approving",
    )


def submission_reject(*, submission: PlatformSubmission, client: Any, reason: str = "") -> PlatformSubmission:
    """Reject a submitted assignment on MTurk with the reason the worker sees."""
    feedback = (reason or submission.reason or "The submission did not meet the study's criteria.")[:1024]
    return _decide(
        submission,
        PlatformSubmission.Decision.REJECTED,
        lambda: client.reject_assignment(AssignmentId=submission.assignment_id, RequesterFeedback=feedback),
        "rejecting",
    )


@dataclass(frozen=True)
class SyncSummary:
    hit_status: str
    expired: bool
    pending: int
    available: int
    completed: int
    freed: int
    excluded_workers: int


def mturk_sync(*, study: Study, client: Any) -> SyncSummary:
    """Read the HIT's state; free the slots of assignments no longer being worked on.

    An active participant of the HIT holds a slot. Their assignment is over (returned,
    abandoned or expired) when MTurk counts no assignment pending, or when the HIT's
    assignment duration has passed since they started: either way they can no longer
    submit, so they are marked abandoned (they resume if they come back).
    """
    _require_hit(study)
    try:
        hit = client.get_hit(HITId=study.mturk_hit_id)["HIT"]
    except (ClientError, BotoCoreError) as exc:
        raise _fail(study, "reading the HIT", exc) from exc
    now = timezone.now()
    expiration = hit.get("Expiration")
    expired = bool(expiration and expiration <= now)
    status = "Expired" if expired and hit.get("HITStatus") == "Assignable" else hit.get("HITStatus", "")
    pending = int(hit.get("NumberOfAssignmentsPending", 0))
    active = Participant.objects.filter(
        study=study, status=Participant.Status.ACTIVE, hit_id=study.mturk_hit_id
    ).exclude(worker_id="")
    if pending > 0:
        cutoff = now - timedelta(seconds=int(hit.get("AssignmentDurationInSeconds", 0)))
        active = active.filter(started_at__lt=cutoff)
    freed = active.update(status=Participant.Status.ABANDONED)
    excluded = mturk_exclusion_sync(study=study, client=client)
    Study.objects.filter(pk=study.pk).update(mturk_hit_status=status, recruitment_error="")
    study.mturk_hit_status, study.recruitment_error = status, ""
    return SyncSummary(
        status,
        expired,
        pending,
        int(hit.get("NumberOfAssignmentsAvailable", 0)),
        int(hit.get("NumberOfAssignmentsCompleted", 0)),
        freed,
        excluded,
    )


def bonus_create(*, participant: Participant, amount: Decimal | str, reason: str, rule: str) -> BonusPayment:
    """Record a bonus to pay (once per participant and rule: the same rule never makes a second one)."""
    try:
        amount = Decimal(str(amount)).quantize(Decimal("0.01"))
    except InvalidOperation:
        raise ServiceError(f"`amount` must be an amount in USD, got {amount!r}.") from None
    if amount < MIN_REWARD:
        raise ServiceError(f"`amount` must be at least ${MIN_REWARD}, got ${amount}.")
    if not participant.worker_id or not participant.assignment_id:
        raise ServiceError(f"Participant {participant.pk} has no MTurk worker and assignment to pay.")
    if not reason.strip():
        raise ServiceError("`reason` must say why the bonus is paid (the worker sees it).")
    return BonusPayment.record(
        participant=participant, platform=Study.Platform.MTURK, rule=rule, amount=amount, reason=reason
    )


def bonuses_for_gold_passed(*, study: Study, amount: Decimal | str, reason: str) -> list[BonusPayment]:
    """Record a bonus for every completed participant who passed all their catch trials."""
    out = []
    completed = Participant.objects.filter(
        study=study, status=Participant.Status.COMPLETED, is_pilot=False
    ).exclude(worker_id="")
    for p in completed:
        failed, total = participant_gold_failures(p)
        if total and not failed:
            out.append(bonus_create(participant=p, amount=amount, reason=reason, rule="gold-passed"))
    return out


def bonus_pay(*, payment: BonusPayment, client: Any) -> BonusPayment:
    """Send a recorded bonus; its ``request_token`` makes every retry the same payment.

    botocore retries transient failures with the same token; MTurk refuses a token it has
    already paid, so a payment whose earlier attempt's outcome was lost is checked against
    MTurk's list of bonuses of the assignment before being marked failed.
    """
    if payment.status == BonusPayment.Status.PAID:
        return payment
    p = payment.participant
    try:
        client.send_bonus(
            WorkerId=p.worker_id,
            BonusAmount=f"{payment.amount:.2f}",
            AssignmentId=p.assignment_id,
            Reason=payment.reason,
            UniqueRequestToken=payment.request_token,
        )
    except (ClientError, BotoCoreError) as exc:
        if not _bonus_already_paid(payment, client):
            error = _fail(payment.study, f"paying bonus {payment.pk}", exc)
            payment.status, payment.error = BonusPayment.Status.FAILED, error.message[:2000]
            payment.save(update_fields=["status", "error"])
            raise error from exc
    payment.status, payment.error, payment.paid_at = BonusPayment.Status.PAID, "", timezone.now()
    payment.save(update_fields=["status", "error", "paid_at"])
    return payment


def _bonus_already_paid(payment: BonusPayment, client: Any) -> bool:
    try:
        pages = client.get_paginator("list_bonus_payments").paginate(
            AssignmentId=payment.participant.assignment_id, PaginationConfig={"PageSize": 100}
        )
        paid = [b for page in pages for b in page["BonusPayments"]]
    except (ClientError, BotoCoreError):
        return False
    return any(
        Decimal(b["BonusAmount"]) == payment.amount and b.get("Reason", "") == payment.reason for b in paid
    )
