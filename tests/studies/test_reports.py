"""The platform builds the statistical report when a study closes or reaches its target."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import pandas as pd
import pytest
from django.utils import timezone

from studies.models import Report, Study, Trial
from studies.services.participants import PlatformIds, participant_enrol, participant_next_trial
from studies.services.reports import report_request
from studies.services.responses import response_submit
from studies.services.studies import study_close

pytestmark = pytest.mark.django_db


def crowd(study, n, *, rng, accuracy_by_group):
    """Enrol ``n`` participants who answer correctly with a group-dependent probability."""
    labels = study.emotion_labels
    for i in range(n):
        p, _ = participant_enrol(
            study=study,
            platform_ids=PlatformIds(worker_id=f"W{i}"),
            consent=True,
            age=int(rng.integers(18, 70)),
            gender=["female", "male"][i % 2],
        )
        p_correct = accuracy_by_group[p.group.name]
        while (upcoming := participant_next_trial(participant=p)) is not None:
            trial = upcoming.trial
            Trial.objects.filter(pk=trial.pk).update(served_at=timezone.now() - timedelta(seconds=5))
            truth = trial.clip.intended_emotion
            chosen = truth if rng.random() < p_correct else labels[int(rng.integers(len(labels)))]
            response_submit(
                participant=p,
                trial_id=trial.pk,
                data={
                    "emotion": chosen,
                    "valence": int(rng.integers(1, 8)),
                    "arousal": int(rng.integers(1, 8)),
                    "response_ms": int(rng.integers(800, 4000)),
                    "watched_to_end": True,
                },
            )


def test_report_is_built_when_the_study_reaches_its_target(
    make_live_study, django_capture_on_commit_callbacks
):
    study = make_live_study(n_groups=2, n_clips=5, target_per_group=8)
    rng = np.random.default_rng(7)
    with django_capture_on_commit_callbacks(execute=True):
        crowd(study, 16, rng=rng, accuracy_by_group={"group 1": 0.9, "group 2": 0.45})
    study.refresh_from_db()
    assert study.status == Study.Status.CLOSED
    report = Report.objects.get(study=study)
    assert report.trigger == "target reached"
    assert report.status == Report.Status.DONE, report.error
    html = report.html.read().decode()
    assert "Greenhouse" in html and "group 1" in html
    anova = pd.read_csv(report.html.path.replace("report.html", "anova.csv"))
    between = anova[(anova["dv"] == "accuracy") & (anova["source"] == "group")].iloc[0]
    assert between["p_unc"] < 0.05  # the planted group difference in accuracy
    assert report.n_participants == 16


def test_report_failure_is_visible_and_rebuild_on_demand(make_live_study, django_capture_on_commit_callbacks):
    lonely = make_live_study(n_groups=2, n_clips=5, target_per_group=50)
    with django_capture_on_commit_callbacks(execute=True):
        # One participant only: the analysis refuses, and the admin shows why.
        crowd(lonely, 1, rng=np.random.default_rng(1), accuracy_by_group={"group 1": 1, "group 2": 1})
        study_close(study=lonely)
    failed = Report.objects.get(study=lonely)
    assert failed.status == Report.Status.FAILED and "group" in failed.error

    study = make_live_study(n_groups=2, n_clips=5, target_per_group=50)
    with django_capture_on_commit_callbacks(execute=True):
        crowd(study, 12, rng=np.random.default_rng(2), accuracy_by_group={"group 1": 0.8, "group 2": 0.8})
        report_request(study=study, trigger="on demand")
    latest = Report.objects.get(study=study)
    assert latest.status == Report.Status.DONE, latest.error
    assert Study.objects.get(pk=study.pk).status == Study.Status.LIVE  # a rebuild does not close it
