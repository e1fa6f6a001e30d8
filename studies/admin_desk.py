"""The experimenter's desk: the study page's panel, its buttons and the live dashboard.

``StudyDeskMixin`` is one of ``StudyAdmin``'s bases. It puts above the study's settings what
a researcher runs the study from: the status, the conditions with their live progress, the
clips (poster, emotion, duration, status) with a compact form to add one, the report, and
buttons for every step (preview, launch, close, dashboard, export, report, verify codes,
publish, duplicate). Every view checks its permission (``admin_view`` checks only
``is_staff``) and calls a service; the dashboard's figures come from ``studies.dashboard``.
"""

from __future__ import annotations

from django.contrib import admin, messages
from django.core.exceptions import PermissionDenied
from django.http import HttpRequest, HttpResponse, HttpResponseNotAllowed, JsonResponse
from django.shortcuts import get_object_or_404, redirect, render
from django.urls import path, reverse
from django.utils import timezone
from django.utils.html import format_html, format_html_join

from studies.dashboard import study_dashboard, study_timeline, timeline_svg
from studies.forms import ClipQuickAddForm
from studies.models import Clip, Report, StimulusJob, Study
from studies.selectors import study_generation_progress, study_progress
from studies.services import ServiceError
from studies.services.reports import report_request
from studies.services.studies import study_close, study_duplicate, study_launch, study_missing_clips

__all__ = ["StudyDeskMixin", "report_state", "generation_state", "duration_text"]


def _require(request: HttpRequest, perm: str) -> None:
    if not request.user.has_perm(perm):
        raise PermissionDenied


def duration_text(seconds: float | None) -> str:
    """``754.2`` -> ``'12 min 34 s'``; None -> ``'–'``."""
    if seconds is None:
        return "–"
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def _share(value: float | None) -> str:
    return "–" if value is None else f"{value:.0%}"


def report_state(study: Study) -> dict:
    """The newest report: ``status`` (none, queued, running, done, failed), a ``label``, the
    ``url`` of its page when built and the ``error`` when it failed."""
    report = study.reports.order_by("-created_at").first() if study.pk else None
    if report is None:
        return {"status": "none", "label": "no report yet", "url": "", "error": ""}
    if report.status == Report.Status.DONE:
        when = timezone.localtime(report.finished_at).strftime("%d %b %Y %H:%M") if report.finished_at else ""
        return {
            "status": "done",
            "label": f"built {when} from {report.n_participants} participant(s)",
            "url": reverse("admin:studies_report_file", args=[report.pk, "report.html"]),
            "error": "",
        }
    if report.status == Report.Status.FAILED:
        return {"status": "failed", "label": "report failed", "url": "", "error": report.error[:500]}
    since = timezone.localtime(report.created_at).strftime("%H:%M")
    label = "building on a worker" if report.status == Report.Status.RUNNING else "queued for a worker"
    return {"status": report.status, "label": f"{label} (since {since})…", "url": "", "error": ""}


def generation_state(study: Study) -> dict | None:
    """The study's stimulus generation for the desk (``studies.progress``), or None when it
    has none (clips uploaded by hand)."""
    progress = study_generation_progress(study=study, now=timezone.now())
    return progress.as_dict() if progress.total else None


def _first_problems(problems: list[str], *, shown: int = 3) -> list[str]:
    # A study being generated misses every clip (110 for the paper's): the note names a few
    # and counts the rest, so the progress and the buttons stay in view.
    if len(problems) <= shown + 1:
        return problems
    return [*problems[:shown], f"and {len(problems) - shown} more"]


def _clip_status(clip: Clip) -> tuple[str, str]:
    """(css class, text) of a clip's state on the desk."""
    job = getattr(clip, "job", None)
    if clip.is_ready:
        return "ok", "ready"
    if job is not None and job.status == StimulusJob.Status.FAILED:
        return "bad", f"generation failed: {job.error[:120]}"
    if job is not None:
        return "wait", "generating…" if job.status == StimulusJob.Status.RUNNING else "queued"
    return "bad", "no video yet"


class StudyDeskMixin:
    """The desk's panel on the study page, its buttons and views, and the dashboard."""

    change_form_template = "admin/studies/study/change_form.html"

    def get_urls(self):
        def view(func, route: str, name: str):
            return path(route, self.admin_site.admin_view(func), name=f"studies_study_{name}")

        return [
            view(self.desk_launch_view, "<int:pk>/launch/", "launch"),
            view(self.desk_close_view, "<int:pk>/close/", "close"),
            view(self.desk_report_view, "<int:pk>/build-report/", "build_report"),
            view(self.desk_duplicate_view, "<int:pk>/duplicate/", "duplicate"),
            view(self.desk_add_clip_view, "<int:pk>/add-clip/", "add_clip"),
            view(self.desk_progress_view, "<int:pk>/progress.json", "progress"),
            view(self.dashboard_view, "<int:pk>/dashboard/", "dashboard"),
            view(self.dashboard_plot_view, "<int:pk>/dashboard/timeline.svg", "dashboard_plot"),
        ] + super().get_urls()

    # --- the study list -------------------------------------------------------------------

    @admin.display(description="study", ordering="name")
    def study_name(self, obj: Study) -> str:
        platform = {Study.Platform.MTURK: "MTurk", Study.Platform.PROLIFIC: "Prolific"}
        return format_html(
            '{}<span class="desk-slug">{} · {}</span>',
            obj.name,
            obj.slug,
            platform.get(obj.platform, "direct link"),
        )

    @admin.display(description="status", ordering="status")
    def status_badge(self, obj: Study) -> str:
        return format_html('<span class="desk-badge desk-{}">{}</span>', obj.status, obj.get_status_display())

    @admin.display(description="completed / target")
    def progress_bars(self, obj: Study) -> str:
        rows = study_progress(study=obj)
        if not rows:
            return "no condition yet"
        bars = format_html_join(
            "",
            '<span class="desk-mini-name" title="{}">{}</span>'
            '<progress value="{}" max="{}"></progress><span>{}/{}</span>',
            (
                (r["group"], r["group"], min(r["completed"], r["target"]), max(r["target"], 1))
                + (r["completed"], r["target"])
                for r in rows
            ),
        )
        return format_html('<div class="desk-mini">{}</div>', bars)

    @admin.display(description="")
    def desk_links(self, obj: Study) -> str:
        return format_html(
            '<a href="{}">dashboard</a><br><a href="{}" target="_blank">preview</a>',
            reverse("admin:studies_study_dashboard", args=[obj.pk]),
            reverse("admin:studies_study_preview", args=[obj.pk]),
        )

    # --- the study page -------------------------------------------------------------------

    def change_view(self, request, object_id, form_url="", extra_context=None):
        study = self.get_object(request, object_id)
        extra = dict(extra_context or {})
        if study is not None:
            extra["desk"] = self.desk_context(request, study)
        return super().change_view(request, object_id, form_url, extra_context=extra)

    def desk_context(self, request: HttpRequest, study: Study) -> dict:
        user = request.user
        can = {
            "change": user.has_perm("studies.change_study"),
            "add_study": user.has_perm("studies.add_study"),
            "export": user.has_perm("studies.export_responses"),
            "verify": user.has_perm("studies.verify_completions"),
            "report": user.has_perm("studies.view_report"),
            "add_clip": user.has_perm("studies.add_clip"),
        }
        clips = (
            Clip.objects.filter(group__study=study)
            .select_related("group", "job")
            .order_by("group__order", "group_id", "id")
        )
        clip_rows = []
        for clip in clips:
            css, text = _clip_status(clip)
            clip_rows.append(
                {
                    "clip": clip,
                    "url": reverse("admin:studies_clip_change", args=[clip.pk]),
                    "poster": clip.poster.url if clip.poster else "",
                    "video": clip.video.url if clip.video and not clip.poster else "",
                    "duration": f"{clip.duration_s:.1f} s" if clip.duration_s else "–",
                    "status_class": css,
                    "status": text,
                }
            )
        progress = study_progress(study=study)
        for row in progress:
            row["pct"] = min(100, round(100 * row["completed"] / row["target"])) if row["target"] else 0
        is_draft = study.status == Study.Status.DRAFT
        publish = None
        if study.platform == Study.Platform.MTURK:
            publish = ("Publish on MTurk", reverse("admin:studies_study_mturk_publish", args=[study.pk]))
        elif study.platform == Study.Platform.PROLIFIC:
            publish = (
                "Create the Prolific draft",
                reverse("admin:studies_study_prolific_publish", args=[study.pk]),
            )
        landing = reverse("studies:landing", args=[study.slug])
        return {
            "study": study,
            "can": can,
            "is_draft": is_draft,
            "is_live": study.status == Study.Status.LIVE,
            "problems": _first_problems(study_missing_clips(study=study)) if is_draft else [],
            "progress": progress,
            "clips": clip_rows,
            "report": report_state(study),
            "generation": generation_state(study),
            "publish": publish,
            "landing": landing,
            "launched": study.launched_at,
            "closed": study.closed_at,
            "clip_form": ClipQuickAddForm(study=study, prefix="clip")
            if is_draft and can["add_clip"] and progress
            else None,
            "urls": {
                name: reverse(f"admin:studies_study_{name}", args=[study.pk])
                for name in (
                    "preview",
                    "launch",
                    "close",
                    "build_report",
                    "duplicate",
                    "add_clip",
                    "progress",
                    "dashboard",
                    "export",
                    "codebook",
                    "verify_mturk",
                )
            },
        }

    # --- the buttons ----------------------------------------------------------------------

    def _post_study(self, request: HttpRequest, pk: int, perm: str) -> Study:
        _require(request, perm)
        return get_object_or_404(Study, pk=pk)

    def _back(self, study: Study) -> HttpResponse:
        return redirect("admin:studies_study_change", study.pk)

    def desk_launch_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        if request.method != "POST":
            return HttpResponseNotAllowed(["POST"])
        study = self._post_study(request, pk, "studies.change_study")
        try:
            study_launch(study=study)
        except ServiceError as exc:
            self.message_user(request, exc.message, level=messages.ERROR)
        else:
            self.message_user(request, f"{study} is live: the participant link takes participants now.")
        return self._back(study)

    def desk_close_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        if request.method != "POST":
            return HttpResponseNotAllowed(["POST"])
        study = self._post_study(request, pk, "studies.change_study")
        study_close(study=study, trigger="closed by experimenter")
        self.message_user(request, f"{study} is closed; its report is being built on a worker.")
        return self._back(study)

    def desk_report_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        if request.method != "POST":
            return HttpResponseNotAllowed(["POST"])
        study = self._post_study(request, pk, "studies.change_study")
        report_request(study=study, trigger="on demand")
        self.message_user(request, "The report is being built on a worker; this page shows when it is ready.")
        return self._back(study)

    def desk_duplicate_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        if request.method != "POST":
            return HttpResponseNotAllowed(["POST"])
        study = self._post_study(request, pk, "studies.add_study")
        try:
            copy = study_duplicate(study=study)
        except ServiceError as exc:
            self.message_user(request, exc.message, level=messages.ERROR)
            return self._back(study)
        self.message_user(
            request,
            f"{copy} is a new draft with the design, conditions and clips of {study} "
            "(the same video files); rename it and change what differs.",
        )
        return self._back(copy)

    def desk_add_clip_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        if request.method != "POST":
            return HttpResponseNotAllowed(["POST"])
        study = self._post_study(request, pk, "studies.add_clip")
        if study.status != Study.Status.DRAFT:
            self.message_user(
                request,
                "Clips are added while the study is a draft (its design is frozen once live).",
                level=messages.ERROR,
            )
            return self._back(study)
        form = ClipQuickAddForm(request.POST, request.FILES, study=study, prefix="clip")
        if form.is_valid():
            clip = form.save()
            self.message_user(
                request,
                f"Added {clip.name} ({clip.intended_emotion}, {clip.duration_s:.1f} s) to {clip.group.name}.",
            )
        else:
            for field, errors in form.errors.items():
                label = form.fields[field].label if field in form.fields else ""
                prefix = f"{label}: " if label else ""
                for error in errors:
                    self.message_user(request, f"Clip not added: {prefix}{error}", level=messages.ERROR)
        return self._back(study)

    def desk_progress_view(self, request: HttpRequest, pk: int) -> JsonResponse:
        """Live figures for the study page (polled by ``studies/desk.js``)."""
        _require(request, "studies.view_study")
        study = get_object_or_404(Study, pk=pk)
        return JsonResponse(
            {
                "status": study.status,
                "groups": study_progress(study=study),
                "report": report_state(study),
                "generation": generation_state(study),
            }
        )

    # --- the dashboard --------------------------------------------------------------------

    def dashboard_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        _require(request, "studies.view_study")
        study = get_object_or_404(Study, pk=pk)
        data = study_dashboard(study=study)
        funnel = data["funnel"]
        top = max([s["count"] for s in funnel] + [1])
        for step in funnel:
            step["pct"] = round(100 * step["count"] / top)
            step["of_previous_text"] = _share(step["of_previous"])
        progress = {r["group"]: r for r in study_progress(study=study)}
        groups = [
            {
                "name": row["group"],
                "enrolled": len(row["enrolled"]),
                "completed": len(row["completed"]),
                "target": row["target"],
                "pct": min(100, round(100 * len(row["completed"]) / row["target"])) if row["target"] else 0,
                "median": duration_text(data["timing"]["per_group"].get(row["group"])),
                "active": progress.get(row["group"], {}).get("active", 0),
            }
            for row in data["timeline"]
        ]
        q = data["quality"]
        context = {
            **self.admin_site.each_context(request),
            "opts": self.model._meta,
            "original": study,
            "study": study,
            "title": f"Dashboard: {study}",
            "funnel": funnel,
            "landing_missing": funnel[0]["count"] < funnel[1]["count"],
            "groups": groups,
            "timing": data["timing"],
            "median": duration_text(data["timing"]["median_s"]),
            "quality": q,
            "too_fast_share": _share(q["too_fast_share"]),
            "abandonment_share": _share(q["abandonment_share"]),
            "plot_url": reverse("admin:studies_study_dashboard_plot", args=[study.pk]),
            "study_url": reverse("admin:studies_study_change", args=[study.pk]),
            "updated": timezone.localtime(),
        }
        return render(request, "admin/studies/study/dashboard.html", context)

    def dashboard_plot_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        _require(request, "studies.view_study")
        study = get_object_or_404(Study, pk=pk)
        response = HttpResponse(timeline_svg(study_timeline(study=study)), content_type="image/svg+xml")
        response["Cache-Control"] = "private, no-store"
        return response

    # --- the list action ------------------------------------------------------------------

    @admin.action(description="Duplicate (design, conditions, clips) as a new draft", permissions=["add"])
    def duplicate(self, request: HttpRequest, queryset) -> None:
        for study in queryset:
            try:
                copy = study_duplicate(study=study)
            except ServiceError as exc:
                self.message_user(request, f"{study}: {exc.message}", level=messages.ERROR)
            else:
                self.message_user(request, f"Duplicated {study} as {copy} (a draft, slug {copy.slug}).")
