"""``python manage.py build_paper_studies DATABASE``: the paper's two studies in one command."""

from __future__ import annotations

from django.core.management.base import BaseCommand, CommandError

from studies.models import MotionDatabase
from studies.services import ServiceError
from studies.services.paper_studies import study1_build, study2_build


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

    def handle(
        self,
        *args,
        database: str,
        study: str,
        actor: str | None,
        frames: int,
        selection: str,
        target: int,
        **options,
    ) -> None:
        db = MotionDatabase.objects.filter(name=database).first()
        if db is None:
            raise CommandError(f"no motion database named {database!r}")
        if frames <= 0:
            raise CommandError("--frames must be positive")
        try:
            built = []
            if study in ("1", "both"):
                built.append(study1_build(database=db, target_per_group=target))
            if study in ("2", "both"):
                built.append(
                    study2_build(
                        database=db,
                        actor=actor,
                        n_frames=frames,
                        selection=selection,
                        target_per_group=target,
                    )
                )
        except (ServiceError, ValueError) as exc:
            raise CommandError(str(exc)) from None
        for s in built:
            self.stdout.write(
                f"{s.slug}: {s.groups.count()} groups, {sum(g.clips.count() for g in s.groups.all())} clips"
            )
