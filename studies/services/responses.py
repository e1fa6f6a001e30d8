"""Storing a participant's answer to a trial."""

from __future__ import annotations

from django.conf import settings
from django.db import IntegrityError, transaction
from django.utils import timezone

from studies.clients import browser_family
from studies.forms import ResponseForm
from studies.models import Participant, Response, Study, Trial
from studies.quality import answer_is_too_early, answer_is_too_fast
from studies.services import ServiceError
from studies.viewing import VIEWING_FIELDS, viewing_fields

__all__ = ["response_submit", "response_as_dict", "viewing_fields", "VIEWING_FIELDS", "STUDY_CLOSED"]

STUDY_CLOSED = "This study has closed, so it takes no more answers. Your answers so far are kept."

_TYPES = {"emotion": str, "valence": int, "arousal": int, "response_ms": int, "watched_to_end": bool}


def _check_types(data: object) -> dict:
    if not isinstance(data, dict):
        raise ServiceError("The body must be a JSON object.", code="bad_body")
    for key, kind in _TYPES.items():
        if key not in data:
            raise ServiceError(f"`{key}` is required.", code="missing_field")
        value = data[key]
        ok = isinstance(value, kind) and (kind is bool or not isinstance(value, bool))
        if not ok:
            raise ServiceError(f"`{key}` must be a JSON {kind.__name__}.", code="bad_type")
    return data


def response_as_dict(response: Response) -> dict:
    return {
        "id": response.pk,
        "trial": response.trial_id,
        "clip": response.clip_id,
        "position": response.position,
        "repetition": response.repetition,
        "emotion": response.chosen_emotion,
        "valence": response.valence,
        "arousal": response.arousal,
        "response_ms": response.response_ms,
        "watched_to_end": response.watched_to_end,
        "too_fast": response.too_fast,
        "served_at": response.served_at.isoformat() if response.served_at else None,
        "answered_at": response.answered_at.isoformat(),
    }


def _repeat_of(existing: Response, data: dict) -> tuple[Response, bool]:
    """A second submission to an answered trial: the stored response if it is the same answer."""
    if (existing.chosen_emotion, existing.valence, existing.arousal) == (
        data["emotion"],
        data["valence"],
        data["arousal"],
    ):
        return existing, False
    raise ServiceError("This trial was already answered differently.", code="answered")


def response_submit(*, participant: Participant, trial_id: int, data: object) -> tuple[Response, bool]:
    """Validate and store the answer to the participant's current trial.

    Returns ``(response, created)``. Submitting the same answer again returns the stored
    response unchanged; a different answer to an answered trial is refused. The
    participant row is locked so two tabs submitting at once store one response; the
    database's unique constraints still decide if a writer that skips the lock got there first.
    """
    try:
        return _submit_locked(participant=participant, trial_id=trial_id, data=data)
    except IntegrityError:
        existing = Response.objects.filter(participant=participant, trial_id=trial_id).first()
        if existing is None:
            raise
        return _repeat_of(existing, _check_types(data))


@transaction.atomic
def _submit_locked(*, participant: Participant, trial_id: int, data: object) -> tuple[Response, bool]:
    # Five statements in all (lock, plan, insert, activity, commit): this runs once per
    # answer of every participant, so the plan (tens of rows, with answers and clips) is
    # read in one query that gives the trial, its answer and the current trial together.
    row = (
        # Only the participant's row: a plain FOR UPDATE would lock the joined study and
        # group rows too, serialising every answer of a study and deadlocking with enrolment.
        Participant.objects.select_for_update(of=("self",))
        .filter(pk=participant.pk)
        .values_list("status", "study__status", "group__is_open")
        .first()
    )
    status, study_status, group_open = row if row is not None else (None, None, None)
    plan = list(
        Trial.objects.select_related("clip", "response").filter(participant=participant).order_by("position")
    )
    trial = next((t for t in plan if t.pk == trial_id), None)
    if status is None or trial is None:
        raise ServiceError("No such trial for this participant.", code="not_found")
    existing = getattr(trial, "response", None)
    data = _check_types(data)
    if existing is not None:
        return _repeat_of(existing, data)
    if status not in (Participant.Status.ACTIVE, Participant.Status.ABANDONED):
        raise ServiceError(f"This session is {status}.", code="not_active")
    if study_status != Study.Status.LIVE or not group_open:
        raise ServiceError(STUDY_CLOSED, code="closed")
    viewing = viewing_fields(data)
    form = ResponseForm(data, study=participant.study)
    if not form.is_valid():
        field, errors = next(iter(form.errors.items()))
        raise ServiceError(f"`{field}`: {' '.join(errors)}", code="invalid")
    if not form.cleaned_data["watched_to_end"]:
        raise ServiceError("The clip must be watched to the end before answering.", code="not_watched")
    current = next((t for t in plan if not hasattr(t, "response")), None)
    if current is None or current.pk != trial.pk:
        raise ServiceError("This is not the current trial.", code="not_current")
    if trial.served_at is None:
        raise ServiceError("This trial has not been served yet.", code="not_served")
    now = timezone.now()
    elapsed = (now - trial.served_at).total_seconds()
    if answer_is_too_early(elapsed, trial.clip.duration_s, tolerance_s=settings.KINOPSIS_ANSWER_TOLERANCE_S):
        raise ServiceError(
            f"This answer came {elapsed:.1f} s after the clip was served; the clip lasts "
            f"{trial.clip.duration_s:.1f} s. Watch it to the end, then answer.",
            code="too_early",
        )
    response = Response.objects.create(
        trial=trial,
        participant=participant,
        clip=trial.clip,
        repetition=trial.repetition,
        position=trial.position,
        chosen_emotion=form.cleaned_data["emotion"],
        valence=form.cleaned_data["valence"],
        arousal=form.cleaned_data["arousal"],
        response_ms=form.cleaned_data["response_ms"],
        watched_to_end=True,
        too_fast=answer_is_too_fast(elapsed, trial.clip.duration_s),
        gold_passed=(form.cleaned_data["emotion"] == trial.clip.expected_answer)
        if trial.clip.is_gold
        else None,
        browser=browser_family(participant.user_agent),
        **viewing,
        served_at=trial.served_at,
        answered_at=now,
    )
    Participant.objects.filter(pk=participant.pk).update(
        last_activity_at=now, status=Participant.Status.ACTIVE
    )
    return response, True
