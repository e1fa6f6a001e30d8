"""``python manage.py seed_demo``: the experimenter account and the demo studies (idempotent).

Writes the procedural demo actor's motion database, imports it, builds the ``demo`` study
(full body vs end-effector trajectories) and the paper's two studies from it, renders their
clips (in-process without a broker; on the workers with one), launches whatever is ready,
and prints the links. A progress bar per study shows the generation (in-process; with
workers and ``--follow``, until their clips are done).
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from celery import current_app
from django.conf import settings
from django.contrib.auth.models import User
from django.core.management.base import BaseCommand

from studies import media_store
from studies.generation_bars import GenerationBars
from studies.links import platform_link
from studies.models import MotionDatabase, Study
from studies.services.local_render import study_render_locally
from studies.services.motion_db import motion_database_import_folder
from studies.services.paper_studies import (
    STUDY1_SLUG,
    STUDY2_SLUG,
    demo_study_build,
    study1_build,
    study2_build,
)
from studies.services.studies import study_launch, study_missing_clips
from studies.services.work import resume_generation

DEMO_DB = "demo actor"
INSTRUCTIONS = (
    "You will watch short silent clips of a moving figure, each twice, in random order. "
    "Watch each clip to the end; then say which emotion the movement expresses, and rate how "
    "positive or negative (valence) and how calm or excited (arousal) it looks. There are no "
    "right or wrong answers: go with your first impression."
)
CONSENT = (
    "This demo study is run by a research team studying how people perceive emotion in body "
    "movement. Taking part takes about 10 minutes. We record your answers, your age and gender, "
    "and the time you take; nothing that identifies you. You may stop at any time."
)
STUDY_TEXT = {"instructions": INSTRUCTIONS, "consent_text": CONSENT, "target_per_group": 20}
ADMIN_USER = "experimenter"


class Command(BaseCommand):
    help = "Create the experimenter account and the demo studies, and print their links."

    def add_arguments(self, parser) -> None:
        parser.add_argument(
            "--base-url", default=os.environ.get("KINOPSIS_BASE_URL", "http://127.0.0.1:8000")
        )
        parser.add_argument("--no-paper", action="store_true", help="only the small demo study")
        parser.add_argument(
            "--paper-only",
            action="store_true",
            help="only the paper's two studies (resumes an interrupted build)",
        )
        parser.add_argument(
            "--frames", type=int, default=30_000, help="length of study 2's re-sampled sequences (frames)"
        )
        parser.add_argument("--repetitions", type=int, default=3, help="takes per clip in the demo database")
        parser.add_argument(
            "--defer-clips",
            action="store_true",
            help="create the demo study without rendering its clips now (the next seed_demo renders them)",
        )
        parser.add_argument(
            "--follow",
            action="store_true",
            help="with workers, wait for the clips (a progress bar per study) before printing the links",
        )

    def handle(
        self,
        *args,
        base_url: str,
        no_paper: bool,
        paper_only: bool,
        frames: int,
        repetitions: int,
        follow: bool,
        defer_clips: bool,
        **options,
    ) -> None:
        password = self._experimenter()
        database = self._database(repetitions)
        slugs = ([] if paper_only else ["demo"]) + ([] if no_paper else [STUDY2_SLUG, STUDY1_SLUG])
        # The bars write to the raw stream: Django's wrapper would end each redraw with a newline.
        bars = GenerationBars(slugs, file=self.stderr._out)
        try:
            with bars.in_process():
                studies = (
                    []
                    if paper_only
                    else [demo_study_build(database=database, enqueue=not defer_clips, **STUDY_TEXT)]
                )
                if not no_paper:
                    self.stdout.write("building the paper's studies (rendering clips)...")
                    # Study 2 first: its re-sampling runs are the longest tasks and its
                    # renders wait for them (see build_paper_studies).
                    two = study2_build(database=database, n_frames=frames, **STUDY_TEXT)
                    one = study1_build(database=database, **STUDY_TEXT)
                    one.exclusive_with.add(two)
                    studies += [one, two]
                for study in [] if defer_clips else studies:
                    if current_app.conf.task_always_eager:  # no broker: over this machine's cores
                        study_render_locally(study=study, on_done=bars.refresh)
                    resume_generation(study=study)
            if follow and not current_app.conf.task_always_eager:
                bars.follow()
        finally:
            bars.close()
        self.stdout.write("")
        for study in studies:
            study.refresh_from_db()
            missing = study_missing_clips(study=study)
            if study.status == Study.Status.DRAFT and not missing:
                study_launch(study=study)
                study.refresh_from_db()
            state = study.status if not missing else f"draft ({len(missing)} clip(s) still generating)"
            self.stdout.write(f"{study.name} [{state}]")
            self.stdout.write(f"  participant link: {base_url}/s/{study.slug}/")
            self.stdout.write(
                "  MTurk-style link: " + platform_link(f"{base_url}/s/{study.slug}/", Study.Platform.MTURK)
            )
        self.stdout.write("")
        self.stdout.write(f"admin: {base_url}/admin/  user: {ADMIN_USER}  password: {password}")

    def _experimenter(self) -> str:
        stored = Path(settings.VAR_DIR) / "experimenter-password.txt"
        password = os.environ.get("KINOPSIS_ADMIN_PASSWORD")
        if not password:
            password = stored.read_text().strip() if stored.exists() else secrets.token_urlsafe(9)
        user, created = User.objects.get_or_create(
            username=ADMIN_USER, defaults={"email": "experimenter@localhost"}
        )
        if created or not user.check_password(password):
            user.set_password(password)
        user.is_staff = user.is_superuser = True
        user.save()
        stored.parent.mkdir(parents=True, exist_ok=True)
        stored.write_text(password + "\n")
        stored.chmod(0o600)
        return password

    def _database(self, repetitions: int) -> MotionDatabase:
        # heavy (numba): only when seeding
        from synthesis.demo_actor import ACTORS, DEMO_ACTOR_VERSION, write_demo_database

        # Versioned, so an installation seeded before the actor changed gets the new motion
        # (its old database and studies stay as they were).
        name = f"{DEMO_DB} v{DEMO_ACTOR_VERSION}"
        existing = MotionDatabase.objects.filter(name=name).first()
        if existing is not None and existing.records.exists():
            return existing
        # A local source folder to import from (under MEDIA_ROOT, or the cache in S3 mode).
        folder = media_store.scratch_path(f"mocap/demo-actor-source-v{DEMO_ACTOR_VERSION}")
        if not (folder / "metadata.csv").exists():
            write_demo_database(folder, repetitions=repetitions, seed=0, actors=tuple(ACTORS))
        return motion_database_import_folder(name=name, folder=folder, labels="metadata.csv")
