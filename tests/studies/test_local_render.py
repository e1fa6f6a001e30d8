"""Renders without a broker over forked processes (``make demo``'s wait for its clips)."""

from __future__ import annotations

import os

import pytest
from django.db import connection

from studies.models import Clip, StimulusJob
from studies.services.local_render import study_render_locally
from studies.services.paper_studies import demo_study_build
from studies.services.stimuli import file_sha256, media_path

# Committed rows: the forked processes read the study through their own connections.
pytestmark = pytest.mark.django_db(transaction=True)


def _in_memory_sqlite() -> bool:
    return connection.vendor == "sqlite" and connection.is_in_memory_db()


def test_queued_renders_run_in_two_processes_and_every_clip_is_ready(demo_database):
    study = demo_study_build(database=demo_database, slug="demo-local", size=(160, 120), enqueue=False)
    assert (
        StimulusJob.objects.filter(clip__group__study=study, status=StimulusJob.Status.QUEUED).count() == 10
    )
    drawn = []

    result = study_render_locally(study=study, workers=2, on_done=lambda: drawn.append(os.getpid()))

    assert result.renders == 10
    # A test's in-memory SQLite cannot be shared, so there the renders stay in this process;
    # on a database server (CI's PostgreSQL) two children share them.
    assert result.processes == (1 if _in_memory_sqlite() else 2)
    assert drawn == [os.getpid()] * 10  # the progress callback runs here, once per render
    for clip in Clip.objects.filter(group__study=study).select_related("job"):
        assert clip.job.status == StimulusJob.Status.DONE and clip.is_ready
        assert clip.checksum == file_sha256(media_path(clip.video.name))
    # Nothing left: a second call finds no work.
    assert study_render_locally(study=study, workers=2).renders == 0


def test_inside_a_transaction_the_renders_stay_in_this_process(demo_database):
    """Children would not see uncommitted rows, and closing the connection would end them."""
    from django.db import transaction

    study = demo_study_build(database=demo_database, slug="demo-atomic", size=(160, 120), enqueue=False)
    with transaction.atomic():
        result = study_render_locally(study=study, workers=2)
        assert result == (10, 1)
        assert connection.in_atomic_block  # the transaction is still open
    assert set(StimulusJob.objects.filter(clip__group__study=study).values_list("status", flat=True)) == {
        StimulusJob.Status.DONE
    }
