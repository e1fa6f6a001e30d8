"""Re-sampled stimuli (section 7.2): long LGB sequences, candidate segments, their selection.

Per actor and emotion a long sequence (30,000 frames by default) is generated from every
observed sequence of that emotion, then cut into candidate segments. Two annotators each
pick the two most expressive candidates in the admin; when their picks agree totally those
two are selected, otherwise two are drawn at random from the union of their picks (the
paper's rule). Labs without annotators use the automatic ranking of
``synthesis.expressiveness`` instead.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
from django.contrib.auth.models import User
from django.db import transaction
from django.utils import timezone

from studies.models import Candidate, MotionRecord, ResampleRun
from studies.services import ServiceError
from studies.services.stimuli import file_sha256, media_path

__all__ = ["run_request", "run_execute", "candidate_vote", "candidates_select", "PICKS_PER_EMOTION"]

PICKS_PER_EMOTION = 2
SEGMENT_SECONDS = 8.0
N_CANDIDATES = 8


def run_request(*, database, actor: str, emotion: str, n_frames: int = 30_000, seed: int = 0) -> ResampleRun:
    run, _ = ResampleRun.objects.get_or_create(
        database=database, actor=actor, emotion=emotion, n_frames=n_frames, seed=seed
    )
    return run


def _records(run: ResampleRun) -> list[MotionRecord]:
    return list(
        MotionRecord.objects.filter(database=run.database, actor=run.actor, emotion=run.emotion).order_by(
            "action", "repetition"
        )
    )


def run_execute(*, run: ResampleRun) -> ResampleRun:
    """Generate the long sequence (or find it) and propose scored candidate segments."""
    from synthesis import stimulus

    records = _records(run)
    if not records:
        raise ServiceError(f"no records of {run.actor} {run.emotion}")
    inputs = [r.checksum for r in records]
    key = hashlib.sha256(
        json.dumps(
            {"in": inputs, "n": run.n_frames, "seed": run.seed, "v": stimulus.RESAMPLE_VERSION}
        ).encode()
    ).hexdigest()
    rel = Path("resampled") / key[:2] / f"{key}.bvh"
    out = media_path(rel)
    ResampleRun.objects.filter(pk=run.pk).update(status=ResampleRun.Status.RUNNING, error="")
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        report = stimulus.resample_to_bvh(
            [media_path(r.file) for r in records], out, n_frames=run.n_frames, seed=run.seed
        )
    else:
        report = dict(run.report)
    long_motion = stimulus.load(out)
    seg = int(round(SEGMENT_SECONDS * long_motion.fps))
    starts = np.linspace(0, max(long_motion.n_frames - seg, 0), N_CANDIDATES).astype(int)
    observed = stimulus.observed_features(
        [
            (r.emotion, media_path(r.file))
            for r in MotionRecord.objects.filter(database=run.database, actor=run.actor)
        ]
    )
    features = np.array([stimulus.features(stimulus.segment(long_motion, int(s), seg)) for s in starts])
    scores = stimulus.score(features, observed, emotion=run.emotion)
    with transaction.atomic():
        run.candidates.all().delete()
        Candidate.objects.bulk_create(
            Candidate(run=run, index=i, start_frame=int(s), n_frames=seg, expressiveness=float(sc))
            for i, (s, sc) in enumerate(zip(starts, scores, strict=True))
        )
        run.output = str(rel)
        run.report = {**report, "checksum": file_sha256(out)}
        run.status = ResampleRun.Status.DONE
        run.save(update_fields=["output", "report", "status", "updated_at"])
    return run


@transaction.atomic
def candidate_vote(*, candidate: Candidate, annotator: User) -> None:
    """Record that ``annotator`` picks ``candidate`` among the most expressive of its run."""
    run = ResampleRun.objects.select_for_update().get(pk=candidate.run_id)
    mine = run.candidates.filter(voters=annotator).exclude(pk=candidate.pk).count()
    if mine >= PICKS_PER_EMOTION:
        raise ServiceError(f"{annotator} has already picked {PICKS_PER_EMOTION} candidates of this emotion.")
    candidate.voters.add(annotator)


def candidates_select(
    *, run: ResampleRun, method: str = "annotators", rng: np.random.Generator | None = None
) -> list[Candidate]:
    """Select the run's candidates by the paper's annotator rule or the automatic ranking."""
    rng = rng if rng is not None else np.random.default_rng(run.seed)
    candidates = list(run.candidates.prefetch_related("voters"))
    if method == "automatic":
        chosen = sorted(candidates, key=lambda c: (-c.expressiveness, c.index))[:PICKS_PER_EMOTION]
    elif method == "annotators":
        picks: dict[int, set[int]] = {}
        for c in candidates:
            for user in c.voters.all():
                picks.setdefault(user.pk, set()).add(c.pk)
        complete = [p for p in picks.values() if len(p) == PICKS_PER_EMOTION]
        if len(complete) < 2:
            raise ServiceError("Two annotators must each pick two candidates first.")
        first, second = complete[:2]
        if first == second:
            ids = sorted(first)
        else:
            union = sorted(first | second)
            ids = sorted(int(i) for i in rng.choice(union, PICKS_PER_EMOTION, replace=False))
        chosen = [c for c in candidates if c.pk in ids]
    else:
        raise ValueError(f"`method` must be 'annotators' or 'automatic', got {method!r}")
    with transaction.atomic():
        run.candidates.update(selected=False)
        Candidate.objects.filter(pk__in=[c.pk for c in chosen]).update(selected=True)
    ResampleRun.objects.filter(pk=run.pk).update(updated_at=timezone.now())
    return chosen
