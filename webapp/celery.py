"""The Celery app. Reads ``CELERY_*`` Django settings (eager when no broker is set)."""

import os

from celery import Celery

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "webapp.settings.local")

app = Celery("kinopsis")
app.config_from_object("django.conf:settings", namespace="CELERY")
app.autodiscover_tasks()
