"""Generating the clips of a study from motion capture (run by Celery tasks).

Every output is keyed by a hash of its inputs (file checksums) and parameters, so a re-run
finds the finished file. A worker renders into a local temporary folder and stores the files
through ``studies.media_store`` (a rename into ``MEDIA_ROOT``, or an upload to S3), the WebM
last; a clip is ready only once its video is stored with the checksum recorded for it.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

from django.db import transaction
from django.utils import timezone

from studies import media_store
from studies.dispatch import RENDER_CLIP, enqueue_on_commit
from studies.media import keyed_public_name
from studies.models import Clip, StimulusJob, Study

__all__ = [
    "PIPELINE_VERSION",
    "job_key",
    "job_run",
    "jobs_enqueue",
    "job_retry",
    "job_fail",
    "study_generation_status",
    "media_path",
    "file_sha256",
]

logger = logging.getLogger(__name__)
PIPELINE_VERSION = "3"  # bump when rendering changes, so keyed outputs are regenerated (3: + H.264 MP4)


def media_path(rel: str | Path) -> Path:
    """The stored file ``rel`` as a local path to read (see ``media_store.local_path``)."""
    return media_store.local_path(rel)


def file_sha256(path: Path) -> str:
    return media_store.sha256_file(path)


def job_key(job: StimulusJob) -> str:
    """Hash of everything the output depends on."""
    if job.record_id:
        source = {"record": job.record.checksum}
    else:
        source = {"candidate": file_sha256(media_path(job.candidate.file))}
    blob = json.dumps({"v": PIPELINE_VERSION, "source": source, "params": job.params}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _motion_for(job: StimulusJob):
    from synthesis import stimulus  # heavy (numba, OpenCV): only the workers load it

    if job.record_id:
        motion = stimulus.load(media_path(job.record.file))
        return stimulus.source_motion(motion, job.params.get("source", "mocap"))
    return stimulus.load(media_path(job.candidate.file))


def job_run(*, job: StimulusJob) -> StimulusJob:
    """Produce the job's video (or find it finished) and attach it to the clip."""
    from synthesis import stimulus  # heavy (numba, OpenCV): only the workers load it

    key = job_key(job)
    # Public names keyed under the server's secret: the same inputs find the finished file,
    # but nobody can compute a clip's URL (and so its emotion) from the public BVH.
    rel = keyed_public_name("clips", key, ".webm")
    mp4_rel = str(Path(rel).with_suffix(".mp4"))
    poster_rel = keyed_public_name("posters", key, ".png")
    StimulusJob.objects.filter(pk=job.pk).update(
        status=StimulusJob.Status.RUNNING,
        key=key,
        attempts=job.attempts + 1,
        error="",
        updated_at=timezone.now(),
    )
    # The WebM (the clip's file), its H.264 MP4 beside it (offered first to browsers) and the poster.
    if all(media_store.exists(n) for n in (rel, mp4_rel, poster_rel)):
        local = media_store.local_path(rel)
        info, checksum = stimulus.probe(local), file_sha256(local)
    else:
        # Beside the clips on the filesystem (hidden, never served), else the system's temp folder.
        with media_store.staging_dir("clips") as tmp:
            out, poster = tmp / "clip.webm", tmp / "poster.png"
            renditions = stimulus.render(
                _motion_for(job),
                out,
                style=job.params.get("style", "stick"),
                framing=job.params.get("framing"),
                size=tuple(job.params.get("size", (640, 480))),
                poster=poster,
                mp4=True,
            )
            info, checksum = stimulus.probe(out), file_sha256(out)
            media_store.save_file(mp4_rel, renditions["mp4"])
            media_store.save_file(poster_rel, poster)
            media_store.save_file(rel, out)  # last: its presence says the set is complete
    try:
        media_store.verify(rel, checksum)
    except media_store.MediaIntegrityError as exc:
        media_store.delete(rel)  # so that a retry renders again instead of finding it "finished"
        job_fail(job_id=job.pk, error=f"MediaIntegrityError: {exc}")
        job.refresh_from_db()
        return job
    with transaction.atomic():
        clip = Clip.objects.select_for_update().get(pk=job.clip_id)
        clip.video.name = rel
        clip.poster.name = poster_rel
        clip.duration_s = info["duration_s"]
        clip.checksum = checksum
        clip.renditions = ["mp4"]
        clip.save(update_fields=["video", "poster", "duration_s", "checksum", "renditions"])
        now = timezone.now()
        StimulusJob.objects.filter(pk=job.pk).update(
            status=StimulusJob.Status.DONE, error="", updated_at=now, finished_at=now
        )
    job.refresh_from_db()
    return job


def job_fail(*, job_id: int, error: str) -> None:
    now = timezone.now()
    StimulusJob.objects.filter(pk=job_id).update(
        status=StimulusJob.Status.FAILED, error=error[:4000], updated_at=now, finished_at=now
    )


def jobs_enqueue(*, study: Study, include_failed: bool = True) -> int:
    """Queue the generation of every clip of ``study`` not yet done; return how many."""
    states = [StimulusJob.Status.QUEUED] + ([StimulusJob.Status.FAILED] if include_failed else [])
    ids = list(
        StimulusJob.objects.filter(clip__group__study=study, status__in=states).values_list("pk", flat=True)
    )
    # One instant for the batch: the progress estimate starts its session there.
    StimulusJob.objects.filter(pk__in=ids).update(
        status=StimulusJob.Status.QUEUED, error="", queued_at=timezone.now(), finished_at=None
    )
    for pk in ids:
        enqueue_on_commit(RENDER_CLIP, StimulusJob, pk)
    return len(ids)


def job_retry(*, job: StimulusJob) -> None:
    """Queue ``job`` again (after a failure, or a render a dead worker left running)."""
    StimulusJob.objects.filter(pk=job.pk).update(
        status=StimulusJob.Status.QUEUED, error="", queued_at=timezone.now(), finished_at=None
    )
    enqueue_on_commit(RENDER_CLIP, StimulusJob, job.pk)


def study_generation_status(*, study: Study) -> dict[str, int]:
    """Counts of the study's generation jobs per status (for the admin)."""
    counts = {s.value: 0 for s in StimulusJob.Status}
    for status in StimulusJob.objects.filter(clip__group__study=study).values_list("status", flat=True):
        counts[status] += 1
    return counts
