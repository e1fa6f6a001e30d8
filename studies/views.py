"""Participant pages: landing, consent and demographics, the trial page, completion.

Thin views: every decision (who may enrol, resume, which trial is next, the code) is taken
by ``studies.services``; the trial page itself is driven by the JSON API in ``studies.api``.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from django.conf import settings
from django.http import HttpRequest, HttpResponse, HttpResponseRedirect
from django.shortcuts import get_object_or_404, redirect, render
from django.urls import reverse
from django.views.decorators.http import require_GET, require_POST

from studies.api import PLATFORM_PARAMS, done_payload, enrolment_ip_hash, platform_ids_from_params
from studies.forms import EnrolForm
from studies.models import Participant, Study
from studies.services import ServiceError
from studies.services.participants import (
    PlatformIds,
    participant_admission,
    participant_enrol,
)

__all__ = ["home", "landing", "start", "session", "done"]

MTURK_PREVIEW = "ASSIGNMENT_ID_NOT_AVAILABLE"
NOT_LIVE = "This study is not accepting participants."


def _platform_params(source) -> dict[str, str]:
    """The recruitment platform's parameters present in ``source`` (GET or POST data)."""
    return {key: source[key] for key in PLATFORM_PARAMS if source.get(key)}


def _refusal(request: HttpRequest, study: Study | None, error: ServiceError) -> HttpResponse:
    return render(request, "studies/refused.html",
                  {"study": study, "message": error.message, "code": error.code},
                  status=error.status)


def _probe_returning(
    study: Study, platform_ids: PlatformIds
) -> tuple[Participant | None, ServiceError | None]:
    """Ask the admission service whether this visitor resumes, is refused, or may enrol."""
    try:
        return participant_admission(study=study, platform_ids=platform_ids), None
    except ServiceError as exc:
        return None, exc


def _ranges(study: Study) -> dict[str, list[int]]:
    return {
        "valence": list(range(study.valence_min, study.valence_max + 1)),
        "arousal": list(range(study.arousal_min, study.arousal_max + 1)),
    }


@require_GET
def home(request: HttpRequest) -> HttpResponse:
    return render(request, "studies/home.html")


def _landing_page(request: HttpRequest, study: Study, params: dict[str, str], form: EnrolForm,
                  *, error: str = "", status: int = 200) -> HttpResponse:
    return render(request, "studies/landing.html", {
        "study": study, "params": params, "form": form, "error": error,
        "preview": params.get("assignmentId") == MTURK_PREVIEW,
    }, status=status)


@require_GET
def landing(request: HttpRequest, slug: str) -> HttpResponse:
    """Describe the study; offer consent and demographics unless previewing or refused."""
    study = get_object_or_404(Study, slug=slug)
    params = _platform_params(request.GET)
    try:
        platform_ids = platform_ids_from_params(params)
    except ServiceError as exc:
        if exc.code != "preview":
            return _refusal(request, study, exc)
        if not study.is_live:
            return _refusal(request, study, ServiceError(NOT_LIVE, status=409, code="not_live"))
        return _landing_page(request, study, params, EnrolForm())
    participant, refusal = _probe_returning(study, platform_ids)
    if participant is not None:
        return redirect("studies:session", token=participant.token)
    if refusal is not None:
        return _refusal(request, study, refusal)
    return _landing_page(request, study, params, EnrolForm())


@require_POST
def start(request: HttpRequest, slug: str) -> HttpResponse:
    """Enrol from the consent form, then go to the trial page."""
    study = get_object_or_404(Study, slug=slug)
    params = _platform_params(request.POST)
    form = EnrolForm(request.POST)
    try:
        platform_ids = platform_ids_from_params(params)
    except ServiceError as exc:
        if exc.code == "preview":
            return _landing_page(request, study, params, form, error=exc.message, status=400)
        return _refusal(request, study, exc)
    if not form.is_valid():
        return _landing_page(request, study, params, form, status=400)
    try:
        participant, _created = participant_enrol(
            study=study, platform_ids=platform_ids, consent=form.cleaned_data["consent"],
            age=form.cleaned_data["age"], gender=form.cleaned_data["gender"],
            user_agent=request.META.get("HTTP_USER_AGENT", ""),
            ip_hash=enrolment_ip_hash(request),
            max_per_ip=settings.KINOPSIS_MAX_ENROL_PER_IP,
        )
    except ServiceError as exc:
        if exc.status == 400:  # an answer the service refuses: show it on the form
            return _landing_page(request, study, params, form, error=exc.message, status=400)
        return _refusal(request, study, exc)
    return redirect("studies:session", token=participant.token)


def _participant_or_404(token: str) -> Participant:
    return get_object_or_404(Participant.objects.select_related("study"), token=token[:64])


@require_GET
def session(request: HttpRequest, token: str) -> HttpResponse:
    """The trial page; its script fetches and submits trials through the JSON API."""
    participant = _participant_or_404(token)
    study = participant.study
    submit_base = reverse("api-submit", args=[participant.token, 0])[: -len("0")]
    config = {
        "nextUrl": reverse("api-next", args=[participant.token]),
        "submitBase": submit_base,
        "doneUrl": reverse("studies:done", args=[participant.token]),
    }
    return render(request, "studies/session.html", {
        "study": study, "participant": participant, "config": config,
        "returning": participant.responses.exists(), "ranges": _ranges(study),
    })


def _safe_http_url(url: str) -> str:
    """``url`` if it is http(s), else '' (a crafted turkSubmitTo must not become javascript:)."""
    return url if urlsplit(url).scheme in ("http", "https") else ""


@require_GET
def done(request: HttpRequest, token: str) -> HttpResponse:
    """The completion page: the code, and the hand-back to MTurk or Prolific."""
    participant = _participant_or_404(token)
    if participant.status != Participant.Status.COMPLETED:
        # The trial page completes the session when the API reports no trial left.
        return HttpResponseRedirect(reverse("studies:session", args=[participant.token]))
    payload = done_payload(participant)
    return render(request, "studies/done.html", {
        "study": participant.study, "participant": participant,
        "code": payload["completion_code"],
        "redirect_url": _safe_http_url(payload.get("redirect_url", "")),
        "mturk_submit_url": _safe_http_url(payload.get("mturk_submit_url", "")),
        "assignment_id": payload.get("assignment_id", ""),
    })
