"""Media in an S3 bucket (a real S3 API: moto's standalone server), and the filesystem's offload.

Every test here runs the real code path against the real API: the job renders a real motion
and uploads it, the participant API hands out presigned URLs a plain HTTP client fetches
with a range, a private file is refused without its signature, and backup/restore list and
copy the bucket's objects.
"""

from __future__ import annotations

import base64
import hashlib
import json
import urllib.error
import urllib.request
from email.message import Message
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest
from django.conf import settings
from django.core.management import call_command

from studies import media_store
from studies.models import Clip, Report, StimulusJob, Study
from studies.services.resampling import run_execute, run_request
from studies.services.stimuli import job_run

pytestmark = pytest.mark.django_db

SMALL = [160, 120]


def _fetch(url: str, **headers) -> tuple[int, bytes, Message]:
    request = urllib.request.Request(url, headers=headers)
    try:
        with urllib.request.urlopen(request, timeout=20) as response:
            return response.status, response.read(), response.headers
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read(), exc.headers


def _objects(client, bucket: str) -> dict[str, dict]:
    pages = client.get_paginator("list_objects_v2").paginate(Bucket=bucket)
    return {item["Key"]: item for page in pages for item in page.get("Contents", [])}


def _local_media() -> list[Path]:
    root = Path(settings.MEDIA_ROOT)
    return [p for p in root.rglob("*") if p.is_file()] if root.exists() else []


@pytest.fixture
def mocap_job(s3_media, demo_database, make_live_study):
    """A queued job rendering one real demo-actor recording (small) into a clip of a study."""
    study = make_live_study(n_groups=1, n_clips=1)
    group, record = study.groups.first(), demo_database.records.order_by("pk").first()
    clip = Clip.objects.create(
        group=group,
        name="mocap walk",
        intended_emotion=record.emotion,
        source=Clip.Source.MOCAP,
        representation=Clip.Representation.STICK,
        source_record=record,
    )
    return StimulusJob.objects.create(clip=clip, record=record, params={"style": "stick", "size": SMALL})


def test_a_rendered_clip_lands_in_the_bucket_with_its_checksum_not_on_disk(s3_media, mocap_job):
    before = set(_local_media())
    job = job_run(job=mocap_job)
    assert job.status == StimulusJob.Status.DONE, job.error
    clip = Clip.objects.get(pk=job.clip_id)
    assert clip.is_ready and clip.renditions == ["mp4"]
    objects = _objects(s3_media.client, s3_media.bucket)
    mp4 = clip.video.name[: -len(".webm")] + ".mp4"
    assert {clip.video.name, mp4, clip.poster.name} <= set(objects)
    body = s3_media.client.get_object(Bucket=s3_media.bucket, Key=clip.video.name)["Body"].read()
    assert hashlib.sha256(body).hexdigest() == clip.checksum
    head = s3_media.client.head_object(Bucket=s3_media.bucket, Key=clip.video.name, ChecksumMode="ENABLED")
    assert base64.b64decode(head["ChecksumSHA256"]).hex() == clip.checksum
    assert set(_local_media()) == before  # nothing of it under MEDIA_ROOT
    # Bucket records (the demo actor's BVH files) are there too, and none on the disk.
    assert any(k.startswith("mocap/") and k.endswith(".bvh") for k in objects)


def test_a_damaged_upload_fails_the_job_and_the_clip_is_not_ready(s3_media, mocap_job, monkeypatch):
    real_put = media_store._put

    def damaging_put(client, *, bucket, key, body, **extra):
        data = body.read()
        if key.endswith(".webm"):  # the bytes change on the way: the stored object is not the file
            data = data[:-10] + b"0123456789"
        real_put(client, bucket=bucket, key=key, body=data, **extra)

    monkeypatch.setattr(media_store, "_put", damaging_put)
    job = job_run(job=mocap_job)
    assert job.status == StimulusJob.Status.FAILED
    assert "MediaIntegrityError" in job.error and "damaged or replaced" in job.error
    clip = Clip.objects.get(pk=job.clip_id)
    assert not clip.is_ready and not clip.checksum
    # The damaged object is gone: a retry renders again instead of taking it as finished.
    monkeypatch.setattr(media_store, "_put", real_put)
    assert job_run(job=job).status == StimulusJob.Status.DONE
    assert Clip.objects.get(pk=job.clip_id).is_ready


def _trial(client, study: Study) -> dict:
    enrol = client.post(
        f"/api/studies/{study.slug}/participants",
        data=json.dumps(
            {"workerId": "W-S3", "assignmentId": "A-S3", "consent": True, "age": 30, "gender": "x"}
        ),
        content_type="application/json",
    )
    assert enrol.status_code in (200, 201), enrol.content
    nxt = client.get(f"/api/participants/{enrol.json()['token']}/next")
    assert nxt.status_code == 200, nxt.content
    return nxt.json()["trial"]


def test_participants_get_presigned_urls_that_serve_ranges(client, s3_media, mocap_job, monkeypatch):
    job = job_run(job=mocap_job)
    clip = Clip.objects.get(pk=job.clip_id)
    study = clip.group.study
    Clip.objects.filter(group__study=study).exclude(pk=clip.pk).delete()  # its one clip
    signed = []
    real_url = media_store.MediaS3Storage.url
    monkeypatch.setattr(
        media_store.MediaS3Storage,
        "url",
        lambda self, name, *a, **k: signed.append(name) or real_url(self, name, *a, **k),
    )
    trial = _trial(client, study)
    # One signature per object in a trial's payload (clip_url, sources and preloads share it).
    mp4 = clip.video.name.removesuffix(".webm") + ".mp4"
    assert signed.count(clip.video.name) == signed.count(mp4) == 1, signed
    urls = [trial["clip_url"], *(s["url"] for s in trial["sources"])]
    assert [s["type"].split(";")[0] for s in trial["sources"]] == ["video/mp4", "video/webm"]
    for url in urls:
        assert url.startswith(s3_media.endpoint) and "X-Amz-Signature=" in url
        assert "X-Amz-Expires=21600" in url  # a session's length (6 h)
        status, body, headers = _fetch(url, Range="bytes=0-99")
        assert status == 206 and len(body) == 100, (status, body[:200])
        assert headers["Content-Range"].startswith("bytes 0-99/")
    status, body, _ = _fetch(trial["clip_url"])
    assert status == 200 and hashlib.sha256(body).hexdigest() == clip.checksum
    # The app's own media route only points there.
    name = urlsplit(trial["clip_url"]).path.split(f"/{s3_media.bucket}/", 1)[1]
    assert client.get(f"/media/{name}").status_code == 302


def test_the_participant_page_allows_the_bucket_origin_only_in_s3_mode(
    client, live_study, settings, s3_media
):
    page = client.get(f"/s/{live_study.slug}/")
    csp = page.headers.get("Content-Security-Policy", "")
    assert "media-src 'self' " + s3_media.endpoint in csp


def test_the_filesystem_csp_names_no_other_origin(client, live_study):
    csp = client.get(f"/s/{live_study.slug}/").headers.get("Content-Security-Policy", "")
    # By directive: django-csp does not keep one order (the last directive has no ";").
    directives = {d.split()[0]: d.split()[1:] for d in csp.split(";") if d.strip()}
    assert directives["media-src"] == ["'self'"] and directives["img-src"] == ["'self'", "data:"]


def test_private_files_need_a_signature_from_the_admin(client, s3_media, demo_database, staff_user):
    record = demo_database.records.first()
    key = record.file
    plain = f"{s3_media.endpoint}/{s3_media.bucket}/{key}"
    assert _fetch(plain)[0] == 403  # the bucket is private
    assert "Signature" not in media_store.public_url(key)  # only public names are ever signed
    assert _fetch(media_store.public_url(key))[0] == 403
    signed = media_store.private_url(key, download_name="a.bvh", inline=False)
    status, body, headers = _fetch(signed)
    assert status == 200 and body.startswith(b"HIERARCHY")
    assert "attachment" in headers.get("Content-Disposition", "")


def test_admin_report_files_come_from_the_bucket_only_with_permission(
    client, s3_media, make_live_study, staff_user, django_capture_on_commit_callbacks
):
    from tests.studies.test_reports import crowd

    before = set(_local_media())
    study = make_live_study(n_groups=2, n_clips=3, target_per_group=4)
    with django_capture_on_commit_callbacks(execute=True):
        crowd(study, 8, rng=np.random.default_rng(3), accuracy_by_group={"group 1": 0.9, "group 2": 0.5})
    report = Report.objects.get(study=study)
    assert report.status == Report.Status.DONE, report.error
    keys = set(_objects(s3_media.client, s3_media.bucket))
    assert f"{report.directory}/report.html" in keys and f"{report.directory}/anova.csv" in keys
    assert set(_local_media()) == before
    base = f"/admin/studies/report/{report.pk}/files/"
    assert client.get(base + "anova.csv").status_code == 302  # to the login page
    assert "/admin/login/" in client.get(base + "anova.csv")["Location"]
    client.force_login(staff_user)
    redirect = client.get(base + "anova.csv")
    assert redirect.status_code == 302 and redirect["Location"].startswith(s3_media.endpoint)
    status, body, headers = _fetch(redirect["Location"])
    assert status == 200 and b"accuracy" in body and "attachment" in headers["Content-Disposition"]
    html = client.get(base + "report.html")  # from the app, under its sandboxing CSP
    assert html.status_code == 200 and b"<html" in b"".join(html.streaming_content).lower()
    assert html["Content-Security-Policy"].startswith("sandbox")


def test_a_resampling_run_works_with_s3_media(s3_media, demo_database):
    before = set(_local_media())
    record = demo_database.records.order_by("pk").first()
    run = run_request(database=demo_database, actor=record.actor, emotion=record.emotion, n_frames=2_000)
    run = run_execute(run=run)
    assert run.status == run.Status.DONE
    keys = set(_objects(s3_media.client, s3_media.bucket))
    assert f"{run.output}/manifest.json" in keys
    candidates = list(run.candidates.all())
    assert len(candidates) == 8
    for cand in candidates:
        assert cand.file in keys and cand.preview.name in keys
    assert set(_local_media()) == before
    again = run_execute(run=run)  # a re-run finds the finished output in the bucket
    assert again.status == run.Status.DONE and again.output == run.output


@pytest.mark.django_db(transaction=True)  # flush and loaddata, as the commands run in production
def test_backup_then_restore_round_trips_the_bucket(s3_media, tmp_path, make_live_study, settings):
    from django.test.utils import override_settings

    study = make_live_study(n_groups=2, n_clips=2)
    before = {
        k: s3_media.client.get_object(Bucket=s3_media.bucket, Key=k)["Body"].read()
        for k in _objects(s3_media.client, s3_media.bucket)
    }
    assert len(before) == 4
    call_command("backup", str(tmp_path / "backup"))
    manifest = json.loads((tmp_path / "backup" / "manifest.json").read_text())
    assert {f["path"] for f in manifest["files"]} == set(before)
    call_command("flush", "--noinput")

    # Into a new, empty bucket.
    fresh = s3_media.bucket + "-restored"
    s3_media.client.create_bucket(Bucket=fresh)
    from webapp.settings.base import media_storage

    with override_settings(STORAGES={**settings.STORAGES, "default": media_storage(fresh)}):
        call_command("restore", str(tmp_path / "backup"))
        after = {
            k: s3_media.client.get_object(Bucket=fresh, Key=k)["Body"].read()
            for k in _objects(s3_media.client, fresh)
        }
        assert after == before
        restored = Study.objects.get(slug=study.slug)
        for clip in Clip.objects.filter(group__study=restored):
            assert media_store.checksum(clip.video.name) == clip.checksum


# -- the filesystem: the web server sends the files (X-Accel-Redirect, X-Sendfile) ---------------


def test_filesystem_clips_go_out_through_x_accel_redirect(client, live_study, settings):
    clip = Clip.objects.filter(group__study=live_study).first()
    default = client.get(clip.video.url, HTTP_RANGE="bytes=0-9")
    assert default.status_code == 206 and "X-Accel-Redirect" not in default  # today's view by default
    settings.KINOPSIS_MEDIA_ACCEL_REDIRECT = "/protected-media/"
    response = client.get(clip.video.url)
    assert response.status_code == 200 and response.content == b""
    assert response["X-Accel-Redirect"] == f"/protected-media/{clip.video.name}"
    assert response["Content-Type"] == "video/webm" and "public" in response["Cache-Control"]
    assert client.get("/media/clips/" + "0" * 32 + ".webm").status_code == 404  # still checked first
    assert client.get("/media/reports/x/report.html").status_code == 404  # and private stays private
    settings.KINOPSIS_MEDIA_ACCEL_REDIRECT = ""
    settings.KINOPSIS_MEDIA_X_SENDFILE = True
    sendfile = client.get(clip.video.url)
    assert sendfile["X-Sendfile"] == str(Path(settings.MEDIA_ROOT, clip.video.name))


def test_nginx_serves_the_internal_location_from_the_media_folder():
    conf = (Path(__file__).resolve().parents[2] / "deploy" / "nginx.conf").read_text()
    block = conf.split("location /protected-media/", 1)[1].split("}", 1)[0]
    assert "internal;" in block and "alias" in block


def test_a_cdn_base_url_serves_the_public_names_only(s3_media, settings, make_live_study):
    from webapp.settings.base import media_origins

    settings.KINOPSIS_MEDIA_CDN_URL = "https://cdn.example.org/media"
    clip = Clip.objects.filter(group__study=make_live_study(n_groups=1, n_clips=1)).get()
    assert clip.video.url == f"https://cdn.example.org/media/{clip.video.name}"
    assert media_store.public_url("reports/x/report.html").startswith(s3_media.endpoint)
    origins = media_origins(s3_media.bucket, cdn_url=settings.KINOPSIS_MEDIA_CDN_URL, environ={})
    assert origins[0] == "https://cdn.example.org"
    assert f"https://{s3_media.bucket}.s3.amazonaws.com" in origins
    assert media_origins("", cdn_url="https://cdn.example.org") == []  # the filesystem: none


@pytest.mark.parametrize("module", ["production", "test", "local"])
def test_every_environment_keeps_the_bucket_when_it_is_set(module):
    import os
    import subprocess
    import sys

    env = {**os.environ, "KINOPSIS_MEDIA_BUCKET": "lab-media", "DJANGO_SECRET_KEY": "x" * 50}
    code = (
        f"import webapp.settings.{module} as s; print(s.STORAGES['default']['BACKEND'], "
        "s.STORAGES['default']['OPTIONS']['bucket_name'])"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["studies.media_store.MediaS3Storage", "lab-media"]
