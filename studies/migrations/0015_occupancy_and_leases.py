"""Beyond one machine: per-group occupancy counters kept by triggers, so enrolment needs no
study-wide lock, and the leases of periodic work, so it runs once per period.

``Group.occupied`` (real participants) and ``Group.pilot_occupied`` count the participants
holding a slot (status active or completed). Row triggers on ``studies_participant`` move
them on every insert, delete and change of status, group or pilot flag, in the writer's own
transaction: bulk updates (abandonment sweeps, the platforms' sync), the admin and raw SQL
included, so the counters cannot drift. The SQL lives here, not imported from the app, so
the migration keeps meaning what it meant when later code changes.
"""

from django.db import migrations, models

OCCUPYING = "('active', 'completed')"

POSTGRES_UP = f"""
CREATE OR REPLACE FUNCTION studies_group_occupancy() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF TG_OP <> 'INSERT' AND OLD.status IN {OCCUPYING} THEN
        UPDATE studies_group
           SET occupied = occupied - (NOT OLD.is_pilot)::int,
               pilot_occupied = pilot_occupied - OLD.is_pilot::int
         WHERE id = OLD.group_id;
    END IF;
    IF TG_OP <> 'DELETE' AND NEW.status IN {OCCUPYING} THEN
        UPDATE studies_group
           SET occupied = occupied + (NOT NEW.is_pilot)::int,
               pilot_occupied = pilot_occupied + NEW.is_pilot::int
         WHERE id = NEW.group_id;
    END IF;
    RETURN NULL;
END $$;
CREATE TRIGGER studies_participant_occupancy_insdel
    AFTER INSERT OR DELETE ON studies_participant
    FOR EACH ROW EXECUTE FUNCTION studies_group_occupancy();
-- Only a change that moves a slot touches the group row: completing (active -> completed)
-- or a touch of last_activity_at leaves it alone, so answers never queue on a group's lock.
CREATE TRIGGER studies_participant_occupancy_upd
    AFTER UPDATE OF status, group_id, is_pilot ON studies_participant
    FOR EACH ROW
    WHEN ((OLD.status IN {OCCUPYING}) IS DISTINCT FROM (NEW.status IN {OCCUPYING})
          OR OLD.group_id IS DISTINCT FROM NEW.group_id
          OR OLD.is_pilot IS DISTINCT FROM NEW.is_pilot)
    EXECUTE FUNCTION studies_group_occupancy();
"""
POSTGRES_DOWN = """
DROP TRIGGER IF EXISTS studies_participant_occupancy_upd ON studies_participant;
DROP TRIGGER IF EXISTS studies_participant_occupancy_insdel ON studies_participant;
DROP FUNCTION IF EXISTS studies_group_occupancy();
"""


def _sqlite_delta(row: str, sign: str) -> str:
    held = f"({row}.status IN {OCCUPYING})"
    return (
        f"UPDATE studies_group SET occupied = occupied {sign} ({held} AND NOT {row}.is_pilot), "
        f"pilot_occupied = pilot_occupied {sign} ({held} AND {row}.is_pilot) WHERE id = {row}.group_id;"
    )


SQLITE_UP = [
    "CREATE TRIGGER studies_participant_occupancy_ins AFTER INSERT ON studies_participant "
    f"BEGIN {_sqlite_delta('NEW', '+')} END",
    "CREATE TRIGGER studies_participant_occupancy_del AFTER DELETE ON studies_participant "
    f"BEGIN {_sqlite_delta('OLD', '-')} END",
    "CREATE TRIGGER studies_participant_occupancy_upd AFTER UPDATE OF status, group_id, is_pilot "
    f"ON studies_participant WHEN (OLD.status IN {OCCUPYING}) <> (NEW.status IN {OCCUPYING}) "
    "OR OLD.group_id <> NEW.group_id OR OLD.is_pilot <> NEW.is_pilot "
    f"BEGIN {_sqlite_delta('OLD', '-')} {_sqlite_delta('NEW', '+')} END",
]
SQLITE_DOWN = [
    f"DROP TRIGGER IF EXISTS studies_participant_occupancy_{name}" for name in ("ins", "del", "upd")
]

RECOUNT = f"""
UPDATE studies_group SET
    occupied = (SELECT count(*) FROM studies_participant p WHERE p.group_id = studies_group.id
                AND p.status IN {OCCUPYING} AND NOT p.is_pilot),
    pilot_occupied = (SELECT count(*) FROM studies_participant p WHERE p.group_id = studies_group.id
                      AND p.status IN {OCCUPYING} AND p.is_pilot)
"""


def create_triggers(apps, schema_editor):
    vendor = schema_editor.connection.vendor
    statements = {"postgresql": [POSTGRES_UP], "sqlite": SQLITE_UP}.get(vendor)
    if statements is None:
        raise RuntimeError(f"occupancy triggers are written for PostgreSQL and SQLite, not {vendor}")
    for sql in statements:
        schema_editor.execute(sql)
    schema_editor.execute(RECOUNT)


def drop_triggers(apps, schema_editor):
    vendor = schema_editor.connection.vendor
    for sql in {"postgresql": [POSTGRES_DOWN], "sqlite": SQLITE_DOWN}.get(vendor, []):
        schema_editor.execute(sql)


class Migration(migrations.Migration):
    dependencies = [
        ("studies", "0014_work_timing"),
    ]

    operations = [
        migrations.AddField(
            model_name="group",
            name="occupied",
            field=models.PositiveIntegerField(default=0, editable=False),
        ),
        migrations.AddField(
            model_name="group",
            name="pilot_occupied",
            field=models.PositiveIntegerField(default=0, editable=False),
        ),
        migrations.RunPython(create_triggers, drop_triggers),
        migrations.CreateModel(
            name="PeriodicLease",
            fields=[
                ("id", models.BigAutoField(auto_created=True, primary_key=True, serialize=False, verbose_name="ID")),
                ("name", models.CharField(max_length=100, unique=True)),
                ("due_at", models.DateTimeField(help_text="The work runs again once this time has passed.")),
                ("last_run_at", models.DateTimeField(blank=True, null=True)),
                ("runs", models.PositiveBigIntegerField(default=0)),
            ],
        ),
    ]
