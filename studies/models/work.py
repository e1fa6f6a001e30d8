"""Background work and its inputs: reports, motion databases, re-sampling runs, candidates, renders.

A :class:`Report` is built by a Celery task, a :class:`ResampleRun` proposes :class:`Candidate`
segments of a motion database's emotion, and a :class:`StimulusJob` renders one clip's video.
"""

from __future__ import annotations

from django.db import models
from django.db.models import Q
from django.utils import timezone

from studies.models.common import WorkStatus
from studies.models.design import Clip, Study
from synthesis.expressiveness import MIN_ENERGY_RATIO

__all__ = [
    "WorkRow",
    "Report",
    "MotionDatabase",
    "MotionRecord",
    "ResampleRun",
    "Candidate",
    "StimulusJob",
    "PeriodicLease",
]


class WorkRow(models.Model):
    """A piece of background work sent through the outbox (``studies.dispatch``).

    The fields every kind shares, so the re-send of unsent rows, the search for rows a dead
    worker left and the progress figures treat reports, runs and renders alike. Updates that
    change ``status`` with ``QuerySet.update`` set ``updated_at`` themselves (``auto_now``
    only acts on ``save``).
    """

    Status = WorkStatus

    status = models.CharField(max_length=10, choices=Status.choices, default=Status.QUEUED)
    error = models.TextField(blank=True)
    dispatched_at = models.DateTimeField(null=True, blank=True, help_text="When the broker took it.")
    queued_at = models.DateTimeField(default=timezone.now, help_text="When it was last queued.")
    finished_at = models.DateTimeField(null=True, blank=True, help_text="When it last finished.")
    updated_at = models.DateTimeField(auto_now=True)

    class Meta:
        abstract = True


class Report(WorkRow):
    """The automated statistical report of a study (built by a Celery task)."""

    study = models.ForeignKey(Study, on_delete=models.CASCADE, related_name="reports")
    trigger = models.CharField(max_length=40, default="manual")
    html = models.FileField(upload_to="reports/", blank=True)
    directory = models.CharField(max_length=300, blank=True)
    n_participants = models.PositiveIntegerField(default=0)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["-created_at"]

    def __str__(self) -> str:
        return f"report {self.pk} of {self.study.slug} ({self.status})"


class MotionDatabase(models.Model):
    """A set of labelled motion-capture files (uploaded, or the demo actor's)."""

    name = models.CharField(max_length=100, unique=True)
    directory = models.CharField(max_length=300, help_text="Folder under MEDIA_ROOT.")
    description = models.TextField(blank=True)
    created_at = models.DateTimeField(auto_now_add=True)

    def __str__(self) -> str:
        return self.name


class MotionRecord(models.Model):
    """One labelled BVH file of a motion database."""

    database = models.ForeignKey(MotionDatabase, on_delete=models.CASCADE, related_name="records")
    file = models.CharField(max_length=300, help_text="Path under MEDIA_ROOT.")
    actor = models.CharField(max_length=60)
    emotion = models.CharField(max_length=60)
    action = models.CharField(max_length=60)
    repetition = models.PositiveSmallIntegerField(default=1)
    fps = models.FloatField()
    n_frames = models.PositiveIntegerField()
    checksum = models.CharField(max_length=64)

    class Meta:
        ordering = ["database", "actor", "action", "emotion", "repetition"]
        constraints = [models.UniqueConstraint(fields=["database", "file"], name="record_file_unique")]

    def __str__(self) -> str:
        return f"{self.actor} {self.action} {self.emotion} #{self.repetition}"

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps


class ResampleRun(WorkRow):
    """A long LGB re-sampled sequence of one actor and emotion, and its candidate segments."""

    database = models.ForeignKey(MotionDatabase, on_delete=models.CASCADE, related_name="resample_runs")
    actor = models.CharField(max_length=60)
    emotion = models.CharField(max_length=60)
    n_frames = models.PositiveIntegerField(default=30_000)
    seed = models.BigIntegerField(default=0)
    output = models.CharField(max_length=300, blank=True, help_text="BVH under MEDIA_ROOT.")
    report = models.JSONField(default=dict, blank=True)

    class Meta:
        constraints = [
            models.UniqueConstraint(
                fields=["database", "actor", "emotion", "n_frames", "seed"], name="resample_run_unique"
            )
        ]

    def __str__(self) -> str:
        return f"LGB {self.actor} {self.emotion} ({self.n_frames} frames, seed {self.seed})"


class Candidate(models.Model):
    """A segment of a re-sampled sequence proposed to the annotators."""

    run = models.ForeignKey(ResampleRun, on_delete=models.CASCADE, related_name="candidates")
    index = models.PositiveSmallIntegerField()
    start_frame = models.PositiveIntegerField()
    n_frames = models.PositiveIntegerField()
    expressiveness = models.FloatField(help_text="Automatic score (see synthesis.expressiveness).")
    energy_ratio = models.FloatField(
        null=True,
        blank=True,
        help_text="Mean effector speed over that of its emotion's MoCap clips (median); below 0.5 it is "
        "too still to be selected or picked.",
    )
    file = models.CharField(max_length=300, blank=True, help_text="The segment's BVH under MEDIA_ROOT.")
    preview = models.FileField(upload_to="candidates/", blank=True)
    selected = models.BooleanField(default=False)
    voters = models.ManyToManyField("auth.User", blank=True, related_name="candidate_votes")

    class Meta:
        ordering = ["run", "index"]
        constraints = [models.UniqueConstraint(fields=["run", "index"], name="candidate_index_unique")]

    def __str__(self) -> str:
        return f"{self.run.emotion} candidate {self.index}"

    @property
    def lively(self) -> bool:
        """Moves at least half as much as its emotion's capture (unknown for older runs: yes)."""
        return self.energy_ratio is None or self.energy_ratio >= MIN_ENERGY_RATIO


class StimulusJob(WorkRow):
    """The generation of one clip's video; the experimenter follows these in the admin."""

    clip = models.OneToOneField(Clip, on_delete=models.CASCADE, related_name="job")
    record = models.ForeignKey(MotionRecord, null=True, blank=True, on_delete=models.PROTECT)
    candidate = models.ForeignKey(Candidate, null=True, blank=True, on_delete=models.PROTECT)
    params = models.JSONField(default=dict)
    key = models.CharField(max_length=64, blank=True, help_text="Hash of inputs and parameters.")
    attempts = models.PositiveSmallIntegerField(default=0)

    class Meta:
        constraints = [
            models.CheckConstraint(
                condition=Q(record__isnull=False) | Q(candidate__isnull=False), name="job_has_a_source"
            )
        ]

    def __str__(self) -> str:
        return f"job for {self.clip}"


class PeriodicLease(models.Model):
    """Who ran a kind of periodic work last, and when it is next due (one row per kind).

    Celery beat sends the periodic tasks; the task first takes the lease of its period
    (:func:`studies.services.leases.lease_take`), so two schedulers, or a worker started with
    ``--beat`` beside the beat service, still run the work once per period.
    """

    name = models.CharField(max_length=100, unique=True)
    due_at = models.DateTimeField(help_text="The work runs again once this time has passed.")
    last_run_at = models.DateTimeField(null=True, blank=True)
    runs = models.PositiveBigIntegerField(default=0)

    def __str__(self) -> str:
        return self.name
