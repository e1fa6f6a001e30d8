"""``python manage.py build_paper_studies DATABASE``: the paper's two studies in one command.

Study 2 is queued first: its re-sampling runs are the longest tasks and its renders wait for
them, so the workers start them before study 1's renders, which fill the other workers
meanwhile. A progress bar per study follows the work until done (in-process without a
broker; on the workers with one, unless ``--no-follow``).
"""

from __future__ import annotations

from celery import current_app
from django.core.management.base import BaseCommand, CommandError

from studies.generation_bars import GenerationBars
from studies.models import MotionDatabase
from studies.services import ServiceError
from studies.services.paper_studies import STUDY1_SLUG, STUDY2_SLUG, study1_build, study2_build


class Command(BaseCommand):
    help = (
        "Build study 1 (representation, 10 groups) and study 2 (generation source, 3 groups) "
        "from a motion database, and queue their clips."
    )

    def add_arguments(self, parser) -> None:
        parser.add_argument("database", help="name of an imported motion database")
        parser.add_argument("--study", choices=["1", "2", "both"], default="both")
        parser.add_argument("--actor", help="study 2's actor (default: the first)")
        parser.add_argument(
            "--frames", type=int, default=30_000, help="length of study 2's re-sampled sequences (frames)"
        )
        parser.add_argument(
            "--selection",
            choices=["automatic", "annotators"],
            default="automatic",
            help="how study 2's re-sampled candidates are chosen",
        )
        parser.add_argument("--target", type=int, default=20, help="participants per group")
        parser.add_argument("--size", default="640x480", help="clip size in pixels, WIDTHxHEIGHT")
        parser.add_argument(
            "--timeout",
            type=float,
            help="stop following the workers after this many seconds (the work goes on; exit status 1)",
        )
        parser.add_argument(
            "--no-follow",
            action="store_true",
            help="return once the work is queued, without following the workers' progress",
        )

    def handle(
        self,
        *args,
        database: str,
        study: str,
        actor: str | None,
        frames: int,
        selection: str,
        target: int,
        size: str,
        timeout: float | None,
        no_follow: bool,
        **options,
    ) -> None:
        db = MotionDatabase.objects.filter(name=database).first()
        if db is None:
            raise CommandError(f"no motion database named {database!r}")
        if frames <= 0:
            raise CommandError("--frames must be positive")
        width, _, height = size.partition("x")
        if not (width.isdigit() and height.isdigit() and int(width) > 0 and int(height) > 0):
            raise CommandError(f"--size must be WIDTHxHEIGHT in pixels, got {size!r}")
        pixels = (int(width), int(height))
        slugs = {"1": [STUDY1_SLUG], "2": [STUDY2_SLUG]}.get(study, [STUDY1_SLUG, STUDY2_SLUG])
        # The bars write to the raw stream: Django's wrapper would end each redraw with a newline.
        bars = GenerationBars(slugs, file=self.stderr._out)
        try:
            with bars.in_process():
                built = {}
                if study in ("2", "both"):
                    built["2"] = study2_build(
                        database=db,
                        actor=actor,
                        n_frames=frames,
                        selection=selection,
                        size=pixels,
                        target_per_group=target,
                    )
                if study in ("1", "both"):
                    built["1"] = study1_build(database=db, size=pixels, target_per_group=target)
            if not no_follow and not current_app.conf.task_always_eager:
                if not bars.follow(timeout_s=timeout):
                    raise CommandError(f"the workers are still generating after {timeout:g} s")
        except (ServiceError, ValueError) as exc:
            raise CommandError(str(exc)) from None
        finally:
            bars.close()
        built = [built[k] for k in sorted(built)]
        for s in built:
            self.stdout.write(
                f"{s.slug}: {s.groups.count()} groups, {sum(g.clips.count() for g in s.groups.all())} clips"
            )
