"""A study's design: the study, its conditions (groups) and their clips."""

from __future__ import annotations

from datetime import timedelta

from django.core.exceptions import ValidationError
from django.core.validators import MaxValueValidator, MinValueValidator
from django.db import models
from django.db.models import Q

from studies.media import clip_upload_to, poster_upload_to
from studies.models.common import default_emotions, new_secret

__all__ = ["Study", "Group", "RESAMPLE_SLOTS", "Clip"]


class Study(models.Model):
    class Status(models.TextChoices):
        DRAFT = "draft", "Draft"
        LIVE = "live", "Live"
        CLOSED = "closed", "Closed"

    class Platform(models.TextChoices):
        MTURK = "mturk", "Amazon Mechanical Turk"
        PROLIFIC = "prolific", "Prolific"
        NONE = "none", "Direct link"

    class TooFastPolicy(models.TextChoices):
        REVIEW = "review", "Flag for review when verifying completions"
        WITHHOLD = "withhold", "Withhold the completion code"

    # Fields that define the design; they cannot change once participants may see it.
    DESIGN_FIELDS = (
        "emotion_labels",
        "valence_min",
        "valence_max",
        "valence_low_label",
        "valence_high_label",
        "arousal_min",
        "arousal_max",
        "arousal_low_label",
        "arousal_high_label",
        "repetitions",
        "target_per_group",
        # Participants agree to this text; a live study cannot change it under them.
        "consent_text",
    )

    name = models.CharField(max_length=200, help_text="Internal name (participants never see it).")
    public_title = models.CharField(
        max_length=200,
        blank=True,
        help_text="The title participants see; it must not reveal the conditions. "
        "Empty: 'A study of body movement'.",
    )
    slug = models.SlugField(max_length=60, unique=True)
    status = models.CharField(max_length=10, choices=Status.choices, default=Status.DRAFT)
    emotion_labels = models.JSONField(
        default=default_emotions,
        help_text="Forced-choice labels, in the order participants see them.",
    )
    valence_min = models.PositiveSmallIntegerField(default=1)
    valence_max = models.PositiveSmallIntegerField(default=7)
    valence_low_label = models.CharField(max_length=60, default="very negative")
    valence_high_label = models.CharField(max_length=60, default="very positive")
    arousal_min = models.PositiveSmallIntegerField(default=1)
    arousal_max = models.PositiveSmallIntegerField(default=7)
    arousal_low_label = models.CharField(max_length=60, default="very calm")
    arousal_high_label = models.CharField(max_length=60, default="very excited")
    repetitions = models.PositiveSmallIntegerField(
        default=2, validators=[MinValueValidator(1), MaxValueValidator(10)]
    )
    target_per_group = models.PositiveIntegerField(default=20)
    instructions = models.TextField(blank=True)
    consent_text = models.TextField(blank=True)
    platform = models.CharField(max_length=10, choices=Platform.choices, default=Platform.NONE)
    prolific_completion_code = models.CharField(max_length=40, blank=True)
    code_secret = models.CharField(max_length=80, default=new_secret, editable=False)
    abandon_after_minutes = models.PositiveIntegerField(
        default=60, help_text="An active participant idle this long frees their group slot."
    )
    frame_ancestors = models.CharField(
        max_length=500,
        blank=True,
        help_text="Origins besides MTurk's that may show the study in a frame, space-separated "
        "(e.g. https://lab.example.org).",
    )
    min_screen_width = models.PositiveSmallIntegerField(
        default=0, help_text="Smallest screen width in CSS pixels the study accepts (0: any)."
    )
    min_screen_height = models.PositiveSmallIntegerField(
        default=0, help_text="Smallest screen height in CSS pixels the study accepts (0: any)."
    )
    pilot_mode = models.BooleanField(
        default=False,
        help_text="Every new participant is a pilot: kept out of group counts, targets, exports and reports.",
    )
    gold_min_share = models.FloatField(
        default=1.0,
        validators=[MinValueValidator(0.0), MaxValueValidator(1.0)],
        help_text="Share of catch (gold) trials a participant must answer as expected; failures are flagged.",
    )
    too_fast_analysis = models.CharField(
        max_length=10,
        choices=[("set-aside", "Set too-fast answers aside"), ("keep", "Keep them in the analysis")],
        default="set-aside",
        help_text="How the report treats answers flagged too fast "
        "(participants over the limit are excluded either way).",
    )
    # The planned design, for the power figure on the study page (analysis.power).
    planned_recognition = models.JSONField(
        default=dict,
        blank=True,
        help_text='Expected recognition rate per group, e.g. {"full body": 0.75, "end effectors": 0.6}, '
        "or per group and emotion. Empty: no power figure.",
    )
    planned_bad_share = models.FloatField(
        default=0.1,
        validators=[MinValueValidator(0.0), MaxValueValidator(0.9)],
        help_text="Expected share of careless raters (for the power figure).",
    )
    power_result = models.JSONField(
        default=dict, blank=True, editable=False, help_text="The last power computation (analysis.power)."
    )
    too_fast_policy = models.CharField(
        max_length=10,
        choices=TooFastPolicy.choices,
        default=TooFastPolicy.REVIEW,
        help_text="What happens to a participant whose share of too-fast answers exceeds the limit.",
    )
    too_fast_max_share = models.FloatField(
        default=0.25,
        validators=[MinValueValidator(0.0), MaxValueValidator(1.0)],
        help_text="Largest share of answers given sooner than the clip lasts before the policy applies.",
    )
    exclusive_with = models.ManyToManyField(
        "self",
        blank=True,
        symmetrical=True,
        help_text="A worker who took part in one of these studies cannot take this one.",
    )
    created_at = models.DateTimeField(auto_now_add=True)
    launched_at = models.DateTimeField(null=True, blank=True)
    closed_at = models.DateTimeField(null=True, blank=True)
    # Recruitment through the platform's API (studies.services.mturk_api); credentials never here.
    mturk_hit_id = models.CharField(max_length=64, blank=True, editable=False)
    mturk_hit_type_id = models.CharField(max_length=64, blank=True, editable=False)
    mturk_sandbox = models.BooleanField(default=False, editable=False)
    mturk_hit_status = models.CharField(max_length=40, blank=True, editable=False)
    mturk_publish_token = models.CharField(max_length=64, blank=True, editable=False)
    mturk_qualification_type_id = models.CharField(
        max_length=64, blank=True, editable=False, help_text="Held by workers excluded from this study."
    )
    recruitment_error = models.TextField(
        blank=True, editable=False, help_text="The last failure talking to the platform (empty: none)."
    )
    prolific_api_study_id = models.CharField(max_length=64, blank=True, editable=False)
    prolific_blocklist_group_id = models.CharField(
        max_length=64, blank=True, editable=False, help_text="Prolific group of the blocked participants."
    )

    class Meta:
        verbose_name_plural = "studies"
        permissions = [
            ("export_responses", "Can export the responses of a study"),
            ("verify_completions", "Can verify completion codes and submissions"),
        ]
        constraints = [
            models.CheckConstraint(
                condition=Q(valence_min__lt=models.F("valence_max")), name="valence_scale_ordered"
            ),
            models.CheckConstraint(
                condition=Q(arousal_min__lt=models.F("arousal_max")), name="arousal_scale_ordered"
            ),
        ]

    def __str__(self) -> str:
        return self.name

    def clean(self) -> None:
        labels = self.emotion_labels
        if (
            not isinstance(labels, list)
            or len(labels) < 2
            or not all(isinstance(x, str) and x.strip() for x in labels)
            or len(set(labels)) != len(labels)
        ):
            raise ValidationError({"emotion_labels": "Give at least two distinct, non-empty labels."})
        self._clean_planned_recognition()
        if self.pk and self.status != self.Status.DRAFT:
            stored = Study.objects.filter(pk=self.pk).values(*self.DESIGN_FIELDS).first()
            if stored:
                changed = [f for f in self.DESIGN_FIELDS if stored[f] != getattr(self, f)]
                if changed:
                    raise ValidationError(
                        f"The design is frozen once the study is live; cannot change {', '.join(changed)}."
                    )

    def _clean_planned_recognition(self) -> None:
        def rate_ok(value) -> bool:
            return isinstance(value, int | float) and not isinstance(value, bool) and 0 < value < 1

        planned = self.planned_recognition
        ok = isinstance(planned, dict) and all(
            isinstance(group, str)
            and (rate_ok(rates) or (isinstance(rates, dict) and all(rate_ok(r) for r in rates.values())))
            for group, rates in planned.items()
        )
        if not ok:
            raise ValidationError(
                {
                    "planned_recognition": 'Give {"group": rate} or {"group": {"emotion": rate}}, '
                    "rates strictly between 0 and 1."
                }
            )

    @property
    def title(self) -> str:
        """What participants see as the study's name."""
        return self.public_title.strip() or "A study of body movement"

    @property
    def frame_origins(self) -> list[str]:
        return [o.rstrip("/") for o in self.frame_ancestors.split() if o]

    @property
    def abandon_after(self) -> timedelta:
        return timedelta(minutes=self.abandon_after_minutes)

    @property
    def is_live(self) -> bool:
        return self.status == self.Status.LIVE


class Group(models.Model):
    """A between-subject condition (e.g. 'full body' vs 'end-effector trajectories')."""

    study = models.ForeignKey(Study, on_delete=models.CASCADE, related_name="groups")
    name = models.CharField(max_length=100)
    description = models.TextField(blank=True)
    is_open = models.BooleanField(default=True, help_text="Closed groups take no new participants.")
    order = models.PositiveSmallIntegerField(default=0)
    # Slots held (active plus completed participants), real and pilot apart. Kept by database
    # triggers on the participant table (migration 0013), so every write that changes a
    # participant's status, group or pilot flag, whoever makes it, moves them in the same
    # transaction; enrolment locks only the chosen group's row (studies.services.enrolment).
    occupied = models.PositiveIntegerField(default=0, editable=False)
    pilot_occupied = models.PositiveIntegerField(default=0, editable=False)

    class Meta:
        ordering = ["study", "order", "id"]
        # What the experimenter calls it (and never confused with the admin's user groups).
        verbose_name = "condition"
        verbose_name_plural = "conditions"
        constraints = [models.UniqueConstraint(fields=["study", "name"], name="group_name_unique")]

    def __str__(self) -> str:
        return f"{self.study.slug} / {self.name}"


# A re-sampling run contributes this many clips (its selected candidates) to Study 2.
RESAMPLE_SLOTS = 2


class Clip(models.Model):
    class Source(models.TextChoices):
        MOCAP = "mocap", "MoCap"
        IK = "ik", "IK reconstruction"
        RESAMPLED = "resampled", "Re-sampled (LGB)"
        UPLOAD = "upload", "Uploaded"
        GENERATED = "generated", "Generated test video"

    class Representation(models.TextChoices):
        STICK = "stick", "Full-body stick figure"
        POINTS = "points", "End-effector trajectories"
        VIDEO = "video", "Video"

    class Selection(models.TextChoices):
        AUTOMATIC = "automatic", "Automatic (expressiveness ranking)"
        ANNOTATORS = "annotators", "Two annotators' picks (paper's rule)"

    RESAMPLE_SLOTS = RESAMPLE_SLOTS

    group = models.ForeignKey(Group, on_delete=models.CASCADE, related_name="clips")
    name = models.CharField(max_length=200)
    # Public files under random names (see studies.media): nothing in a URL hints at the content.
    video = models.FileField(upload_to=clip_upload_to, blank=True)
    poster = models.FileField(upload_to=poster_upload_to, blank=True, help_text="A PNG or JPEG image.")
    intended_emotion = models.CharField(max_length=60)
    actor = models.CharField(max_length=60, blank=True)
    sequence = models.CharField(max_length=200, blank=True)
    source = models.CharField(max_length=12, choices=Source.choices, default=Source.UPLOAD)
    representation = models.CharField(
        max_length=10, choices=Representation.choices, default=Representation.VIDEO
    )
    duration_s = models.FloatField(default=0.0)
    checksum = models.CharField(max_length=64, blank=True, help_text="SHA-256 of the video file.")
    # Recorded by the render, so serving a clip never asks the storage (a HEAD on S3) for its MP4.
    renditions = models.JSONField(
        null=True,
        blank=True,
        default=None,
        help_text="Other renditions stored beside the video under its name (e.g. ['mp4']); "
        "unset when unknown (rendered before it was recorded).",
    )
    is_gold = models.BooleanField(
        default=False,
        help_text="A catch trial of known answer (e.g. an instruction shown in the clip); "
        "kept out of the emotion analysis, used to flag inattentive participants.",
    )
    gold_answer = models.CharField(
        max_length=60,
        blank=True,
        help_text="The expected answer of a catch trial (empty: the intended emotion).",
    )
    metadata = models.JSONField(
        default=dict, blank=True, help_text="Free-form notes (e.g. the render size); not provenance."
    )
    # Provenance, written by the services that build the paper's studies (never by a form).
    # Study 2's invariants are database constraints: a re-sampled clip names its run, its slot
    # among the run's selected candidates and how they are selected; any other clip has none.
    source_record = models.ForeignKey(
        "MotionRecord",
        null=True,
        blank=True,
        on_delete=models.PROTECT,
        related_name="clips",
        editable=False,
        help_text="The recording this clip shows (MoCap and IK clips built from a database).",
    )
    resample_run = models.ForeignKey(
        "ResampleRun",
        null=True,
        blank=True,
        on_delete=models.PROTECT,
        related_name="clips",
        editable=False,
        help_text="The re-sampling run whose selected candidate this clip shows.",
    )
    resample_slot = models.PositiveSmallIntegerField(
        null=True,
        blank=True,
        editable=False,
        help_text="Which of the run's selected candidates (0-based, in index order).",
    )
    selection = models.CharField(
        max_length=12,
        choices=Selection.choices,
        blank=True,
        editable=False,
        help_text="How the run's candidates are selected (re-sampled clips only).",
    )

    class Meta:
        ordering = ["group", "id"]
        constraints = [
            models.CheckConstraint(
                condition=(
                    Q(
                        source="resampled",
                        resample_run__isnull=False,
                        resample_slot__isnull=False,
                        selection__in=["automatic", "annotators"],
                    )
                    | (
                        ~Q(source="resampled")
                        & Q(resample_run__isnull=True, resample_slot__isnull=True, selection="")
                    )
                ),
                name="clip_resampled_names_run_slot_selection",
            ),
            models.CheckConstraint(
                condition=Q(resample_slot__isnull=True) | Q(resample_slot__lt=RESAMPLE_SLOTS),
                name="clip_resample_slot_in_range",
            ),
            models.CheckConstraint(
                condition=Q(source_record__isnull=True) | Q(source__in=["mocap", "ik"]),
                name="clip_record_only_for_mocap_or_ik",
            ),
            models.UniqueConstraint(
                fields=["group", "resample_run", "resample_slot"],
                condition=Q(resample_run__isnull=False),
                name="clip_one_per_run_slot",
            ),
        ]

    def __str__(self) -> str:
        return self.name

    @property
    def is_ready(self) -> bool:
        return bool(self.video) and bool(self.checksum)

    @property
    def expected_answer(self) -> str:
        return self.gold_answer or self.intended_emotion

    def clean(self) -> None:
        if self.source == self.Source.RESAMPLED and self.resample_run_id is None:
            raise ValidationError(
                {
                    "source": "Re-sampled clips are made by Study 2's re-sampling runs; "
                    "choose “Uploaded” for a video made elsewhere."
                }
            )
        if self.source != self.Source.RESAMPLED and self.resample_run_id is not None:
            raise ValidationError(
                {"source": "This clip comes from a re-sampling run: its source stays “Re-sampled”."}
            )
        labels = self.group.study.emotion_labels if self.group_id else None
        if labels is not None and self.intended_emotion not in labels:
            raise ValidationError({"intended_emotion": "Must be one of the study's emotion labels."})
        if labels is not None and self.gold_answer and self.gold_answer not in labels:
            raise ValidationError({"gold_answer": "Must be one of the study's emotion labels."})
