"""Reports get the work timing every outbox row has (``WorkRow``): when last queued, updated.

Existing reports take them from what they have: queued when created, last changed when they
finished (or were created), so the re-send and the search for abandoned work read them right.
"""

import django.utils.timezone
from django.db import migrations, models
from django.db.models import F
from django.db.models.functions import Coalesce


def _from_existing(apps, schema_editor):
    Report = apps.get_model("studies", "Report")
    Report.objects.update(queued_at=F("created_at"), updated_at=Coalesce(F("finished_at"), F("created_at")))


class Migration(migrations.Migration):
    dependencies = [
        ("studies", "0015_occupancy_and_leases"),
    ]

    operations = [
        migrations.AddField(
            model_name="report",
            name="queued_at",
            field=models.DateTimeField(default=django.utils.timezone.now, help_text="When it was last queued."),
        ),
        migrations.AddField(
            model_name="report",
            name="updated_at",
            field=models.DateTimeField(auto_now=True),
        ),
        migrations.AlterField(
            model_name="report",
            name="finished_at",
            field=models.DateTimeField(blank=True, help_text="When it last finished.", null=True),
        ),
        migrations.RunPython(_from_existing, migrations.RunPython.noop),
    ]
