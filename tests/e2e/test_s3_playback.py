"""A participant's page in S3 mode: Chromium plays the presigned clip from the bucket to `ended`.

The bucket is a real S3 API (moto's server); the page's Content-Security-Policy must let the
browser load media from the bucket's origin, and nothing else is relaxed.
"""

from __future__ import annotations

import pytest

from studies.models import Participant

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]

RECORD = """
window.__ended = [];
window.__violations = [];
document.addEventListener("securitypolicyviolation", (e) => {
  window.__violations.push(e.violatedDirective + " " + e.blockedURI);
});
document.addEventListener("ended", (e) => {
  if (e.target.id === "clip") window.__ended.push(e.target.currentSrc);
}, true);
"""


def test_a_participant_plays_the_presigned_clip_from_the_bucket(page, live_server, s3_media, make_live_study):
    study = make_live_study(n_groups=1, n_clips=1, repetitions=1)
    page.add_init_script(RECORD)
    landing = page.goto(f"{live_server.url}/s/{study.slug}/?workerId=S3WORKER&assignmentId=S3A&hitId=S3H")
    assert f"media-src 'self' {s3_media.endpoint}" in landing.headers["content-security-policy"]
    page.get_by_label("I have read the information above and agree to take part.").check()
    page.get_by_label("Age (years)").fill("31")
    page.get_by_label("Gender").select_option("female")
    page.get_by_role("button", name="Continue").click()
    page.wait_for_url("**/p/*/")
    assert Participant.objects.filter(study=study).count() == 1
    page.get_by_role("button", name="Start").click()
    page.wait_for_function("() => window.__ended.length === 1", timeout=30_000)
    (src,) = page.evaluate("window.__ended")
    assert src.startswith(f"{s3_media.endpoint}/{s3_media.bucket}/clips/") and "X-Amz-Signature=" in src
    assert page.evaluate("window.__violations") == []
