"""``python manage.py requeue_pending``: send again the work that waited for the broker."""

from django.core.management.base import BaseCommand

from studies.dispatch import requeue_pending


class Command(BaseCommand):
    help = "Send every queued report, clip render and re-sampling run to the workers again."

    def handle(self, *args, **options) -> None:
        counts = requeue_pending()
        self.stdout.write(", ".join(f"{n} {what}" for what, n in counts.items()) + " sent")
