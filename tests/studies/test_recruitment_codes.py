"""The completion-code checks that the review relies on, closing two gaps of the earlier tests.

- A worker's valid code submitted under another AssignmentId is refused as belonging to
  another assignment (disabling that check used to pass every test).
- A code does not verify in another study even when both studies share one secret and the
  worker is enrolled in both (the earlier cross-study test had two secrets and no enrolment
  in the second study). Participant tokens are unique, so the service refuses it by the
  token; the slug in the HMAC is checked with the same token under the same secret.
"""

from __future__ import annotations

import json
from datetime import timedelta

import pytest
from django.utils import timezone

from studies.codes import completion_code, verify_code
from studies.models import Participant, Response, Study, Trial
from studies.services.mturk import TOO_FAST_REVIEW, mturk_verify_results

pytestmark = pytest.mark.django_db


def complete(client, study: Study, worker: str, assignment: str) -> str:
    r = client.post(
        f"/api/studies/{study.slug}/participants",
        data=json.dumps(
            {"workerId": worker, "assignmentId": assignment, "consent": True, "age": 30, "gender": "female"}
        ),
        content_type="application/json",
    )
    assert r.status_code == 201, r.content
    token = r.json()["token"]
    while True:
        nxt = client.get(f"/api/participants/{token}/next").json()
        if nxt.get("done"):
            return nxt["completion_code"]
        Trial.objects.filter(pk=nxt["trial"]["id"]).update(served_at=timezone.now() - timedelta(seconds=30))
        r = client.post(
            f"/api/participants/{token}/trials/{nxt['trial']['id']}",
            data=json.dumps(
                {"emotion": study.emotion_labels[0], "valence": 4, "arousal": 4, "response_ms": 900}
                | {"watched_to_end": True}
            ),
            content_type="application/json",
        )
        assert r.status_code == 201, r.content


def verdicts(study: Study, rows: list[tuple[str, str, str]]):
    text = "WorkerId,AssignmentId,Answer.surveycode\n" + "".join(f"{w},{a},{c}\n" for w, a, c in rows)
    return mturk_verify_results(study=study, csv_text=text)[1]


def test_a_valid_code_under_another_assignment_is_refused(client, live_study):
    code = complete(client, live_study, "W-1", "A-1")
    right, moved = verdicts(live_study, [("W-1", "A-1", code), ("W-1", "A-OTHER", code)])
    assert right.approve
    assert not moved.approve and not moved.review
    assert moved.reason == "The completion code belongs to another assignment."


def test_a_code_does_not_cross_studies_that_share_a_secret_and_the_worker(client, make_live_study):
    one, two = make_live_study(), make_live_study()
    Study.objects.filter(pk=two.pk).update(code_secret=one.code_secret)
    two.refresh_from_db()
    code_one = complete(client, one, "W-BOTH", "A-BOTH")
    code_two = complete(client, two, "W-BOTH", "A-BOTH")
    # Same worker, same assignment id, same secret: the studies differ only by their slug.
    p_two = Participant.objects.get(study=two, worker_id="W-BOTH")
    assert p_two.status == Participant.Status.COMPLETED and code_one != code_two
    (cross,) = verdicts(two, [("W-BOTH", "A-BOTH", code_one)])
    assert not cross.approve and cross.reason == "The completion code is not valid for this worker."
    (own,) = verdicts(two, [("W-BOTH", "A-BOTH", code_two)])
    assert own.approve
    assert not verify_code(
        code_one, secret=two.code_secret, study_slug=two.slug, participant_token=p_two.token
    )
    # Tokens are unique per participant, so at the service level the token alone already tells
    # the two apart; the slug is what refuses a code of the same token under the same secret.
    same_token = completion_code(secret=one.code_secret, study_slug=one.slug, participant_token=p_two.token)
    assert not verify_code(
        same_token, secret=two.code_secret, study_slug=two.slug, participant_token=p_two.token
    )


def test_a_batch_is_decided_in_a_fixed_number_of_queries(client, make_live_study, django_assert_num_queries):
    """A results CSV of hundreds of rows: the verdicts read the answer counts in the one query
    that loads the participants, not two more per row (the too-fast and catch-trial rules)."""
    study = make_live_study(target_per_group=20)
    rows = [(f"W-{i}", f"A-{i}", complete(client, study, f"W-{i}", f"A-{i}")) for i in range(6)]
    with django_assert_num_queries(1):
        decided = verdicts(study, rows)
    assert [v.approve for v in decided] == [True] * 6
    # The annotated counts decide as the per-participant ones do: answers marked too fast
    # put that participant (only) up for review.
    Response.objects.filter(participant__worker_id="W-3").update(too_fast=True)
    with django_assert_num_queries(1):
        decided = verdicts(study, rows)
    assert [v.review for v in decided] == [False, False, False, True, False, False]
    assert decided[3].reason == TOO_FAST_REVIEW
