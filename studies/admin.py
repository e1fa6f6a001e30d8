"""The experimenter's interface: Django admin with actions that call the services.

Every ModelAdmin of the app is registered here, when Django autodiscovers ``studies.admin``;
those of participants and responses (``studies.admin_participants``), of Study 2's material
(``studies.admin_resampling``) and of the platforms' submissions and bonuses
(``studies.admin_recruitment``) are defined in their own modules.
"""

from __future__ import annotations

import json

from django import forms
from django.contrib import admin, messages
from django.core.exceptions import PermissionDenied
from django.db import models
from django.http import Http404, HttpRequest, HttpResponse
from django.shortcuts import get_object_or_404, render
from django.urls import path, reverse
from django.utils.html import format_html

from studies.admin_desk import StudyDeskMixin
from studies.admin_participants import ParticipantAdmin, ResponseAdmin
from studies.admin_recruitment import BonusPaymentAdmin, PlatformSubmissionAdmin, RecruitmentAdminMixin
from studies.admin_resampling import CandidateAdmin, MotionDatabaseAdmin, ResampleRunAdmin
from studies.admin_work import WorkRetryAdminMixin
from studies.exports import csv_stream
from studies.forms import ClipAdminForm, MTurkResultsForm
from studies.links import pilot_token
from studies.media import private_file_response
from studies.models import (
    BonusPayment,
    Candidate,
    Clip,
    Group,
    MotionDatabase,
    Participant,
    PlatformSubmission,
    Report,
    ResampleRun,
    Response,
    StimulusJob,
    Study,
)
from studies.selectors import export_codebook, iter_responses_csv, study_preview_context
from studies.services import ServiceError
from studies.services.mturk import mturk_verify_results
from studies.services.power import study_power_request
from studies.services.prolific import prolific_verify_results
from studies.services.reports import report_request
from studies.services.stimuli import job_retry, study_generation_status
from studies.services.studies import group_close, study_close, study_launch


def _require(request: HttpRequest, perm: str) -> None:
    """Refuse (403) a staff user without ``perm``: ``admin_view`` checks only ``is_staff``."""
    if not request.user.has_perm(perm):
        raise PermissionDenied


class GroupInline(admin.TabularInline):
    model = Group
    extra = 0
    fields = ("name", "description", "order", "is_open")
    show_change_link = True
    # Narrow enough for a laptop's width beside the admin's menu.
    formfield_overrides = {models.TextField: {"widget": forms.Textarea(attrs={"rows": 2, "cols": 48})}}


class ClipInline(admin.TabularInline):
    """A condition's clips, narrow: the duration and checksum come from the file."""

    model = Clip
    form = ClipAdminForm
    extra = 0
    fields = ("name", "video", "intended_emotion", "is_gold", "duration", "ready")
    readonly_fields = ("duration", "ready")
    show_change_link = True
    formfield_overrides = {models.CharField: {"widget": forms.TextInput(attrs={"size": 22})}}

    @admin.display(description="duration")
    def duration(self, obj: Clip) -> str:
        return f"{obj.duration_s:.1f} s" if obj.duration_s else "from the file"

    @admin.display(boolean=True)
    def ready(self, obj: Clip) -> bool:
        return obj.is_ready


@admin.register(Study)
class StudyAdmin(WorkRetryAdminMixin, StudyDeskMixin, RecruitmentAdminMixin, admin.ModelAdmin):
    # The desk (studies.admin_desk): the study page's panel, its buttons and the dashboard.
    list_display = ("study_name", "status_badge", "progress_bars", "desk_links")
    list_display_links = ("study_name",)
    list_filter = ("status", "platform")
    search_fields = ("name", "slug")
    prepopulated_fields = {"slug": ("name",)}
    inlines = [GroupInline]
    filter_horizontal = ("exclusive_with",)

    def formfield_for_manytomany(self, db_field, request, **kwargs):
        # A study cannot exclude its own participants: it is never offered to itself.
        if db_field.name == "exclusive_with":
            pk = request.resolver_match.kwargs.get("object_id") if request.resolver_match else None
            if pk:
                kwargs["queryset"] = Study.objects.exclude(pk=pk)
        return super().formfield_for_manytomany(db_field, request, **kwargs)

    actions = ["launch", "close", "build_report", "export_csv", "compute_power", "duplicate"]
    # Status changes go through the launch/close actions, which enforce the rules.
    readonly_fields = (
        "status",
        "generation",
        "participant_link",
        "pilot_link",
        "power",
        "launched_at",
        "closed_at",
    )
    fieldsets = (
        (
            None,
            {
                "fields": (
                    "name",
                    "public_title",
                    "slug",
                    "participant_link",
                    "pilot_link",
                    "generation",
                )
            },
        ),
        (
            "Design (frozen once live)",
            {
                "fields": (
                    "emotion_labels",
                    ("valence_min", "valence_max"),
                    ("valence_low_label", "valence_high_label"),
                    ("arousal_min", "arousal_max"),
                    ("arousal_low_label", "arousal_high_label"),
                    "repetitions",
                    "target_per_group",
                )
            },
        ),
        (
            "Participants",
            {
                "fields": (
                    "instructions",
                    "consent_text",
                    "abandon_after_minutes",
                    ("min_screen_width", "min_screen_height"),
                    "pilot_mode",
                )
            },
        ),
        (
            "Quality",
            {"fields": (("too_fast_policy", "too_fast_max_share"), "too_fast_analysis", "gold_min_share")},
        ),
        ("Planning", {"fields": ("planned_recognition", "planned_bad_share", "power")}),
        (
            "Recruitment",
            {"fields": ("platform", "prolific_completion_code", "exclusive_with", "frame_ancestors")},
        ),
        ("Dates", {"fields": ("launched_at", "closed_at")}),
    )

    def get_prepopulated_fields(self, request, obj=None):
        return {} if obj is not None and obj.status != Study.Status.DRAFT else self.prepopulated_fields

    def get_readonly_fields(self, request, obj=None):
        fields = list(super().get_readonly_fields(request, obj))
        if obj is not None and obj.status != Study.Status.DRAFT:
            fields += list(Study.DESIGN_FIELDS) + ["slug"]
        return fields

    def get_urls(self):
        custom = [
            path(
                "<int:pk>/verify-mturk/",
                self.admin_site.admin_view(self.verify_mturk_view),
                name="studies_study_verify_mturk",
            ),
            path(
                "<int:pk>/export/", self.admin_site.admin_view(self.export_view), name="studies_study_export"
            ),
            path(
                "<int:pk>/preview/",
                self.admin_site.admin_view(self.preview_view),
                name="studies_study_preview",
            ),
            path(
                "<int:pk>/codebook/",
                self.admin_site.admin_view(self.codebook_view),
                name="studies_study_codebook",
            ),
        ]
        return custom + super().get_urls()

    class Media:
        css = {"all": ["studies/desk.css"]}

    @admin.display(description="participants needed")
    def power(self, obj: Study) -> str:
        result = obj.power_result or {}
        status = result.get("status")
        if status == "done":
            effect = {
                "interaction": "the group x emotion interaction",
                "emotion": "the emotion effect",
                "group": "the group effect",
            }
            return format_html(
                "<strong>{}</strong> participants per group for {} power on {} ({} simulated studies, "
                "exclusion rule included; {})",
                result["per_group"],
                f"{result['target']:.0%}",
                effect.get(result["effect"], result["effect"]),
                result["n_sims"],
                result["computed_at"][:16].replace("T", " "),
            )
        if status == "failed":
            return format_html(
                '<strong class="errornote">power not computed: {}</strong>', result.get("error", "")
            )
        if status == "queued":
            return "computing on a worker (a few minutes)…"
        return 'fill in the planned recognition, save, then run the action "Compute the participants needed"'

    @admin.action(description="Compute the participants needed (80%% power)", permissions=["change"])
    def compute_power(self, request: HttpRequest, queryset) -> None:
        for study in queryset:
            study_power_request(study=study)
        self.message_user(request, f"Power computation queued for {queryset.count()} study(ies).")

    @admin.display(description="clip generation")
    def generation(self, obj: Study) -> str:
        if not obj.pk:
            return "-"
        counts = study_generation_status(study=obj)
        url = reverse("admin:studies_stimulusjob_changelist") + f"?clip__group__study__id__exact={obj.pk}"
        return format_html(
            '{} queued, {} running, {} done, {} failed (<a href="{}">details, retry</a>)',
            counts["queued"],
            counts["running"],
            counts["done"],
            counts["failed"],
            url,
        )

    @admin.display(description="participant link")
    def participant_link(self, obj: Study) -> str:
        if not obj.pk:
            return "-"
        url = reverse("studies:landing", args=[obj.slug])
        preview = reverse("admin:studies_study_preview", args=[obj.pk])
        return format_html(
            '<a href="{}" target="_blank">{}</a> · '
            '<a href="{}" target="_blank">preview without enrolling</a>',
            url,
            url,
            preview,
        )

    @admin.display(description="pilot link")
    def pilot_link(self, obj: Study) -> str:
        if not obj.pk:
            return "-"
        url = reverse("studies:landing", args=[obj.slug]) + "?pilot=" + pilot_token(obj.slug)
        return format_html(
            '<a href="{}" target="_blank">pilot link</a> (whoever enrols through it is a pilot: kept out '
            "of group counts, targets, exports and reports; works on a draft too)",
            url,
        )

    def has_export_permission(self, request: HttpRequest) -> bool:
        return request.user.has_perm("studies.export_responses")

    @admin.action(description="Launch (go live)", permissions=["change"])
    def launch(self, request: HttpRequest, queryset) -> None:
        for study in queryset:
            try:
                study_launch(study=study)
                self.message_user(request, f"{study} is live.")
            except ServiceError as exc:
                self.message_user(request, f"{study}: {exc.message}", level=messages.ERROR)

    @admin.action(description="Close (and build the report)", permissions=["change"])
    def close(self, request: HttpRequest, queryset) -> None:
        for study in queryset:
            study_close(study=study, trigger="closed by experimenter")
        self.message_user(
            request,
            f"Closed {queryset.count()} study(ies); their reports are being built on a worker "
            "(the study page shows when each is ready, or why it failed).",
        )

    @admin.action(description="Build the report now", permissions=["change"])
    def build_report(self, request: HttpRequest, queryset) -> None:
        for study in queryset:
            report_request(study=study, trigger="on demand")
        self.message_user(request, "The report is being built on a worker; the study page shows when ready.")

    @admin.action(description="Export responses (CSV)", permissions=["export"])
    def export_csv(self, request: HttpRequest, queryset) -> HttpResponse:
        return csv_stream(request, iter_responses_csv(studies=list(queryset)), "responses.csv")

    def export_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        _require(request, "studies.export_responses")
        study = get_object_or_404(Study, pk=pk)
        return csv_stream(request, iter_responses_csv(studies=[study]), f"{study.slug}-responses.csv")

    def codebook_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        """The export's codebook: frictionless ``datapackage.json`` (types, units, allowed values)."""
        _require(request, "studies.export_responses")
        study = get_object_or_404(Study, pk=pk)
        package = export_codebook(study=study, filename=f"{study.slug}-responses.csv")
        response = HttpResponse(
            json.dumps(package, indent=2, ensure_ascii=False), content_type="application/json"
        )
        response["Content-Disposition"] = f'attachment; filename="{study.slug}-datapackage.json"'
        return response

    def preview_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        """The trial page as a participant of one group sees it, with nothing enrolled or stored."""
        _require(request, "studies.view_study")
        study = get_object_or_404(Study, pk=pk)
        groups = list(study.groups.all())
        if not groups:
            raise Http404("the study has no group")
        group = next((g for g in groups if str(g.pk) == request.GET.get("group")), groups[0])
        context = study_preview_context(study=study, group=group)
        context["preview_groups"] = [
            (g, reverse("admin:studies_study_preview", args=[study.pk]) + f"?group={g.pk}") for g in groups
        ]
        return render(request, "studies/session.html", context)

    def verify_mturk_view(self, request: HttpRequest, pk: int) -> HttpResponse:
        _require(request, "studies.verify_completions")
        study = get_object_or_404(Study, pk=pk)
        form = MTurkResultsForm(request.POST or None, request.FILES or None)
        if request.method == "POST" and form.is_valid():
            upload = form.cleaned_data["results_csv"]
            if upload.size > 20 * 1024 * 1024:
                form.add_error("results_csv", "The file is larger than 20 MB.")
            else:
                prolific = study.platform == Study.Platform.PROLIFIC
                try:
                    text = upload.read().decode("utf-8-sig")
                    if prolific:
                        csv_out, verdicts = prolific_verify_results(study=study, csv_text=text)
                        kinds = [v.verdict for v in verdicts]
                    else:
                        csv_out, verdicts = mturk_verify_results(study=study, csv_text=text)
                        kinds = [
                            "approve" if v.approve else "review" if v.review else "reject" for v in verdicts
                        ]
                except (UnicodeDecodeError, ValueError) as exc:
                    platform = "Prolific submissions" if prolific else "MTurk results"
                    form.add_error("results_csv", f"Not a valid {platform} CSV: {exc}")
                else:
                    response = _csv_download(csv_out, f"{study.slug}-verdicts.csv")
                    for kind, header in (
                        ("approve", "Approved"),
                        ("reject", "Rejected"),
                        ("review", "Review"),
                    ):
                        response[f"X-Kinopsis-{header}"] = str(kinds.count(kind))
                    return response
        context = {
            **self.admin_site.each_context(request),
            "study": study,
            "form": form,
            "opts": self.model._meta,
            "title": f"Verify completions ({study.get_platform_display()}): {study}",
            "prolific": study.platform == Study.Platform.PROLIFIC,
        }
        return render(request, "admin/studies/study/verify_mturk.html", context)


def _csv_download(text: str, filename: str) -> HttpResponse:
    response = HttpResponse(text, content_type="text/csv; charset=utf-8")
    response["Content-Disposition"] = f'attachment; filename="{filename}"'
    return response


@admin.register(Group)
class GroupAdmin(admin.ModelAdmin):
    list_display = ("name", "study", "is_open", "order")
    list_filter = ("study",)
    inlines = [ClipInline]
    actions = ["close_groups"]

    def get_inline_instances(self, request, obj=None):
        inlines = super().get_inline_instances(request, obj)
        for inline in inlines:
            if isinstance(inline, ClipInline) and obj is not None:
                # The condition's clips choose their emotion among its study's labels.
                inline.form = type("ClipForm", (ClipAdminForm,), {"study_labels": obj.study.emotion_labels})
        return inlines

    @admin.action(description="Close the group to new participants", permissions=["change"])
    def close_groups(self, request: HttpRequest, queryset) -> None:
        for group in queryset:
            group_close(group=group)
        self.message_user(request, f"Closed {queryset.count()} group(s).")


@admin.register(Clip)
class ClipAdmin(admin.ModelAdmin):
    form = ClipAdminForm
    list_display = ("name", "group", "intended_emotion", "source", "representation", "duration_s", "ready")
    list_filter = ("group__study", "source", "representation", "intended_emotion")
    readonly_fields = ("checksum", "duration_s", "renditions")

    @admin.display(boolean=True)
    def ready(self, obj: Clip) -> bool:
        return obj.is_ready


admin.site.register(Participant, ParticipantAdmin)
admin.site.register(Response, ResponseAdmin)


@admin.register(Report)
class ReportAdmin(WorkRetryAdminMixin, admin.ModelAdmin):
    list_display = ("study", "status", "trigger", "n_participants", "created_at", "finished_at", "view")
    list_filter = ("study", "status")
    readonly_fields = (
        "study",
        "status",
        "trigger",
        "view",
        "error",
        "n_participants",
        "created_at",
        "dispatched_at",
        "finished_at",
    )
    fields = readonly_fields
    actions = ["rebuild"]

    # Reports are made by the system (on close, at the target, or the rebuild action), never
    # by hand, and shown read-only.
    def has_add_permission(self, request) -> bool:
        return False

    def change_view(self, request, object_id, form_url="", extra_context=None):
        extra = {
            **(extra_context or {}),
            "show_save": False,
            "show_save_and_continue": False,
            "show_save_and_add_another": False,
        }
        return super().change_view(request, object_id, form_url, extra_context=extra)

    def get_urls(self):
        return [
            path(
                "<int:pk>/files/<path:name>",
                self.admin_site.admin_view(self.file_view),
                name="studies_report_file",
            )
        ] + super().get_urls()

    @admin.display(description="report")
    def view(self, obj: Report) -> str:
        if not obj.html:
            return "-"
        return format_html(
            '<a href="{}">open</a>', reverse("admin:studies_report_file", args=[obj.pk, "report.html"])
        )

    def file_view(self, request: HttpRequest, pk: int, name: str) -> HttpResponse:
        """A file of a report's folder (private: worker ids, answers), for ``view_report`` only."""
        _require(request, "studies.view_report")
        report = get_object_or_404(Report, pk=pk, status=Report.Status.DONE)
        if not report.directory or name.startswith("/") or ".." in name.split("/"):
            raise Http404("not found")
        return private_file_response(
            request,
            f"{report.directory}/{name}",
            download_name=f"{report.study.slug}-{name.replace('/', '-')}",
            inline=name == "report.html" and not request.GET.get("download"),
        )

    @admin.action(description="Rebuild the report", permissions=["change"])
    def rebuild(self, request: HttpRequest, queryset) -> None:
        for report in queryset:
            report_request(study=report.study, trigger="rebuilt on demand")
        self.message_user(request, "Rebuild queued.")


@admin.register(StimulusJob)
class StimulusJobAdmin(WorkRetryAdminMixin, admin.ModelAdmin):
    list_display = ("clip", "study", "status", "attempts", "short_error", "updated_at")
    list_filter = ("status", "clip__group__study")
    readonly_fields = (
        "clip",
        "record",
        "candidate",
        "params",
        "key",
        "status",
        "attempts",
        "error",
        "updated_at",
    )
    actions = ["retry"]

    @admin.display(description="study")
    def study(self, obj: StimulusJob) -> str:
        return obj.clip.group.study.slug

    @admin.display(description="error")
    def short_error(self, obj: StimulusJob) -> str:
        return obj.error[:120]

    @admin.action(description="Retry generation", permissions=["change"])
    def retry(self, request: HttpRequest, queryset) -> None:
        for job in queryset.exclude(status=StimulusJob.Status.DONE):
            job_retry(job=job)
        self.message_user(request, "Queued again.")

    def has_add_permission(self, request) -> bool:
        return False


admin.site.register(MotionDatabase, MotionDatabaseAdmin)
admin.site.register(ResampleRun, ResampleRunAdmin)
admin.site.register(Candidate, CandidateAdmin)
admin.site.register(PlatformSubmission, PlatformSubmissionAdmin)
admin.site.register(BonusPayment, BonusPaymentAdmin)
