"""``seed_demo`` as ``make demo`` runs it: the demo study's rows first (the server starts on
them), its clips rendered by the next ``seed_demo``, which shows their progress."""

from __future__ import annotations

import io
import re

import pytest
from django.core.management import call_command

from studies.models import StimulusJob, Study

pytestmark = pytest.mark.django_db(transaction=True)


def _seed(**options) -> tuple[str, str]:
    out, err = io.StringIO(), io.StringIO()
    call_command("seed_demo", no_paper=True, repetitions=1, stdout=out, stderr=err, **options)
    return out.getvalue(), err.getvalue()


def test_the_demo_study_is_created_first_and_rendered_by_the_next_seed(settings, tmp_path):
    settings.VAR_DIR = tmp_path  # the experimenter's password file
    # One render process, so that each render's line is seen (with two, two renders may end
    # between redraws; tests/studies/test_local_render.py covers the processes).
    settings.KINOPSIS_LOCAL_RENDER_WORKERS = 1
    out, err = _seed(defer_clips=True)
    study = Study.objects.get(slug="demo")
    jobs = StimulusJob.objects.filter(clip__group__study=study)
    assert study.status == Study.Status.DRAFT and jobs.count() == 10
    assert set(jobs.values_list("status", flat=True)) == {StimulusJob.Status.QUEUED}
    assert "[draft (10 clip(s) still generating)]" in out and "/s/demo/" in out
    assert err.strip() == "demo: 0/10 estimating the time left…"

    out, err = _seed()
    counts = [int(n) for n in re.findall(r"^demo: (\d+)/10 ", err, flags=re.MULTILINE)]
    assert counts == list(range(1, 11)), err  # a line as each in-process render ends
    assert err.strip().endswith("demo: 10/10 finished")
    study.refresh_from_db()
    assert study.status == Study.Status.LIVE and "[live]" in out
    assert set(jobs.values_list("attempts", flat=True)) == {1}
