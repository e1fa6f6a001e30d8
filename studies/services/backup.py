"""Back up and restore a whole Kinopsis installation: the database and the media files.

A backup is a folder:

- ``database.xml``: every row (Django's ``dumpdata`` with natural keys, so it loads into any
  database engine Django supports: PostgreSQL to SQLite and back). XML, not JSON, because
  Django's JSON encoder cuts timestamps to milliseconds and a backup must give back every
  microsecond the database held;
- ``media/``: a copy of every stored media file (clips, posters, reports, motion databases),
  under the same relative paths, listed and copied through the storage API
  (``studies.media_store``): from ``MEDIA_ROOT`` or from the S3 bucket alike;
- ``manifest.json``: the format version, when and from which engine it was made, the
  migrations the database had, and each media file's size and SHA-256.

Restoring checks the manifest before it writes anything: a damaged or incomplete backup, a
database that is not empty, or a database migrated differently from the backup's is refused
with the reason. Django's ``dumpdata``/``loaddata`` do the rows (they reset PostgreSQL's
sequences after loading); only the manifest and the media copy are written here.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from django.apps import apps
from django.core.management import call_command
from django.db import connection, transaction
from django.db.migrations.recorder import MigrationRecorder
from django.utils import timezone

from studies import media_store
from studies.services.slots import groups_recount

FORMAT = "kinopsis-backup/1"
DATABASE_FILE = "database.xml"
MANIFEST_FILE = "manifest.json"
MEDIA_DIR = "media"
# Rebuilt by ``migrate`` (content types, permissions) or worthless after a move (sessions,
# the periodic work's leases: the new installation's scheduler takes its own).
EXCLUDED_MODELS = ["contenttypes", "auth.permission", "sessions", "studies.periodiclease"]
# Apps whose rows say whether a database already holds a Kinopsis installation.
DATA_APPS = ("studies",)


class BackupError(Exception):
    """A backup that cannot be made or restored; the message says why."""


@dataclass(frozen=True)
class BackupSummary:
    """What a backup or restore moved: rows, media files and their bytes."""

    directory: Path
    rows: int
    files: int
    bytes: int


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _count_rows(database: Path) -> int:
    return sum(1 for _, element in ElementTree.iterparse(database) if element.tag == "object")


def _applied_migrations() -> dict[str, list[str]]:
    applied: dict[str, list[str]] = {}
    for app, name in sorted(MigrationRecorder(connection).applied_migrations()):
        applied.setdefault(app, []).append(name)
    return applied


def backup_write(*, directory: Path) -> BackupSummary:
    """Write a backup of the database and of the media storage into ``directory`` (new or empty).

    Raises BackupError when ``directory`` exists and is not empty.
    """
    directory = Path(directory)
    if directory.exists() and any(directory.iterdir()):
        raise BackupError(f"{directory} is not empty: a backup goes into a new or empty folder")
    (directory / MEDIA_DIR).mkdir(parents=True, exist_ok=True)
    database = directory / DATABASE_FILE
    call_command(
        "dumpdata",
        "--natural-foreign",
        "--natural-primary",
        format="xml",
        exclude=EXCLUDED_MODELS,
        output=str(database),
        verbosity=0,
    )
    rows = _count_rows(database)

    files = []
    for relative in media_store.names():
        target = directory / MEDIA_DIR / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        if media_store.s3_enabled():
            with media_store.open_file(relative) as source, target.open("wb") as out:
                shutil.copyfileobj(source, out, 1 << 20)
        else:
            shutil.copy2(media_store.local_path(relative), target)  # keeps the times, as before
        files.append({"path": relative, "size": target.stat().st_size, "sha256": _sha256(target)})
    manifest = {
        "format": FORMAT,
        "created_at": timezone.now().isoformat(),
        "database_vendor": connection.vendor,
        "rows": rows,
        "migrations": _applied_migrations(),
        "files": files,
    }
    (directory / MANIFEST_FILE).write_text(json.dumps(manifest, indent=1))
    return BackupSummary(directory, rows, len(files), sum(f["size"] for f in files))


def _read_manifest(directory: Path) -> dict:
    path = directory / MANIFEST_FILE
    if not path.is_file() or not (directory / DATABASE_FILE).is_file():
        raise BackupError(f"{directory} is not a Kinopsis backup (no {MANIFEST_FILE} or {DATABASE_FILE})")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise BackupError(f"{path} is damaged: {exc}") from None
    if manifest.get("format") != FORMAT:
        raise BackupError(f"{path} has format {manifest.get('format')!r}; this version reads {FORMAT!r}")
    return manifest


def _check_media(directory: Path, manifest: dict) -> None:
    for entry in manifest["files"]:
        relative = Path(entry["path"])
        if relative.is_absolute() or ".." in relative.parts:
            raise BackupError(f"the manifest names a file outside the media folder: {entry['path']}")
        source = directory / MEDIA_DIR / relative
        if not source.is_file():
            raise BackupError(f"the backup misses media file {entry['path']}")
        if source.stat().st_size != entry["size"] or _sha256(source) != entry["sha256"]:
            raise BackupError(
                f"media file {entry['path']} does not match its checksum: the backup is damaged"
            )


def _check_database(manifest: dict) -> None:
    for app in DATA_APPS:
        for model in apps.get_app_config(app).get_models():
            if model._meta.label_lower not in EXCLUDED_MODELS and model.objects.exists():
                raise BackupError(
                    f"the database already holds {model._meta.verbose_name_plural}: restore into an empty, "
                    "migrated database"
                )
    have, want = _applied_migrations(), manifest["migrations"]
    for app in sorted(set(want) | set(have)):
        if app in want and have.get(app, []) != want[app]:
            raise BackupError(
                f"the database's migrations of {app!r} differ from the backup's (backup: "
                f"{(want[app] or ['none'])[-1]}, here: {(have.get(app) or ['none'])[-1]}): "
                "run the same version's `manage.py migrate` first"
            )


def backup_restore(*, directory: Path) -> BackupSummary:
    """Restore the backup in ``directory`` into this (empty, migrated) database and media storage.

    Everything is checked first (manifest, every media checksum, an empty database at the same
    migrations, no media file that would be overwritten with other content); then the rows load
    in one transaction and the media files are copied. Raises BackupError with the reason.
    """
    directory = Path(directory)
    manifest = _read_manifest(directory)
    _check_media(directory, manifest)
    _check_database(manifest)
    stored = set(media_store.names())
    for entry in manifest["files"]:
        if entry["path"] in stored and media_store.checksum(entry["path"]) != entry["sha256"]:
            raise BackupError(
                f"{entry['path']} exists with other content: restore into an empty media folder or bucket"
            )

    with transaction.atomic():
        call_command("loaddata", str(directory / DATABASE_FILE), verbosity=0)
        # The groups arrive with their counters, then each participant's insert trigger adds
        # its slot again: count them from the participants once everything is in.
        groups_recount()
    copied = 0
    for entry in manifest["files"]:
        if entry["path"] not in stored:
            source = directory / MEDIA_DIR / entry["path"]
            if media_store.s3_enabled():
                media_store.save_file(entry["path"], source)
                media_store.verify(entry["path"], entry["sha256"])
            else:
                target = media_store.local_path(entry["path"])
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, target)
            copied += 1
    return BackupSummary(directory, manifest["rows"], copied, sum(f["size"] for f in manifest["files"]))
