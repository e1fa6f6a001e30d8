"""The participant JSON API (a contract: the pages, the tests and the crowd simulator use it).

Authentication is the participant's unguessable token in the path, never a cookie, so the
endpoints carry no ambient authority and are exempt from CSRF.
"""

from __future__ import annotations

import json
import re

from django.conf import settings
from django.http import HttpRequest, JsonResponse
from django.views.decorators.csrf import csrf_exempt
from django.views.decorators.http import require_GET, require_POST

from studies.clients import client_address, subnet_of
from studies.links import pilot_token_ok
from studies.media import clip_sources
from studies.models import Participant, Study
from studies.openapi import openapi_schema
from studies.services import ServiceError
from studies.services.participants import (
    NextTrial,
    PlatformIds,
    Visitor,
    hash_ip,
    participant_completion_code,
    participant_enrol,
    participant_next_trial,
)
from studies.services.responses import STUDY_CLOSED, response_as_dict, response_submit

__all__ = [
    "enrol",
    "next_trial",
    "submit",
    "schema",
    "PLATFORM_PARAMS",
    "platform_ids_from_params",
    "enrolment_visitor",
    "STATUS_BY_CODE",
    "http_status",
]

_TOKEN = re.compile(r"[A-Za-z0-9_-]+")
# Platform identifiers as MTurk and Prolific issue them; anything else is not theirs.
_PLATFORM_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")
PLATFORM_PARAMS = {
    "workerId": "worker_id",
    "assignmentId": "assignment_id",
    "hitId": "hit_id",
    "turkSubmitTo": "turk_submit_to",
    "PROLIFIC_PID": "prolific_pid",
    "STUDY_ID": "prolific_study_id",
    "SESSION_ID": "prolific_session_id",
}


# What each ServiceError code means over HTTP: the one place statuses are decided.
STATUS_BY_CODE = {
    # 400: the request itself is wrong (the body, an identifier, an answer)
    "invalid": 400,
    "bad_json": 400,
    "bad_body": 400,
    "bad_type": 400,
    "bad_id": 400,
    "missing_field": 400,
    "missing_platform_id": 400,
    "preview": 400,
    "no_consent": 400,
    "bad_age": 400,
    "bad_gender": 400,
    "screen_unknown": 400,
    "screen_too_small": 400,
    "not_watched": 400,
    "no_credentials": 400,
    # 403: this visitor may not take part
    "excluded_by_other_study": 403,
    # 404
    "not_found": 404,
    # 409: the request is fine but the state of the study or session refuses it
    "not_live": 409,
    "full": 409,
    "closed": 409,
    "not_active": 409,
    "not_current": 409,
    "not_served": 409,
    "too_early": 409,
    "answered": 409,
    "not_ready": 409,
    "not_closed": 409,
    "generating": 409,
    "too_still": 409,
    # 429
    "rate_limited": 429,
    # 502: the recruitment platform failed
    "platform_error": 502,
}


def http_status(code: str) -> int:
    """The HTTP status of a ServiceError ``code`` (400 for a code the table does not list)."""
    return STATUS_BY_CODE.get(code, 400)


def _error(message: str, code: str) -> JsonResponse:
    return JsonResponse({"error": message, "code": code}, status=http_status(code))


def _refused(exc: ServiceError) -> JsonResponse:
    return _error(exc.message, exc.code)


def _json_body(request: HttpRequest) -> dict:
    try:
        data = json.loads(request.body or b"null")
    except (ValueError, UnicodeDecodeError, RecursionError):  # RecursionError: absurdly deep nesting
        raise ServiceError("The body must be valid JSON.", code="bad_json") from None
    if not isinstance(data, dict):
        raise ServiceError("The body must be a JSON object.", code="bad_body")
    return data


def platform_ids_from_params(data: dict) -> PlatformIds:
    """The platform identifiers of a study link or enrolment body, checked.

    Ids are 1-64 letters, digits, ``-`` or ``_`` (what MTurk and Prolific issue);
    ``turkSubmitTo`` is a URL of at most 200 characters (its host is checked on enrolment).
    """
    values = {}
    for key, attr in PLATFORM_PARAMS.items():
        value = data.get(key, "")
        if value is None or value == "":
            values[attr] = ""
            continue
        if key == "turkSubmitTo":
            if not isinstance(value, str) or len(value) > 200 or not value.isprintable():
                raise ServiceError("`turkSubmitTo` must be a URL of at most 200 characters.", code="bad_id")
        elif not isinstance(value, str) or not _PLATFORM_ID.fullmatch(value):
            raise ServiceError(f"`{key}` must be 1 to 64 letters, digits, '-' or '_'.", code="bad_id")
        values[attr] = value.strip()
    if values["assignment_id"] == "ASSIGNMENT_ID_NOT_AVAILABLE":
        raise ServiceError("This is an MTurk preview: accept the HIT to start.", code="preview")
    return PlatformIds(**values)


def _screen(width: object, height: object) -> tuple[int, int] | None:
    """The screen size a page reported, or None when it reported none (or nonsense)."""
    try:
        w, h = int(width), int(height)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return None
    return (w, h) if 0 < w <= 100_000 and 0 < h <= 100_000 else None


def enrolment_visitor(request: HttpRequest, slug: str, data: dict) -> Visitor:
    """What ``participant_enrol`` needs to know of the request besides the answers.

    The per-address and per-subnet (/24, /64) limits count keyed hashes of the client's
    address, never the address; ``pilot`` is a pilot-link token only staff can issue.
    """
    address = client_address(request.META, proxy_hops=settings.KINOPSIS_PROXY_HOPS)
    subnet = subnet_of(address)
    pilot = data.get("pilot")
    return Visitor(
        user_agent=request.META.get("HTTP_USER_AGENT", ""),
        ip_hash=hash_ip(address, secret=settings.SECRET_KEY),
        max_per_ip=settings.KINOPSIS_MAX_ENROL_PER_IP,
        subnet_hash=hash_ip(subnet, secret=settings.SECRET_KEY) if subnet else "",
        max_per_subnet=settings.KINOPSIS_MAX_ENROL_PER_SUBNET,
        screen=_screen(data.get("screen_width"), data.get("screen_height")),
        pilot=isinstance(pilot, str) and pilot_token_ok(pilot, slug),
    )


def trial_payload(next_trial: NextTrial) -> dict:
    trial, clip = next_trial.trial, next_trial.trial.clip
    # Each clip signed once per payload: on S3 every ``.url`` signs anew (work on the hottest
    # endpoint, and a browser cache miss when the same clip comes back under a new signature).
    signed: dict[int, tuple[str, list[dict[str, str]]]] = {}

    def urls_of(c) -> tuple[str, list[dict[str, str]]]:
        if c.pk not in signed:
            url = c.video.url
            signed[c.pk] = (url, clip_sources(c, url=url))
        return signed[c.pk]

    url, sources = urls_of(clip)
    upcoming = [urls_of(t.clip) for t in next_trial.upcoming]
    return {
        "id": trial.pk,
        "clip_url": url,
        "poster_url": clip.poster.url if clip.poster else None,
        "position": trial.position,
        "total": next_trial.total,
        "repetition": trial.repetition,
        "duration_s": clip.duration_s,
        "preload": [u for u, _ in upcoming],
        # Every rendition, H.264 MP4 first (the page's <source> elements, in order).
        "sources": sources,
        "preload_sources": [s for _, s in upcoming],
    }


def done_payload(participant: Participant) -> dict:
    study = participant.study
    code = participant_completion_code(participant)
    if code is None:  # the study's too-fast policy withholds it
        return {"done": True, "completion_code": None, "withheld": True}
    payload = {"done": True, "completion_code": code}
    if participant.prolific_pid and study.prolific_completion_code:
        payload["redirect_url"] = (
            "https://app.prolific.com/submissions/complete?cc=" + study.prolific_completion_code
        )
    if participant.assignment_id and participant.turk_submit_to:
        payload["mturk_submit_url"] = participant.turk_submit_to.rstrip("/") + "/mturk/externalSubmit"
        payload["assignment_id"] = participant.assignment_id
    return payload


@csrf_exempt
@require_POST
def enrol(request: HttpRequest, slug: str) -> JsonResponse:
    study = Study.objects.filter(slug=slug).first()
    if study is None:
        return _error("No such study.", "not_found")
    try:
        data = _json_body(request)
        participant, created = participant_enrol(
            study=study,
            platform_ids=platform_ids_from_params(data),
            consent=data.get("consent"),
            age=data.get("age"),
            gender=data.get("gender") if isinstance(data.get("gender"), str) else "",
            visitor=enrolment_visitor(request, slug, data),
        )
    except ServiceError as exc:
        return _refused(exc)
    n_trials = participant.trials.count()
    return JsonResponse(
        {"token": participant.token, "group": participant.group.name, "n_trials": n_trials},
        status=201 if created else 200,
    )


def _participant(token: str) -> Participant | None:
    if len(token) > 64 or not _TOKEN.fullmatch(token):
        return None
    return Participant.objects.select_related("study", "group").filter(token=token).first()


@require_GET
def next_trial(request: HttpRequest, token: str) -> JsonResponse:
    participant = _participant(token)
    if participant is None:
        return _error("No such participant.", "not_found")
    if participant.status == Participant.Status.EXCLUDED:
        return _error("This session has ended.", "not_active")
    if participant.status != Participant.Status.COMPLETED and (
        not participant.study.is_live or not participant.group.is_open
    ):
        return _error(STUDY_CLOSED, "closed")
    upcoming = participant_next_trial(participant=participant)
    if upcoming is None:
        participant.refresh_from_db()
        return JsonResponse(done_payload(participant))
    return JsonResponse({"trial": trial_payload(upcoming)})


@csrf_exempt
@require_POST
def submit(request: HttpRequest, token: str, trial_id: int) -> JsonResponse:
    participant = _participant(token)
    if participant is None or trial_id > 2**62:
        return _error("No such participant or trial.", "not_found")
    try:
        data = _json_body(request)
        response, created = response_submit(participant=participant, trial_id=trial_id, data=data)
    except ServiceError as exc:
        return _refused(exc)
    return JsonResponse(response_as_dict(response), status=201 if created else 200)


@require_GET
def schema(request: HttpRequest) -> JsonResponse:
    return JsonResponse(openapi_schema())
