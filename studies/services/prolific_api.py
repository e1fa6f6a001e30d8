"""Recruitment on Prolific through its public REST API (``requests``).

Create the study as a draft (external URL with Prolific's ``{{%PROLIFIC_PID%}}``,
``{{%STUDY_ID%}}`` and ``{{%SESSION_ID%}}``, the completion code, places, reward and the
time estimate), keep earlier participants of exclusive studies out through a participant
group on the study's block list, review the submissions (all pages) against the server's
record, approve / reject / request a return, and pay bonuses through the bulk bonus
endpoint, the bulk id recorded before paying so a retry never pays twice.

``KINOPSIS_PROLIFIC_TOKEN`` holds the API token (never stored in the database) and
``KINOPSIS_PROLIFIC_API_URL`` the base URL (a test double stands in there). 429 (with its
``Retry-After``) and 502/503/504 are retried by urllib3's ``Retry``; a call that still fails
leaves the study as it was with the reason in ``Study.recruitment_error``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from typing import Any

import requests
from django.utils import timezone
from requests.adapters import HTTPAdapter
from urllib3.util.retry import Retry

from studies.models import BonusPayment, Participant, PlatformSubmission, Study
from studies.services import ServiceError
from studies.services.mturk_api import study_time_estimate_s
from studies.services.participants import participant_gold_failures, with_answer_counts
from studies.services.prolific import prolific_row_verdict  # the CSV review's rules
from studies.services.studies import study_missing_clips

__all__ = [
    "DEFAULT_API_URL",
    "MIN_HOURLY_REWARD",
    "ENDED",
    "ProlificClient",
    "prolific_client",
    "prolific_publish",
    "ProlificReview",
    "prolific_review",
    "prolific_submission_decide",
    "prolific_bonus_record",
    "prolific_bonus_gold_passed",
    "prolific_bonuses_pay",
]

DEFAULT_API_URL = "https://api.prolific.com"
MIN_HOURLY_REWARD = Decimal("6.00")  # Prolific's minimum pay per hour (in the study's currency)
ENDED = {"RETURNED", "TIMED-OUT", "TIMED_OUT", "REJECTED"}  # never approved; slot freed


class ProlificClient:
    """A thin HTTP client of Prolific's API: auth header, retries, errors as ServiceError."""

    def __init__(self, *, token: str, base_url: str, attempts: int = 4, backoff: float = 0.5) -> None:
        self.base_url = base_url.rstrip("/")
        self.session = requests.Session()
        self.session.headers.update({"Authorization": f"Token {token}", "Accept": "application/json"})
        retry = Retry(
            total=attempts - 1,
            connect=attempts - 1,
            read=0,
            status=attempts - 1,
            status_forcelist=(429, 502, 503, 504),
            allowed_methods=frozenset({"GET", "POST", "PATCH"}),
            respect_retry_after_header=True,
            backoff_factor=backoff,
            raise_on_status=False,
        )
        self.session.mount("http://", HTTPAdapter(max_retries=retry))
        self.session.mount("https://", HTTPAdapter(max_retries=retry))

    def call(self, method: str, path: str, *, json: Any = None) -> dict:
        """Send one request; return the JSON body, or raise ServiceError with Prolific's reason."""
        url = path if path.startswith("http") else f"{self.base_url}{path}"
        try:
            r = self.session.request(method, url, json=json, timeout=(10, 30))
        except requests.RequestException as exc:
            raise ServiceError(
                f"cannot reach Prolific ({type(exc).__name__})", code="platform_error"
            ) from exc
        if r.status_code >= 400:
            try:
                err = r.json().get("error", {})
                detail = err.get("detail") if isinstance(err, dict) else err
            except ValueError:
                detail = r.text[:200]
            raise ServiceError(f"HTTP {r.status_code}: {detail or r.reason}", code="platform_error")
        return r.json() if r.content else {}

    def pages(self, path: str) -> Iterator[dict]:
        """Every result of a paginated list, following ``_links.next.href``."""
        url: str | None = path
        while url:
            page = self.call("GET", url)
            yield from page.get("results", [])
            url = ((page.get("_links") or {}).get("next") or {}).get("href")


def prolific_client() -> ProlificClient:
    """The client from ``KINOPSIS_PROLIFIC_TOKEN`` and ``KINOPSIS_PROLIFIC_API_URL``."""
    token = os.environ.get("KINOPSIS_PROLIFIC_TOKEN", "")
    if not token:
        raise ServiceError(
            "No Prolific token: set KINOPSIS_PROLIFIC_TOKEN to an API token.", code="no_credentials"
        )
    return ProlificClient(
        token=token, base_url=os.environ.get("KINOPSIS_PROLIFIC_API_URL") or DEFAULT_API_URL
    )


def _fail(study: Study, what: str, exc: ServiceError) -> ServiceError:
    message = f"Prolific {what} failed: {exc.message}"[:2000]
    Study.objects.filter(pk=study.pk).update(recruitment_error=message)
    study.recruitment_error = message
    return ServiceError(message, code="platform_error")


def _check_publish(study: Study, *, reward: Decimal, places: int, public_url: str, minutes: int) -> None:
    if study.platform != Study.Platform.PROLIFIC:
        raise ServiceError(f"The study's platform is {study.get_platform_display()}, not Prolific.")
    if study.status != Study.Status.LIVE:
        raise ServiceError(f"The study is {study.get_status_display().lower()}: launch it before publishing.")
    problems = study_missing_clips(study=study)
    if problems:
        raise ServiceError("Cannot publish: " + "; ".join(problems) + ".", code="not_ready")
    if study.prolific_api_study_id:
        raise ServiceError(f"The study is already on Prolific as {study.prolific_api_study_id}.")
    if not study.prolific_completion_code:
        raise ServiceError("Set the study's Prolific completion code first.")
    hourly = (reward * 60 / minutes).quantize(Decimal("0.01"))
    if hourly < MIN_HOURLY_REWARD:
        raise ServiceError(
            f"`reward` {reward} for about {minutes} minutes is {hourly} an hour, below Prolific's minimum "
            f"of {MIN_HOURLY_REWARD}."
        )
    if not 1 <= places <= 100_000:
        raise ServiceError(f"`places` must be from 1 to 100000, got {places}.")
    if not public_url.startswith("https://"):
        raise ServiceError(f"`public_url` must be an https:// address, got {public_url!r}.")


def prolific_publish(
    *, study: Study, client: ProlificClient, reward: Decimal | str, places: int, public_url: str
) -> str:
    """Create the study's draft on Prolific (block list of exclusive studies' participants); return its id."""
    try:
        reward = Decimal(str(reward)).quantize(Decimal("0.01"))
    except InvalidOperation:
        raise ServiceError(f"`reward` must be an amount, got {reward!r}.") from None
    minutes = math.ceil(study_time_estimate_s(study=study) / 60)
    base = (public_url or "").rstrip("/")
    _check_publish(study, reward=reward, places=places, public_url=base, minutes=minutes)
    earlier = sorted(
        set(
            Participant.objects.filter(study__in=study.exclusive_with.all())
            .exclude(prolific_pid="")
            .values_list("prolific_pid", flat=True)
        )
    )
    filters = []
    try:
        if earlier:
            if not study.prolific_blocklist_group_id:
                group = client.call(
                    "POST", "/api/v1/participant-groups/", json={"name": f"kinopsis {study.slug} block"}
                )
                study.prolific_blocklist_group_id = group["id"]
                Study.objects.filter(pk=study.pk).update(prolific_blocklist_group_id=group["id"])
            client.call(
                "POST",
                f"/api/v1/participant-groups/{study.prolific_blocklist_group_id}/participants/",
                json={"participant_ids": earlier},
            )
            filters.append(
                {
                    "filter_id": "participant_group_blocklist",
                    "selected_values": [study.prolific_blocklist_group_id],
                }
            )
        url = (
            f"{base}/s/{study.slug}/?PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}"
            "&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
        )
        draft = client.call(
            "POST",
            "/api/v1/studies/",
            json={
                "name": study.title,
                "internal_name": f"kinopsis:{study.slug}",
                "description": "Watch short clips of body movement and say which emotion each shows.",
                "external_study_url": url,
                "prolific_id_option": "url_parameters",
                "completion_codes": [
                    {
                        "code": study.prolific_completion_code,
                        "code_type": "COMPLETED",
                        "actions": [{"action": "MANUALLY_REVIEW"}],
                    }
                ],
                "total_available_places": places,
                "estimated_completion_time": minutes,
                "reward": int(reward * 100),  # in the smallest unit of the currency
                "device_compatibility": ["desktop"],
                "filters": filters,
            },
        )
    except ServiceError as exc:
        raise _fail(study, "creating the draft", exc) from exc
    Study.objects.filter(pk=study.pk).update(prolific_api_study_id=draft["id"], recruitment_error="")
    study.refresh_from_db()
    return draft["id"]


@dataclass
class ProlificReview:
    approved: int = 0
    to_review: int = 0
    freed: int = 0
    errors: list[str] = field(default_factory=list)


def prolific_review(*, study: Study, client: ProlificClient) -> ProlificReview:
    """Verify every submission (all pages); approve valid ones, list the rest; free ended ones' slots."""
    if not study.prolific_api_study_id:
        raise ServiceError("The study is not on Prolific: publish it first.")
    try:
        subs = list(client.pages(f"/api/v1/studies/{study.prolific_api_study_id}/submissions/"))
    except ServiceError as exc:
        raise _fail(study, "listing the submissions", exc) from exc
    summary = ProlificReview()
    pids = {s["participant_id"] for s in subs}
    people = {
        p.prolific_pid: p
        for p in with_answer_counts(Participant.objects.filter(study=study, prolific_pid__in=pids))
    }
    for s in subs:
        status, p = s.get("status", ""), people.get(s["participant_id"])
        if status.upper() in ENDED:
            if p is not None and p.status == Participant.Status.ACTIVE:
                Participant.objects.filter(pk=p.pk).update(status=Participant.Status.ABANDONED)
                summary.freed += 1
            PlatformSubmission.objects.update_or_create(
                study=study,
                platform=Study.Platform.PROLIFIC,
                assignment_id=s["id"],
                defaults={
                    "participant": p,
                    "worker_id": s["participant_id"],
                    "platform_status": status,
                    "verdict": PlatformSubmission.Verdict.REJECT,
                    "reason": f"Prolific reports the submission as {status}.",
                    "decision": PlatformSubmission.Decision.ENDED,
                },
            )
            continue
        if status != "AWAITING REVIEW":
            continue  # active (still working), or decided on Prolific already
        verdict = prolific_row_verdict(study, s["participant_id"], status, p)
        sub, _ = PlatformSubmission.objects.get_or_create(
            study=study,
            platform=Study.Platform.PROLIFIC,
            assignment_id=s["id"],
            defaults={
                "participant": p,
                "worker_id": s["participant_id"],
                "code": (s.get("study_code") or "")[:80],
                "platform_status": status,
                "verdict": verdict.verdict,
                "reason": verdict.reason[:200],
            },
        )
        if sub.decision != PlatformSubmission.Decision.PENDING:
            continue
        if sub.verdict != PlatformSubmission.Verdict.APPROVE:
            summary.to_review += 1
            continue
        try:
            prolific_submission_decide(submission=sub, client=client, action="APPROVE")
            summary.approved += 1
        except ServiceError as exc:
            summary.errors.append(exc.message)
    return summary


def prolific_submission_decide(
    *, submission: PlatformSubmission, client: ProlificClient, action: str, message: str = ""
) -> PlatformSubmission:
    """``APPROVE``, ``REJECT`` (with ``message``) or ``RETURN`` (ask the participant to return it)."""
    if submission.decision != PlatformSubmission.Decision.PENDING:
        raise ServiceError(f"Submission {submission.assignment_id} is already {submission.decision}.")
    reason = (message or submission.reason or "The submission did not meet the study's criteria.")[:500]
    try:
        if action == "RETURN":
            client.call(
                "POST",
                f"/api/v1/submissions/{submission.assignment_id}/request-return/",
                json={"request_return_reasons": [reason]},
            )
        elif action in ("APPROVE", "REJECT"):
            body = {"action": action}
            if action == "REJECT":
                body |= {"message": reason.ljust(100, " ")[:500], "rejection_category": "OTHER"}
            client.call("POST", f"/api/v1/submissions/{submission.assignment_id}/transition/", json=body)
        else:
            raise ValueError(f"`action` must be APPROVE, REJECT or RETURN, got {action!r}")
    except ServiceError as exc:
        error = _fail(submission.study, f"{action.lower()} of {submission.assignment_id}", exc)
        PlatformSubmission.objects.filter(pk=submission.pk).update(error=error.message)
        raise error from exc
    submission.decision = {
        "APPROVE": PlatformSubmission.Decision.APPROVED,
        "REJECT": PlatformSubmission.Decision.REJECTED,
        "RETURN": PlatformSubmission.Decision.ENDED,
    }[action]
    submission.decided_at, submission.error = timezone.now(), ""
    submission.save(update_fields=["decision", "decided_at", "error"])
    return submission


def prolific_bonus_record(
    *, participant: Participant, amount: Decimal | str, reason: str, rule: str
) -> BonusPayment:
    """Record a bonus to pay a Prolific participant (once per participant and rule)."""
    try:
        amount = Decimal(str(amount)).quantize(Decimal("0.01"))
    except InvalidOperation:
        raise ServiceError(f"`amount` must be an amount, got {amount!r}.") from None
    if amount <= 0:
        raise ServiceError(f"`amount` must be positive, got {amount}.")
    if not participant.prolific_pid:
        raise ServiceError(f"Participant {participant.pk} has no Prolific id to pay.")
    return BonusPayment.record(
        participant=participant, platform=Study.Platform.PROLIFIC, rule=rule, amount=amount, reason=reason
    )


def prolific_bonus_gold_passed(
    *, study: Study, client: ProlificClient, amount: Decimal | str, reason: str = "Catch trials passed"
) -> list[BonusPayment]:
    """Record a bonus for every completed participant who passed all catch trials, then pay."""
    completed = Participant.objects.filter(study=study, status=Participant.Status.COMPLETED, is_pilot=False)
    for p in completed.exclude(prolific_pid=""):
        failed, total = participant_gold_failures(p)
        if total and not failed:
            prolific_bonus_record(participant=p, amount=amount, reason=reason, rule="gold-passed")
    return prolific_bonuses_pay(study=study, client=client)


def prolific_bonuses_pay(*, study: Study, client: ProlificClient) -> list[BonusPayment]:
    """Pay the study's recorded, unpaid Prolific bonuses through one bulk bonus.

    The bulk bonus is created and its id stored on the payments before ``pay``: a retry pays
    the recorded bulk id again (Prolific refuses a paid one, which counts as paid) and never
    creates a second bonus for the same payments.
    """
    unpaid = list(
        BonusPayment.objects.select_related("participant")
        .filter(study=study, platform=Study.Platform.PROLIFIC)
        .exclude(status=BonusPayment.Status.PAID)
    )
    fresh = [b for b in unpaid if not b.platform_reference]
    try:
        if fresh:
            csv = "".join(f"{b.participant.prolific_pid},{b.amount:.2f}\n" for b in fresh)
            bulk = client.call(
                "POST",
                "/api/v1/submissions/bonus-payments/",
                json={"study_id": study.prolific_api_study_id, "csv_bonuses": csv},
            )
            BonusPayment.objects.filter(pk__in=[b.pk for b in fresh]).update(platform_reference=bulk["id"])
            for b in fresh:
                b.platform_reference = bulk["id"]
        for ref in sorted({b.platform_reference for b in unpaid}):
            try:
                client.call("POST", f"/api/v1/bulk-bonus-payments/{ref}/pay/")
            except ServiceError as exc:
                if "already" not in exc.message.lower():
                    raise
            BonusPayment.objects.filter(platform_reference=ref).update(
                status=BonusPayment.Status.PAID, error="", paid_at=timezone.now()
            )
    except ServiceError as exc:
        error = _fail(study, "paying the bonuses", exc)
        BonusPayment.objects.filter(pk__in=[b.pk for b in unpaid]).exclude(
            status=BonusPayment.Status.PAID
        ).update(status=BonusPayment.Status.FAILED, error=error.message)
        raise error from exc
    return list(BonusPayment.objects.filter(study=study, platform=Study.Platform.PROLIFIC))
