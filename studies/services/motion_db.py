"""Importing a motion database: a folder or zip of BVH files with a CSV of labels.

The CSV (``labels.csv`` in the archive, or ``metadata.csv`` as the demo actor writes it)
has one row per file with columns ``file, actor, emotion, action, repetition``. Archives
are extracted member by member under the database folder: absolute paths, ``..`` and links
are refused (no write outside the folder), sizes are capped, and every BVH is parsed before
anything is stored.
"""

from __future__ import annotations

import csv
import io
import shutil
import zipfile
from pathlib import Path, PurePosixPath

from django.conf import settings
from django.db import transaction
from django.utils.text import slugify

from studies.models import MotionDatabase, MotionRecord
from studies.services.stimuli import file_sha256, media_path

__all__ = ["motion_database_import_folder", "motion_database_import_zip", "LABEL_COLUMNS"]

LABEL_COLUMNS = ("file", "actor", "emotion", "action", "repetition")
MAX_FILES = 2000


def _labels(text: str, *, source: str) -> list[dict]:
    reader = csv.DictReader(io.StringIO(text.lstrip("\ufeff")))
    missing = [c for c in LABEL_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise ValueError(f"{source} lacks the column(s) {', '.join(missing)}")
    rows = list(reader)
    if not rows:
        raise ValueError(f"{source} has no rows")
    for i, row in enumerate(rows, start=2):
        for c in LABEL_COLUMNS:
            if not (row.get(c) or "").strip():
                raise ValueError(f"{source} line {i}: `{c}` is empty")
        try:
            row["repetition"] = int(row["repetition"])
        except ValueError:
            raise ValueError(f"{source} line {i}: `repetition` must be a whole number") from None
    return rows


@transaction.atomic
def _store(name: str, folder_rel: Path, rows: list[dict]) -> MotionDatabase:
    from synthesis.bvh import read_bvh

    database, _ = MotionDatabase.objects.get_or_create(name=name, defaults={"directory": str(folder_rel)})
    for row in rows:
        rel = folder_rel / row["file"]
        path = media_path(rel)
        if not path.is_file():
            raise ValueError(f"labels name {row['file']!r}, which is not in the archive")
        motion = read_bvh(path)
        MotionRecord.objects.update_or_create(
            database=database,
            file=str(rel),
            defaults=dict(
                actor=row["actor"].strip(),
                emotion=row["emotion"].strip(),
                action=row["action"].strip(),
                repetition=row["repetition"],
                fps=motion.fps,
                n_frames=motion.n_frames,
                checksum=file_sha256(path),
            ),
        )
    return database


def motion_database_import_folder(*, name: str, folder: Path, labels: str = "labels.csv") -> MotionDatabase:
    """Copy a folder of BVH files with its labels CSV into the media folder and register it."""
    folder = Path(folder)
    label_path = folder / labels
    if not label_path.exists() and (folder / "metadata.csv").exists():
        label_path = folder / "metadata.csv"
    rows = _labels(label_path.read_text(encoding="utf-8"), source=label_path.name)
    folder_rel = Path("mocap") / slugify(name)
    target = media_path(folder_rel)
    target.mkdir(parents=True, exist_ok=True)
    for row in rows:
        member = PurePosixPath(row["file"])
        if member.is_absolute() or ".." in member.parts:
            raise ValueError(f"{row['file']!r} points outside the database folder")
        src = folder / member
        if src.resolve() != (target / member).resolve():
            (target / member).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, target / member)
    return _store(name, folder_rel, rows)


def motion_database_import_zip(*, name: str, archive, max_bytes: int | None = None) -> MotionDatabase:
    """Extract a zip of BVH files and ``labels.csv`` safely and register the database."""
    max_bytes = max_bytes or settings.KINOPSIS_MAX_MOCAP_UPLOAD
    try:
        zf = zipfile.ZipFile(archive)
    except zipfile.BadZipFile:
        raise ValueError("the upload is not a zip archive") from None
    members = [m for m in zf.infolist() if not m.is_dir()]
    if len(members) > MAX_FILES:
        raise ValueError(f"the archive holds more than {MAX_FILES} files")
    if sum(m.file_size for m in members) > max_bytes:
        raise ValueError(f"the archive unpacks to more than {max_bytes // 2**20} MiB")
    folder_rel = Path("mocap") / slugify(name)
    target = media_path(folder_rel).resolve()
    label_text = None
    for m in members:
        member = PurePosixPath(m.filename)
        if member.is_absolute() or ".." in member.parts or (m.external_attr >> 16) & 0o170000 == 0o120000:
            raise ValueError(f"{m.filename!r} would be written outside the database folder")
        if member.name.startswith(".") or "__MACOSX" in member.parts:
            continue
        if member.name in ("labels.csv", "metadata.csv"):
            label_text = zf.read(m).decode("utf-8")
            continue
        if member.suffix.lower() != ".bvh":
            raise ValueError(f"{m.filename!r} is not a BVH file")
        dest = (target / member).resolve()
        if target not in dest.parents:
            raise ValueError(f"{m.filename!r} would be written outside the database folder")
        dest.parent.mkdir(parents=True, exist_ok=True)
        with zf.open(m) as src, open(dest, "wb") as out:
            shutil.copyfileobj(src, out)
    if label_text is None:
        raise ValueError("the archive has no labels.csv")
    return _store(name, folder_rel, _labels(label_text, source="labels.csv"))
