"""Reads: the tidy response export and study progress, from the ORM into plain rows."""

from __future__ import annotations

import csv
from collections.abc import Iterator
from typing import IO

from django.db.models import Count, Q

from analysis.io import REQUIRED_COLUMNS
from studies.models import Participant, Response, Study

__all__ = ["EXPORT_COLUMNS", "response_rows", "write_responses_csv", "responses_frame", "study_progress"]

# The export is the analysis library's input: its columns are defined there once, plus the
# platform's quality flags.
EXPORT_COLUMNS = [*REQUIRED_COLUMNS, "too_fast", "participant_status"]


def response_rows(
    *, study: Study, include_excluded: bool = True, completed_only: bool = False
) -> Iterator[dict]:
    """Yield one dict per response of ``study`` (one query, streamed)."""
    qs = (
        Response.objects.filter(participant__study=study)
        .select_related("participant__group", "clip")
        .order_by("participant_id", "position")
    )
    if not include_excluded:
        qs = qs.exclude(participant__status=Participant.Status.EXCLUDED)
    if completed_only:
        qs = qs.filter(participant__status=Participant.Status.COMPLETED)
    for r in qs.iterator(chunk_size=2000):
        p = r.participant
        yield {
            "study": study.slug,
            "group": p.group.name,
            "participant": p.external_id or f"p{p.pk}",
            "age": p.age,
            "gender": p.gender,
            "clip": r.clip.name,
            "intended_emotion": r.clip.intended_emotion,
            "source": r.clip.source,
            "representation": r.clip.representation,
            "repetition": r.repetition,
            "position": r.position,
            "chosen_emotion": r.chosen_emotion,
            "correct": int(r.chosen_emotion == r.clip.intended_emotion),
            "valence": r.valence,
            "arousal": r.arousal,
            "response_ms": r.response_ms,
            "watched_to_end": int(r.watched_to_end),
            "too_fast": int(r.too_fast),
            "participant_status": p.status,
            "served_at": r.served_at.isoformat() if r.served_at else "",
            "answered_at": r.answered_at.isoformat(),
        }


def write_responses_csv(out: IO[str], *, study: Study, include_excluded: bool = True) -> int:
    """Write the tidy export to a text stream; return the number of rows."""
    writer = csv.DictWriter(out, fieldnames=EXPORT_COLUMNS)
    writer.writeheader()
    n = 0
    for row in response_rows(study=study, include_excluded=include_excluded):
        writer.writerow(row)
        n += 1
    return n


def responses_frame(*, study: Study, include_excluded: bool = False, completed_only: bool = False):
    """Return the tidy export as a pandas DataFrame (the analysis library's input)."""
    import pandas as pd

    rows = response_rows(study=study, include_excluded=include_excluded, completed_only=completed_only)
    return pd.DataFrame(list(rows), columns=EXPORT_COLUMNS)


def study_progress(*, study: Study) -> list[dict]:
    """Return per group: started, active, completed, abandoned, excluded, target, clips."""
    status = Participant.Status
    rows = study.groups.annotate(
        started=Count("participants", distinct=True),
        active=Count("participants", filter=Q(participants__status=status.ACTIVE), distinct=True),
        completed=Count("participants", filter=Q(participants__status=status.COMPLETED), distinct=True),
        abandoned=Count("participants", filter=Q(participants__status=status.ABANDONED), distinct=True),
        excluded=Count("participants", filter=Q(participants__status=status.EXCLUDED), distinct=True),
        n_clips=Count("clips", distinct=True),
    )
    return [
        {
            "group": g.name,
            "open": g.is_open,
            "started": g.started,
            "active": g.active,
            "completed": g.completed,
            "abandoned": g.abandoned,
            "excluded": g.excluded,
            "target": study.target_per_group,
            "clips": g.n_clips,
        }
        for g in rows
    ]
