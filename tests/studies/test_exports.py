"""The export's codebook and the report as the experimenter finds them on the study page."""

from __future__ import annotations

import csv
import json

import pytest
from django.contrib.auth.models import Permission, User
from django.core.management import call_command

from studies.models import Report
from studies.selectors import EXPORT_COLUMNS

pytestmark = pytest.mark.django_db


def test_export_command_writes_a_codebook_describing_every_column(live_study, tmp_path):
    out = tmp_path / "responses.csv"
    call_command("export_responses", live_study.slug, str(out))
    package = json.loads((tmp_path / "datapackage.json").read_text())
    resource = package["resources"][0]
    assert resource["path"] == "responses.csv"
    fields = {f["name"]: f for f in resource["schema"]["fields"]}
    assert list(fields) == EXPORT_COLUMNS == next(csv.reader(out.open()))
    undocumented = [name for name, f in fields.items() if not f.get("description")]
    assert undocumented == []
    assert fields["chosen_emotion"]["constraints"]["enum"] == live_study.emotion_labels
    assert fields["hidden_ms"]["unit"] == "milliseconds"


def test_codebook_download_needs_the_export_permission(client, live_study):
    user = User.objects.create_user("viewer", "v@example.org", "a-Codebook-passphrase-2", is_staff=True)
    user.user_permissions.add(Permission.objects.get(codename="view_study"))
    client.force_login(user)
    url = f"/admin/studies/study/{live_study.pk}/codebook/"
    assert client.get(url).status_code == 403
    user.user_permissions.add(Permission.objects.get(codename="export_responses"))
    r = client.get(url)
    assert r.status_code == 200 and r["Content-Disposition"].startswith("attachment")
    assert json.loads(r.content)["name"] == live_study.slug


def test_the_study_page_shows_a_failed_reports_reason(client, live_study, staff_user):
    Report.objects.create(
        study=live_study,
        status=Report.Status.FAILED,
        error="ValueError: the export has clips of 1 intended emotion(s)",
    )
    client.force_login(staff_user)
    page = client.get(f"/admin/studies/study/{live_study.pk}/change/").content.decode()
    assert "report failed: ValueError: the export has clips of 1 intended emotion(s)" in page


def test_reports_are_read_only_and_made_by_the_system(client, live_study, staff_user):
    client.force_login(staff_user)
    assert client.get("/admin/studies/report/add/").status_code == 403
    report = Report.objects.create(
        study=live_study, status=Report.Status.DONE, directory="reports/x/1", html="reports/x/1/report.html"
    )
    page = client.get(f"/admin/studies/report/{report.pk}/change/").content.decode()
    assert 'name="_save"' not in page and 'name="dispatched_at"' not in page
    assert f"/admin/studies/report/{report.pk}/files/report.html" in page  # never the public /media/ path


def test_a_study_is_not_offered_as_exclusive_with_itself(client, make_live_study, staff_user):
    one, two = make_live_study(), make_live_study()
    client.force_login(staff_user)
    page = client.get(f"/admin/studies/study/{one.pk}/change/").content.decode()
    select = page[page.index('name="exclusive_with"') :]
    select = select[: select.index("</select>")]
    assert f'value="{two.pk}"' in select and f'value="{one.pk}"' not in select
    assert "Kinopsis" in page and "Django administration" not in page


# --- Streamed exports (issue 14): constant memory, under WSGI and ASGI ----------------------------


def _answered(client, study, n):
    from tests.studies.test_admin import complete_participant

    for i in range(n):
        complete_participant(client, study, f"WS{i}", f"AS{i}")


def test_the_export_is_streamed_in_chunks_of_rows(client, live_study):
    import io

    from studies.selectors import iter_responses_csv, write_responses_csv

    _answered(client, live_study, 3)  # 12 responses
    chunks = list(iter_responses_csv(studies=[live_study], rows_per_chunk=5))
    assert [c.count("\n") for c in chunks] == [1, 5, 5, 2]  # the header, then at most 5 rows each
    whole = io.StringIO()
    assert write_responses_csv(whole, study=live_study) == 12
    assert "".join(chunks) == whole.getvalue()


def test_the_admin_download_streams_under_wsgi_and_asgi(client, live_study, staff_user):
    from asgiref.sync import async_to_sync
    from django.http import StreamingHttpResponse
    from django.test import AsyncClient

    _answered(client, live_study, 2)
    client.force_login(staff_user)
    url = f"/admin/studies/study/{live_study.pk}/export/"
    wsgi = client.get(url)
    assert isinstance(wsgi, StreamingHttpResponse) and not wsgi.is_async
    wsgi_text = b"".join(wsgi.streaming_content).decode()
    assert wsgi_text.count("\n") == 1 + 8 and "no-store" in wsgi["Cache-Control"]

    async def over_asgi() -> tuple[bool, str]:
        asgi = AsyncClient()
        await asgi.aforce_login(staff_user)
        resp = await asgi.get(url)
        return resp.is_async, b"".join([part async for part in resp.streaming_content]).decode()

    # An async iterator: Django would otherwise read a synchronous one whole into memory.
    is_async, asgi_text = async_to_sync(over_asgi)()
    assert is_async and asgi_text == wsgi_text


def _answer_every_trial(study, worker: str, **viewing) -> None:
    from django.utils import timezone

    from studies.models import Response, Trial
    from studies.services.participants import PlatformIds, participant_enrol

    person, _ = participant_enrol(
        study=study, platform_ids=PlatformIds(worker_id=worker), consent=True, age=30, gender="female"
    )
    for trial in Trial.objects.filter(participant=person).select_related("clip"):
        Response.objects.create(
            trial=trial,
            participant=person,
            clip=trial.clip,
            repetition=trial.repetition,
            position=trial.position,
            chosen_emotion=trial.clip.intended_emotion,
            valence=4,
            arousal=3,
            response_ms=1500,
            watched_to_end=True,
            too_fast=False,
            served_at=timezone.now(),
            **viewing,
        )


def test_the_codebook_from_a_few_rows_is_the_codebook_of_the_whole_export(live_study):
    """export_codebook streams the rows and keeps a few: the descriptor the whole frame gives."""
    from analysis.codebook import export_datapackage
    from studies.selectors import export_codebook, responses_frame

    _answer_every_trial(live_study, "CB1")
    _answer_every_trial(live_study, "CB2", viewport_width=800, device_pixel_ratio=1.5)
    _answer_every_trial(live_study, "CB3", viewport_width=1024)
    full = export_datapackage(
        responses_frame(study=live_study),
        name=live_study.slug,
        title=live_study.name,
        path="responses.csv",
        labels=list(live_study.emotion_labels),
    )
    assert export_codebook(study=live_study) == full
