"""Property-based fuzzing of the JSON API: no input may produce a 500.

Hypothesis drives Django's test client with arbitrary JSON documents, wrong types, huge
numbers, control characters and arbitrary path segments against every endpoint. The
OpenAPI schema's own examples are covered by the contract tests in test_api.py.
"""

from __future__ import annotations

import json
from urllib.parse import quote

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from studies.models import Response

pytestmark = pytest.mark.django_db

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=False)
    | st.text(max_size=40),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=12), children, max_size=4)
    ),
    max_leaves=12,
)
answer_like = st.fixed_dictionaries(
    {},
    optional={
        "emotion": json_values | st.sampled_from(["happiness", "neutral", "sadness"]),
        "valence": json_values | st.integers(-3, 10),
        "arousal": json_values | st.integers(-3, 10),
        "response_ms": json_values | st.integers(-10, 10**12),
        "watched_to_end": json_values | st.booleans(),
    },
)
enrol_like = st.fixed_dictionaries(
    {},
    optional={
        "workerId": json_values | st.text(max_size=200),
        "assignmentId": json_values,
        "hitId": json_values,
        "turkSubmitTo": json_values,
        "PROLIFIC_PID": json_values,
        "consent": json_values | st.just(True),
        "age": json_values | st.integers(0, 200),
        "gender": json_values | st.text(max_size=60),
    },
)
FUZZ = settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@FUZZ
@given(body=enrol_like, raw=st.binary(max_size=64), use_raw=st.booleans())
def test_enrol_never_500(client, live_study, body, raw, use_raw):
    data = raw if use_raw else json.dumps(body)
    r = client.post(
        f"/api/studies/{live_study.slug}/participants", data=data, content_type="application/json"
    )
    assert r.status_code < 500, r.content
    assert r.status_code in (200, 201) or "error" in r.json()


@FUZZ
@given(body=answer_like, trial_offset=st.integers(-(2**64), 2**64), token_junk=st.text(max_size=80))
def test_submit_and_next_never_500(client, live_study, body, trial_offset, token_junk):
    token = client.post(
        f"/api/studies/{live_study.slug}/participants",
        data=json.dumps({"workerId": "FUZZ", "consent": True, "age": 30, "gender": "female"}),
        content_type="application/json",
    ).json()["token"]
    nxt = client.get(f"/api/participants/{token}/next")
    assert nxt.status_code < 500
    trial_id = nxt.json()["trial"]["id"] if "trial" in nxt.json() else 1
    for path_token, tid in (
        (token, trial_id),
        (token, abs(trial_id + trial_offset)),
        (quote(token_junk, safe="") or "x", trial_id),
    ):
        r = client.post(
            f"/api/participants/{path_token}/trials/{tid}",
            data=json.dumps(body),
            content_type="application/json",
        )
        assert r.status_code < 500, (path_token, tid, body, r.content)
        r = client.get(f"/api/participants/{path_token}/next")
        assert r.status_code < 500
    # Whatever was sent, at most one response per trial exists.
    assert Response.objects.filter(trial_id=trial_id).count() <= 1
