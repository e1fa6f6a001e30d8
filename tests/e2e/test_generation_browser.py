"""The stimuli's generation progress on the study page, in a real browser: done / total and
the time left, re-read by ``desk.js`` without reloading the page.

Screenshots go to ``KINOPSIS_DESK_SCREENSHOTS`` (default ``/tmp/desk``).
"""

from __future__ import annotations

import os
from datetime import timedelta
from pathlib import Path

import pytest
from django.utils import timezone

from studies.models import Clip, Group, MotionDatabase, MotionRecord, StimulusJob, Study

pytestmark = pytest.mark.django_db(transaction=True)
SHOTS = Path(os.environ.get("KINOPSIS_DESK_SCREENSHOTS", "/tmp/desk"))


def _study_generating() -> tuple[Study, list[StimulusJob]]:
    """A draft whose 10 clip renders were queued 2 minutes ago: 4 done, 1 running, 5 queued."""
    database = MotionDatabase.objects.create(name="capture", directory="mocap/capture")
    study = Study.objects.create(name="Walks, generated", slug="walks-generated")
    group = Group.objects.create(study=study, name="full body")
    queued = timezone.now() - timedelta(seconds=120)
    jobs = []
    for i, emotion in enumerate(study.emotion_labels * 2):
        record = MotionRecord.objects.create(
            database=database, file=f"mocap/capture/{i}.bvh", actor="a", emotion=emotion, action="walk",
            fps=200, n_frames=1000, checksum=f"{i:064d}",
        )  # fmt: skip
        clip = Clip.objects.create(group=group, name=f"walk {emotion} {i}", intended_emotion=emotion)
        status = "done" if i < 4 else "running" if i == 4 else "queued"
        finished = queued + timedelta(seconds=25 * (i + 1)) if status == "done" else None
        jobs.append(
            StimulusJob.objects.create(
                clip=clip, record=record, status=status, queued_at=queued, finished_at=finished
            )
        )
    return study, jobs


def test_the_study_page_shows_and_refreshes_the_generation_progress(page, live_server, staff_user):
    from playwright.sync_api import expect  # installed with the browser tests' fixtures (tests/e2e)

    study, jobs = _study_generating()
    page.set_viewport_size({"width": 1280, "height": 900})
    page.set_default_timeout(20_000)
    base = live_server.url
    page.goto(f"{base}/admin/login/?next=/admin/")
    page.fill("#id_username", staff_user.username)
    page.fill("#id_password", staff_user.raw_password)
    page.click("input[type=submit]")
    page.wait_for_url(f"{base}/admin/")

    page.goto(f"{base}/admin/studies/study/{study.pk}/change/")
    box = page.locator("#desk-generation")
    # 4 finished in 120 s: 2 a minute, so the 6 left need about 3 minutes.
    assert " ".join(box.text_content().split()) == "Stimuli 4 / 10 done · about 3 min left"
    assert box.locator("progress").get_attribute("value") == "4"
    # The clips still missing are counted, not all named: the progress stays in view.
    note = page.locator(".desk-note-wait").text_content()
    assert note.count("has no finished video") == 3 and "and 7 more" in note, note
    SHOTS.mkdir(parents=True, exist_ok=True)
    box.screenshot(path=str(SHOTS / "generation-1.png"))
    page.screenshot(path=str(SHOTS / "generation-page.png"))

    # Three more finish and one fails on the workers; the desk re-reads its figures.
    now = timezone.now()
    StimulusJob.objects.filter(pk__in=[j.pk for j in jobs[4:7]]).update(status="done", finished_at=now)
    StimulusJob.objects.filter(pk=jobs[7].pk).update(status="failed", finished_at=now)
    page.evaluate("document.dispatchEvent(new Event('visibilitychange'))")
    expect(box.locator("[data-gen=count]")).to_have_text("7 / 10 done")
    text = " ".join(box.text_content().split())
    assert text.startswith("Stimuli 7 / 10 done · 1 failed · about ") and text.endswith(" left"), text
    assert box.locator("progress").evaluate("el => el.value") == 7
    box.screenshot(path=str(SHOTS / "generation-2.png"))
