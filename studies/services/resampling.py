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
import tempfile
from pathlib import Path

import numpy as np
from django.contrib.auth.models import User
from django.db import transaction
from django.utils import timezone

from studies import media_store
from studies.dispatch import RESAMPLE, enqueue_on_commit
from studies.models import Candidate, Clip, MotionRecord, ResampleRun
from studies.services import ServiceError
from studies.services.stimuli import file_sha256, media_path
from synthesis.expressiveness import MIN_ENERGY_RATIO

__all__ = [
    "run_request",
    "run_execute",
    "run_fail",
    "run_retry",
    "candidate_vote",
    "candidates_select",
    "PICKS_PER_EMOTION",
]

PICKS_PER_EMOTION = Clip.RESAMPLE_SLOTS  # each run gives Study 2 this many clips
SEGMENT_SECONDS = 8.0
N_CANDIDATES = 8
PREVIEW_SIZE = (320, 240)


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


def _run_key(run: ResampleRun, records: list[MotionRecord]) -> str:
    from synthesis import stimulus  # heavy (numba, OpenCV): only the workers load it

    blob = {
        "in": [r.checksum for r in records],
        "n": run.n_frames,
        "seed": run.seed,
        "candidates": N_CANDIDATES,
        "seconds": SEGMENT_SECONDS,
        "v": stimulus.RESAMPLE_VERSION,
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def run_execute(*, run: ResampleRun) -> ResampleRun:
    """Re-sample the run's emotion (or find the finished output) and store scored candidates.

    The output folder (candidate BVH files and ``manifest.json``) is keyed by a hash of the
    inputs and parameters and is built in a temporary folder renamed into place, so a
    killed worker never leaves a half output and a re-run finds the finished one.
    """
    from synthesis import stimulus  # heavy (numba, OpenCV): only the workers load it

    records = _records(run)
    if not records:
        raise ServiceError(f"no records of {run.actor} {run.emotion}")
    key = _run_key(run, records)
    rel = Path("resampled") / key
    ResampleRun.objects.filter(pk=run.pk).update(
        status=ResampleRun.Status.RUNNING, error="", updated_at=timezone.now()
    )
    # The manifest is stored last (S3) or with the folder in one rename (disk): it marks the end.
    if not media_store.exists(rel / "manifest.json"):
        with media_store.staging_dir(rel.parent) as tmp:
            manifest = stimulus.resample_candidates(
                [media_path(r.file) for r in records],
                tmp,
                n_frames=run.n_frames,
                seed=run.seed,
                n_candidates=N_CANDIDATES,
                seconds=SEGMENT_SECONDS,
            )
            (tmp / "manifest.json").write_text(json.dumps(manifest))
            _store_output(rel, tmp)
    manifest = json.loads(media_path(rel / "manifest.json").read_text())
    captured = list(MotionRecord.objects.filter(database=run.database, actor=run.actor))
    observed = stimulus.observed_features([(r.emotion, media_path(r.file)) for r in captured])
    durations: dict[str, list[float]] = {}
    for r in captured:  # in the order observed_features groups them
        durations.setdefault(r.emotion, []).append(r.n_frames / r.fps)
    features = np.array([c["features"] for c in manifest["candidates"]])
    scores = stimulus.score(features, observed, emotion=run.emotion)
    energies = stimulus.energy(
        features, observed, emotion=run.emotion, durations={e: np.array(d) for e, d in durations.items()}
    )
    with transaction.atomic():
        existing = {c.index: c for c in run.candidates.all()}
        for i, (c, sc, energy) in enumerate(zip(manifest["candidates"], scores, energies, strict=True)):
            fields = dict(
                start_frame=c["start_frame"],
                n_frames=c["n_frames"],
                expressiveness=float(sc),
                energy_ratio=float(energy),
                file=str(rel / c["file"]),
            )
            if i in existing:
                Candidate.objects.filter(pk=existing[i].pk).update(**fields)
            else:
                Candidate.objects.create(run=run, index=i, **fields)
        run.output = str(rel)
        run.report = manifest["report"]
    _render_previews(run)
    run.status = ResampleRun.Status.DONE
    run.finished_at = timezone.now()
    run.save(update_fields=["output", "report", "status", "finished_at", "updated_at"])
    return run


def _store_output(rel: Path, tmp: Path) -> None:
    """Store the finished folder ``tmp`` as ``rel``, its manifest after every candidate."""
    manifest = tmp / "manifest.json"
    if media_store.s3_enabled():
        hold = tmp.parent / f"{tmp.name}-manifest.json"
        manifest.rename(hold)
        media_store.store_tree(rel, tmp)
        media_store.save_file(rel / "manifest.json", hold)
        hold.unlink()
        return
    try:
        media_store.store_tree(rel, tmp)
    except OSError:  # another attempt finished first: keep its output
        if not media_store.exists(rel / "manifest.json"):
            raise


def run_fail(*, run_id: int, error: str) -> None:
    """Mark the run failed with the reason (the experimenter sees it and can retry)."""
    now = timezone.now()
    ResampleRun.objects.filter(pk=run_id).update(
        status=ResampleRun.Status.FAILED, error=error[:4000], updated_at=now, finished_at=now
    )


def run_retry(*, run: ResampleRun) -> None:
    """Queue ``run`` again (after a failure, or a run a dead worker left running)."""
    now = timezone.now()
    ResampleRun.objects.filter(pk=run.pk).update(
        status=ResampleRun.Status.QUEUED, error="", updated_at=now, queued_at=now, finished_at=None
    )
    enqueue_on_commit(RESAMPLE, ResampleRun, run.pk)


def _render_previews(run: ResampleRun) -> None:
    """A small stick-figure video of every candidate, for the annotators in the admin."""
    from synthesis import stimulus  # heavy (numba, OpenCV): only the workers load it

    for cand in run.candidates.all():
        rel = Path("candidates") / f"{file_sha256(media_path(cand.file))}.webm"
        if not media_store.exists(rel):
            with tempfile.TemporaryDirectory(prefix="kinopsis-preview-") as tmp:
                out = Path(tmp) / "preview.webm"
                stimulus.render(stimulus.load(media_path(cand.file)), out, style="stick", size=PREVIEW_SIZE)
                media_store.save_file(rel, out)
        Candidate.objects.filter(pk=cand.pk).update(preview=str(rel))


def _too_few_lively(run: ResampleRun, n_lively: int) -> str:
    return (
        f"only {n_lively} of the {run.emotion} candidates move at least {MIN_ENERGY_RATIO:.0%} as much as "
        "the capture: the liveliest were selected; re-sample this emotion (another seed) before a real study"
    )


def _energy_or_unknown(candidate: Candidate) -> float:
    """A candidate's energy ratio; an older run's, never measured, counts as lively."""
    return np.inf if candidate.energy_ratio is None else candidate.energy_ratio


def _warn(run: ResampleRun, message: str) -> None:
    report = dict(run.report or {})
    report["warnings"] = [*report.get("warnings", []), message]
    ResampleRun.objects.filter(pk=run.pk).update(report=report)
    run.report = report


def _too_still(candidate: Candidate) -> str:
    return (
        f"{candidate} moves {candidate.energy_ratio:.0%} as much as its emotion's capture "
        f"(at least {MIN_ENERGY_RATIO:.0%} needed): too still to be a stimulus."
    )


@transaction.atomic
def candidate_vote(*, candidate: Candidate, annotator: User) -> None:
    """Record that ``annotator`` picks ``candidate`` among the most expressive of its run."""
    run = ResampleRun.objects.select_for_update().get(pk=candidate.run_id)
    if not candidate.lively:
        raise ServiceError(_too_still(candidate), code="too_still")
    mine = run.candidates.filter(voters=annotator).exclude(pk=candidate.pk).count()
    if mine >= PICKS_PER_EMOTION:
        raise ServiceError(f"{annotator} has already picked {PICKS_PER_EMOTION} candidates of this emotion.")
    candidate.voters.add(annotator)


def candidates_select(
    *, run: ResampleRun, method: str = "annotators", rng: np.random.Generator | None = None
) -> list[Candidate]:
    """Select the run's candidates by the paper's annotator rule or the automatic ranking."""
    rng = rng if rng is not None else np.random.default_rng(run.seed)
    # A candidate too still is never picked by an annotator (candidate_vote refuses it) and
    # never ranked automatically while two lively ones exist. When the run has fewer, the
    # liveliest are taken and the run says so (its report's "warnings", shown in the admin):
    # the re-sampling of that emotion is then too slow and should be run again.
    candidates = list(run.candidates.prefetch_related("voters"))
    if method == "automatic":
        lively = [c for c in candidates if c.lively]
        if len(lively) >= PICKS_PER_EMOTION:
            chosen = sorted(lively, key=lambda c: (-c.expressiveness, c.index))[:PICKS_PER_EMOTION]
        else:
            liveliest = sorted(candidates, key=lambda c: (-_energy_or_unknown(c), c.index))
            chosen = liveliest[:PICKS_PER_EMOTION]
            _warn(run, _too_few_lively(run, len(lively)))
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
