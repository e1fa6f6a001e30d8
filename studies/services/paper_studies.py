"""Building the paper's two studies from a motion database (see ``studies.designs``)."""

from __future__ import annotations

import numpy as np
from django.db import transaction

from studies.designs import RecordInfo, study1_sets, study2_records
from studies.dispatch import RESAMPLE, enqueue_on_commit
from studies.models import (
    Clip,
    Group,
    MotionDatabase,
    MotionRecord,
    ResampleRun,
    StimulusJob,
    Study,
)
from studies.services import ServiceError
from studies.services.resampling import candidates_select, run_request
from studies.services.stimuli import jobs_enqueue, media_path

__all__ = [
    "study1_build",
    "study2_build",
    "study2_finalize",
    "runs_after_resample",
    "resample_run_finish",
    "demo_study_build",
    "STUDY1_SLUG",
    "STUDY2_SLUG",
]

SIZE = (640, 480)
STUDY1_SLUG = "study1-representation"
STUDY2_SLUG = "study2-source"
STYLE_GROUP = {"stick": "full body", "points": "end-effector trajectories"}


def _infos(database: MotionDatabase) -> tuple[list[RecordInfo], dict[int, MotionRecord]]:
    records = {r.pk: r for r in database.records.all()}
    infos = [RecordInfo(r.pk, r.actor, r.action, r.emotion, r.repetition) for r in records.values()]
    return infos, records


def _framing(motions, style: str, size: tuple[int, int] = SIZE) -> dict:
    from synthesis import stimulus  # heavy (numba, OpenCV): loaded when a study is built

    return stimulus.framing_for(motions, style=style, size=size)


def _clip(
    group: Group,
    *,
    name: str,
    emotion: str,
    record: MotionRecord | None,
    source: str,
    representation: str,
    **provenance,
) -> Clip:
    """A clip made from ``record`` (MoCap, IK) or, with ``resample_run``, ``resample_slot`` and
    ``selection``, from a re-sampling run (the database constraints check which)."""
    return Clip.objects.create(
        group=group,
        name=name,
        intended_emotion=emotion,
        actor=record.actor if record else "",
        sequence=record.action if record else "resampled",
        source=source,
        representation=representation,
        source_record=record,
        **provenance,
    )


def _mocap_clip(
    group: Group, rec: MotionRecord, *, name: str, style: str, size: tuple[int, int], framing: dict
) -> Clip:
    """A clip showing a recording as captured, with its generation job."""
    clip = _clip(
        group, name=name, emotion=rec.emotion, record=rec, source=Clip.Source.MOCAP, representation=style
    )
    StimulusJob.objects.create(
        clip=clip,
        record=rec,
        params={"source": "mocap", "style": style, "size": list(size), "framing": framing},
    )
    return clip


def _check_labels(study: Study, emotions: set[str]) -> None:
    unknown = sorted(emotions - set(study.emotion_labels))
    if unknown:
        raise ServiceError(f"the database has emotions the study does not offer: {', '.join(unknown)}")


@transaction.atomic
def study1_build(
    *,
    database: MotionDatabase,
    slug: str = STUDY1_SLUG,
    name: str = "Study 1: representation",
    n_sets: int = 5,
    seed: int = 1,
    size: tuple[int, int] = SIZE,
    **study_fields,
) -> Study:
    """Create study 1 (5 sets x 2 representations = 10 groups) and queue its clips."""
    from synthesis import stimulus  # heavy (numba, OpenCV): loaded when a study is built

    existing = Study.objects.filter(slug=slug).first()
    if existing is not None:
        return existing
    infos, records = _infos(database)
    sets = study1_sets(infos, n_sets=n_sets, rng=np.random.default_rng(seed))
    study = Study.objects.create(name=name, slug=slug, **study_fields)
    _check_labels(study, {r.emotion for r in infos})
    used = sorted({r.id for s in sets for r in s})
    motions = {pk: stimulus.load(media_path(records[pk].file)) for pk in used}
    framings = {style: _framing(list(motions.values()), style, size) for style in STYLE_GROUP}
    order = 0
    for k, chosen in enumerate(sets, start=1):
        for style, label in STYLE_GROUP.items():
            group = Group.objects.create(study=study, name=f"set {k}: {label}", order=order)
            order += 1
            for info in chosen:
                rec = records[info.id]
                _mocap_clip(
                    group,
                    rec,
                    name=f"{rec.actor} {rec.action} {rec.emotion} ({style})",
                    style=style,
                    size=size,
                    framing=framings[style],
                )
    jobs_enqueue(study=study)
    return study


@transaction.atomic
def study2_build(
    *,
    database: MotionDatabase,
    actor: str | None = None,
    slug: str = STUDY2_SLUG,
    name: str = "Study 2: generation source",
    seed: int = 2,
    n_frames: int = 30_000,
    selection: str = "automatic",
    size: tuple[int, int] = SIZE,
    **study_fields,
) -> Study:
    """Create study 2 (MoCap / IK / re-sampled, 3 groups of 10) and start its re-sampling.

    The clips are rendered once the re-sampled candidates are selected (automatically, or
    by two annotators in the admin), so that one framing covers all 30 clips.
    """
    existing = Study.objects.filter(slug=slug).first()
    if existing is not None:
        return existing
    infos, records = _infos(database)
    actor = actor or sorted({r.actor for r in infos})[0]
    study = Study.objects.create(name=name, slug=slug, **study_fields)
    emotions = [e for e in study.emotion_labels if any(r.emotion == e for r in infos)]
    _check_labels(study, {r.emotion for r in infos if r.actor == actor})
    picked = study2_records(infos, actor=actor, emotions=emotions, rng=np.random.default_rng(seed))
    groups = {
        src: Group.objects.create(study=study, name=label, order=i)
        for i, (src, label) in enumerate(
            [("mocap", "MoCap"), ("ik", "IK reconstruction"), ("resampled", "re-sampled")]
        )
    }
    for emotion in emotions:
        for info in picked[emotion]:
            rec = records[info.id]
            for src in ("mocap", "ik"):
                _clip(
                    groups[src],
                    name=f"{rec.actor} {rec.action} {emotion} ({src})",
                    emotion=emotion,
                    record=rec,
                    source=src,
                    representation="stick",
                )
        run = run_request(
            database=database,
            actor=actor,
            emotion=emotion,
            n_frames=n_frames,
            seed=seed * 1000 + emotions.index(emotion),
        )
        for slot in range(Clip.RESAMPLE_SLOTS):
            _clip(
                groups["resampled"],
                name=f"{actor} re-sampled {emotion} {slot + 1}",
                emotion=emotion,
                record=None,
                source=Clip.Source.RESAMPLED,
                representation="stick",
                resample_run=run,
                resample_slot=slot,
                selection=selection,
                metadata={"size": list(size)},
            )
        if run.status != ResampleRun.Status.DONE:
            enqueue_on_commit(RESAMPLE, ResampleRun, run.pk)
    transaction.on_commit(lambda: runs_after_resample(study=study))
    return study


@transaction.atomic
def runs_after_resample(*, study: Study) -> bool:
    """Select candidates automatically where asked and finalize the study when all runs are ready.

    Every re-sampling task calls this when its run is done, and on workers several finish at
    once. The study's row lock makes the calls take turns: each task has committed its run
    as done before it waits here, so the last one in sees every run done (no lost step) and
    the ones after it find the clips' jobs already made (no second start).
    """
    Study.objects.select_for_update().get(pk=study.pk)
    clips = Clip.objects.filter(group__study=study, resample_run__isnull=False)
    runs = list(ResampleRun.objects.filter(clips__in=clips).distinct())
    if any(r.status != ResampleRun.Status.DONE for r in runs):
        return False
    automatic = not clips.exclude(selection=Clip.Selection.AUTOMATIC).exists()
    for run in runs:
        if not run.candidates.filter(selected=True).exists():
            if not automatic:
                return False
            candidates_select(run=run, method="automatic")
    study2_finalize(study=study)
    return True


def resample_run_finish(*, run: ResampleRun) -> int:
    """Advance every study that shows ``run`` (after it is re-sampled or its candidates are
    selected); return how many studies were finalized."""
    studies = Study.objects.filter(groups__clips__resample_run=run).distinct()
    return sum(runs_after_resample(study=study) for study in studies)


@transaction.atomic
def study2_finalize(*, study: Study) -> Study:
    """Attach the selected candidates and queue all 30 renders with one framing."""
    from synthesis import stimulus  # heavy (numba, OpenCV): loaded when a study is built

    clips = list(
        Clip.objects.filter(group__study=study).select_related("group", "resample_run", "source_record")
    )
    if all(hasattr(c, "job") for c in clips):
        return study
    motions, sources = [], {}
    for clip in clips:
        if clip.resample_run is not None:
            run = clip.resample_run
            selected = list(run.candidates.filter(selected=True).order_by("index"))
            if len(selected) < Clip.RESAMPLE_SLOTS:
                raise ServiceError(f"{run} has no {Clip.RESAMPLE_SLOTS} selected candidates yet")
            cand = selected[clip.resample_slot]
            sources[clip.pk] = ("candidate", cand)
            motions.append(stimulus.load(media_path(cand.file)))
        else:
            rec = clip.source_record
            if rec is None:
                raise ServiceError(f"clip {clip} names no recording")
            sources[clip.pk] = ("record", rec)
            motions.append(stimulus.load(media_path(rec.file)))
    size = tuple(next((c.metadata["size"] for c in clips if "size" in c.metadata), SIZE))
    framing = _framing(motions, "stick", size)
    for clip in clips:
        if hasattr(clip, "job"):
            continue
        kind, obj = sources[clip.pk]
        params = {
            "source": clip.source if kind == "record" else "resampled",
            "style": "stick",
            "size": list(size),
            "framing": framing,
        }
        StimulusJob.objects.create(
            clip=clip,
            params=params,
            record=obj if kind == "record" else None,
            candidate=obj if kind == "candidate" else None,
        )
    jobs_enqueue(study=study)
    return study


@transaction.atomic
def demo_study_build(
    *,
    database: MotionDatabase,
    slug: str = "demo",
    action: str | None = None,
    size: tuple[int, int] = SIZE,
    enqueue: bool = True,
    **study_fields,
) -> Study:
    """A small two-group study (full body vs end-effector trajectories), one clip per emotion.

    With ``enqueue=False`` its renders stay queued, unsent: a later ``resume_generation`` (or
    a worker's ``requeue_pending``) starts them, so a server can be up before they are done.
    """
    from synthesis import stimulus  # heavy (numba, OpenCV): loaded when a study is built

    existing = Study.objects.filter(slug=slug).first()
    if existing is not None:
        return existing
    study_fields.setdefault("name", "Demo: full body vs end-effector trajectories")
    study = Study.objects.create(slug=slug, **study_fields)
    infos, records = _infos(database)
    actor = sorted({r.actor for r in infos})[0]
    action = action or sorted({r.action for r in infos})[0]
    chosen = []
    for emotion in study.emotion_labels:
        pool = sorted(
            (r for r in infos if (r.actor, r.action, r.emotion) == (actor, action, emotion)),
            key=lambda r: r.repetition,
        )
        if pool:
            chosen.append(records[pool[0].id])
    if len(chosen) < 2:
        raise ServiceError(f"the database has fewer than two emotions of {actor} {action}")
    motions = [stimulus.load(media_path(r.file)) for r in chosen]
    for order, (style, label) in enumerate(STYLE_GROUP.items()):
        framing = _framing(motions, style, size)
        group = Group.objects.create(study=study, name=label, order=order)
        for rec in chosen:
            _mocap_clip(
                group,
                rec,
                name=f"{rec.action} {rec.emotion} ({style})",
                style=style,
                size=size,
                framing=framing,
            )
    if enqueue:
        jobs_enqueue(study=study)
    return study
