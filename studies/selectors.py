"""Reads: the tidy response export and study progress, from the ORM into plain rows."""

from __future__ import annotations

import csv
from collections.abc import Iterable, Iterator
from datetime import datetime
from typing import IO

import numpy as np
from django.db.models import Count, Q
from django.urls import reverse

from analysis.schema import REQUIRED_COLUMNS
from analysis.spreadsheet import safe_row
from studies.media import clip_sources
from studies.models import Clip, Group, Participant, ResampleRun, Response, StimulusJob, Study
from studies.progress import GenerationProgress, WorkItem, generation_progress
from studies.schedule import trial_plan
from studies.viewing import VIEWING_FIELDS

__all__ = [
    "EXPORT_COLUMNS",
    "response_rows",
    "write_responses_csv",
    "iter_responses_csv",
    "responses_frame",
    "study_progress",
    "study_generation_progress",
    "study_preview_context",
    "export_codebook",
]

# The export is the analysis library's input: its columns are defined there once, plus the
# platform's quality flags (too fast, catch trials, pilots) and the viewing conditions the
# trial page measured (see studies.services.responses.VIEWING_FIELDS).
QUALITY_COLUMNS = ["too_fast", "participant_status", "is_pilot", "gold", "gold_passed"]
EXPORT_COLUMNS = [*REQUIRED_COLUMNS, *QUALITY_COLUMNS, *VIEWING_FIELDS, "browser"]


def _flag(value: bool | None) -> int | str:
    return "" if value is None else int(value)


def _viewing_cell(value):
    if value is None:
        return ""
    return int(value) if isinstance(value, bool) else value


def response_rows(
    *, study: Study, include_excluded: bool = True, completed_only: bool = False, include_pilot: bool = False
) -> Iterator[dict]:
    """Yield one dict per response of ``study`` (one query, streamed).

    ``participant`` is the participant's pseudonym (``studies.pseudonyms``), never a platform
    id. Pilot participants are left out unless ``include_pilot``.
    """
    qs = (
        Response.objects.filter(participant__study=study)
        .select_related("participant__group", "clip")
        .order_by("participant_id", "position")
    )
    if not include_pilot:
        qs = qs.filter(participant__is_pilot=False)
    if not include_excluded:
        qs = qs.exclude(participant__status=Participant.Status.EXCLUDED)
    if completed_only:
        qs = qs.filter(participant__status=Participant.Status.COMPLETED)
    for r in qs.iterator(chunk_size=2000):
        p = r.participant
        yield {
            "study": study.slug,
            "group": p.group.name,
            "participant": p.pseudonym or f"p{p.pk}",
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
            "is_pilot": int(p.is_pilot),
            "gold": int(r.clip.is_gold),
            "gold_passed": _flag(r.gold_passed),
            "served_at": r.served_at.isoformat() if r.served_at else "",
            "answered_at": r.answered_at.isoformat(),
            **{k: _viewing_cell(getattr(r, k)) for k in VIEWING_FIELDS},
            "browser": r.browser,
        }


def write_responses_csv(
    out: IO[str], *, study: Study, include_excluded: bool = True, include_pilot: bool = False
) -> int:
    """Write the tidy export to a text stream; return the number of rows."""
    writer = csv.DictWriter(out, fieldnames=EXPORT_COLUMNS)
    writer.writeheader()
    n = 0
    for row in response_rows(study=study, include_excluded=include_excluded, include_pilot=include_pilot):
        writer.writerow(safe_row(row))  # gender, names: text a spreadsheet must not run
        n += 1
    return n


class _Line:
    """A write target that hands back what is written: csv.writer's lines without a buffer."""

    def write(self, text: str) -> str:
        return text


def iter_responses_csv(*, studies: Iterable[Study], rows_per_chunk: int = 1000) -> Iterator[str]:
    """The tidy export of ``studies`` as CSV text in chunks: the header, then up to
    ``rows_per_chunk`` rows per chunk. Memory stays that of one chunk however many rows the
    studies hold (the rows come from one streamed query per study)."""
    writer = csv.DictWriter(_Line(), fieldnames=EXPORT_COLUMNS)
    yield writer.writeheader()
    chunk: list[str] = []
    for study in studies:
        for row in response_rows(study=study):
            chunk.append(writer.writerow(safe_row(row)))  # text a spreadsheet must not run
            if len(chunk) >= rows_per_chunk:
                yield "".join(chunk)
                chunk = []
    if chunk:
        yield "".join(chunk)


def responses_frame(*, study: Study, include_excluded: bool = False, completed_only: bool = False):
    """Return the tidy export as a pandas DataFrame (the analysis library's input)."""
    import pandas as pd  # heavy: only the exports and reports need it

    rows = response_rows(study=study, include_excluded=include_excluded, completed_only=completed_only)
    return pd.DataFrame(list(rows), columns=EXPORT_COLUMNS)


def study_progress(*, study: Study) -> list[dict]:
    """Return per group: started, active, completed, abandoned, excluded, target, clips."""
    status = Participant.Status
    real = Q(participants__is_pilot=False)  # pilots are counted apart, never toward the target
    rows = study.groups.annotate(
        started=Count("participants", filter=real, distinct=True),
        active=Count("participants", filter=real & Q(participants__status=status.ACTIVE), distinct=True),
        completed=Count(
            "participants", filter=real & Q(participants__status=status.COMPLETED), distinct=True
        ),
        abandoned=Count(
            "participants", filter=real & Q(participants__status=status.ABANDONED), distinct=True
        ),
        excluded=Count("participants", filter=real & Q(participants__status=status.EXCLUDED), distinct=True),
        pilots=Count("participants", filter=Q(participants__is_pilot=True), distinct=True),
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
            "pilots": g.pilots,
        }
        for g in rows
    ]


def study_generation_progress(*, study: Study, now: datetime) -> GenerationProgress:
    """The study's stimulus generation so far: its clip renders, its re-sampling runs and the
    clips waiting for them (see :func:`studies.progress.generation_progress`)."""
    items = [
        WorkItem(status, queued, finished)
        for status, queued, finished in StimulusJob.objects.filter(clip__group__study=study).values_list(
            "status", "queued_at", "finished_at"
        )
    ]
    runs = ResampleRun.objects.filter(clips__group__study=study).distinct()
    if runs.exists():  # every clip's render waits for the runs (one framing for all of them)
        items += [WorkItem("waiting")] * Clip.objects.filter(group__study=study, job__isnull=True).count()
    items += [WorkItem(*row) for row in runs.values_list("status", "queued_at", "finished_at")]
    return generation_progress(items, now=now)


def study_preview_context(*, study: Study, group: Group, seed: int | None = None) -> dict:
    """The trial page's context for a preview of ``group``: a plan in the page, nothing stored.

    The plan is drawn as a participant's would be (``studies.schedule``), the clips carry the
    same URLs, and the page runs it without calling the API (``config.preview``).
    """
    clips = {c.pk: c for c in group.clips.all()}
    rng = np.random.default_rng(seed)
    plan = trial_plan(sorted(clips), repetitions=study.repetitions, rng=rng) if clips else []
    trials = []
    for t in plan:
        clip = clips[t.clip_id]
        trials.append(
            {
                "id": t.position,
                "clip_url": clip.video.url if clip.video else "",
                "poster_url": clip.poster.url if clip.poster else None,
                "position": t.position,
                "total": len(plan),
                "repetition": t.repetition,
                "duration_s": clip.duration_s,
                "preload": [],
                "sources": clip_sources(clip),
            }
        )
    ranges = {
        "valence": list(range(study.valence_min, study.valence_max + 1)),
        "arousal": list(range(study.arousal_min, study.arousal_max + 1)),
    }
    config = {
        "preview": True,
        "plan": trials,
        "doneUrl": reverse("admin:studies_study_change", args=[study.pk]),
    }
    return {"study": study, "config": config, "returning": False, "ranges": ranges, "preview_group": group}


def export_codebook(*, study: Study, filename: str = "responses.csv", include_excluded: bool = True) -> dict:
    """The export's codebook (``datapackage.json`` content) for the CSV named ``filename``.

    The codebook needs of the rows only each column's type and the groups' names, which
    pandas infers from the kinds of value present: a frame of the rows that first show each
    (column, kind of value) and each group describes the export as the whole frame would,
    in the memory of a few rows however many the study holds.
    """
    import pandas as pd  # heavy: only the exports and reports need it

    from analysis.codebook import export_datapackage  # heavy (pandas), as above

    rows = response_rows(study=study, include_excluded=include_excluded)
    frame = pd.DataFrame(_witness_rows(rows), columns=EXPORT_COLUMNS)
    return export_datapackage(
        frame, name=study.slug, title=study.name, path=filename, labels=list(study.emotion_labels)
    )


def _witness_rows(rows: Iterable[dict]) -> list[dict]:
    """The rows that first show each (column, type of value) pair and each group's name."""
    seen: set = set()
    kept = []
    for row in rows:
        marks = {(column, type(value)) for column, value in row.items()}
        marks.add(("group", row.get("group")))
        if not marks <= seen:
            seen |= marks
            kept.append(row)
    return kept
