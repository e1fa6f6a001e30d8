"""Importing a motion database: a folder or zip of BVH files with a CSV of labels.

The CSV (``labels.csv`` in the archive, or ``metadata.csv`` as the demo actor writes it)
has one row per file with columns ``file, actor, emotion, action, repetition``.

An upload is hostile until proven otherwise, so an import
- reads only what the archive holds: ``labels.csv`` may name only the archive's own BVH
  members (never an absolute path, ``..`` or a file already on the server);
- unpacks into a fresh temporary folder, counting the bytes actually written (a zip may lie
  about its sizes), with the number of files and total size bounded;
- parses every BVH before anything is stored, and its errors name the file and line but
  never echo the file's content;
- moves the folder into place only on success, always under a new name (never onto an
  existing database's folder), and deletes everything it wrote on failure.
"""

from __future__ import annotations

import csv
import io
import secrets
import shutil
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from django.conf import settings
from django.db import transaction
from django.utils.text import slugify

from studies import media_store
from studies.models import MotionDatabase, MotionRecord
from studies.services.stimuli import file_sha256, media_path
from synthesis.bvh import BVHError, read_bvh

__all__ = ["motion_database_import_folder", "motion_database_import_zip", "LABEL_COLUMNS", "MAX_FILES"]

LABEL_COLUMNS = ("file", "actor", "emotion", "action", "repetition")
LABEL_NAMES = ("labels.csv", "metadata.csv")
MAX_FILES = 2000
_CHUNK = 1 << 20


def _labels(text: str, *, source: str) -> list[dict]:
    reader = csv.DictReader(io.StringIO(text.lstrip("\ufeff")))
    try:
        fields, rows = reader.fieldnames or [], list(reader)
    except csv.Error as exc:
        raise ValueError(f"{source} cannot be read as CSV ({exc})") from None
    missing = [c for c in LABEL_COLUMNS if c not in fields]
    if missing:
        raise ValueError(f"{source} lacks the column(s) {', '.join(missing)}")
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
        row["line"] = i
    return rows


def _member(name: str) -> PurePosixPath | None:
    """The archive-relative path of a BVH member, or None if it would leave the folder."""
    path = PurePosixPath(name.replace("\\", "/"))
    if path.is_absolute() or ".." in path.parts or not path.parts or ":" in path.parts[0]:
        return None
    return path


def _new_folder_rel(name: str) -> Path:
    # Never the folder of an existing database, even one with the same slug.
    return Path("mocap") / f"{slugify(name)[:40] or 'motion'}-{secrets.token_hex(4)}"


def _staging_dir() -> Path:
    if media_store.s3_enabled():  # uploaded file by file from a local folder
        return Path(tempfile.mkdtemp(prefix="kinopsis-import-"))
    parent = media_path("mocap")
    parent.mkdir(parents=True, exist_ok=True)
    # On the same file system as the final folder, so moving it into place is one rename.
    return Path(tempfile.mkdtemp(prefix=".import-", dir=parent))


def _parse_all(staging: Path, rows: list[dict], *, source: str) -> list[dict]:
    """Parse every labelled BVH in ``staging``; return the records' fields."""
    present = {p.relative_to(staging).as_posix() for p in staging.rglob("*.bvh")}
    parsed = []
    for row in rows:
        member = _member(row["file"].strip())
        key = member.as_posix() if member is not None else None
        if key not in present:
            raise ValueError(
                f"{source} line {row['line']}: {row['file'][:200]!r} is not a BVH file of the archive"
            )
        path = staging / key
        try:
            motion = read_bvh(path)
        except (ValueError, OSError) as exc:  # BVHError is a ValueError; UnicodeDecodeError too
            line = f" (line {exc.line})" if isinstance(exc, BVHError) and exc.line else ""
            raise ValueError(f"{key} is not a valid BVH file{line}") from None
        parsed.append(
            {
                **row,
                "file": key,
                "fps": motion.fps,
                "n_frames": motion.n_frames,
                "checksum": file_sha256(path),
            }
        )
    return parsed


@transaction.atomic
def _store(name: str, folder_rel: Path, parsed: list[dict]) -> MotionDatabase:
    database = MotionDatabase.objects.create(name=name, directory=str(folder_rel))
    MotionRecord.objects.bulk_create(
        MotionRecord(
            database=database,
            file=str(folder_rel / row["file"]),
            actor=row["actor"].strip(),
            emotion=row["emotion"].strip(),
            action=row["action"].strip(),
            repetition=row["repetition"],
            fps=row["fps"],
            n_frames=row["n_frames"],
            checksum=row["checksum"],
        )
        for row in parsed
    )
    return database


def _finish(name: str, staging: Path, label_text: str, *, source: str) -> MotionDatabase:
    """Validate the staged files against the labels, move them into place and register them."""
    parsed = _parse_all(staging, _labels(label_text, source=source), source=source)
    folder_rel = _new_folder_rel(name)
    stored = []
    try:
        stored = media_store.store_tree(folder_rel, staging)
        return _store(name, folder_rel, parsed)
    except BaseException:
        for stored_name in stored:
            media_store.delete(stored_name)
        shutil.rmtree(media_store.scratch_path(folder_rel), ignore_errors=True)
        raise


def _check_name(name: str) -> None:
    if MotionDatabase.objects.filter(name=name).exists():
        raise ValueError(f"a motion database named {name!r} exists already; choose another name")


def motion_database_import_folder(*, name: str, folder: Path, labels: str = "labels.csv") -> MotionDatabase:
    """Copy a folder of BVH files with its labels CSV into the media folder and register it."""
    _check_name(name)
    folder = Path(folder)
    label_path = folder / labels
    if not label_path.exists() and (folder / "metadata.csv").exists():
        label_path = folder / "metadata.csv"
    label_text = label_path.read_text(encoding="utf-8")
    rows = _labels(label_text, source=label_path.name)
    staging = _staging_dir()
    try:
        for row in rows:
            member = _member(row["file"].strip())
            src = folder / member if member is not None else None
            if src is None or not src.is_file() or folder.resolve() not in src.resolve().parents:
                raise ValueError(f"{label_path.name} line {row['line']}: {row['file']!r} is not in {folder}")
            (staging / member).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, staging / member)
        return _finish(name, staging, label_text, source=label_path.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _extract(zf: zipfile.ZipFile, staging: Path, *, max_bytes: int) -> str:
    """Write the archive's BVH members under ``staging``; return the labels' text."""
    members = [m for m in zf.infolist() if not m.is_dir()]
    if len(members) > MAX_FILES:
        raise ValueError(f"the archive holds more than {MAX_FILES} files")
    label_text, written = None, 0
    for m in members:
        member = _member(m.filename)
        if member is None or (m.external_attr >> 16) & 0o170000 == 0o120000:
            raise ValueError(f"{m.filename[:200]!r} would be written outside the database folder")
        if member.name.startswith(".") or "__MACOSX" in member.parts:
            continue
        if member.name in LABEL_NAMES and len(member.parts) == 1:
            if m.file_size > 10 * _CHUNK:
                raise ValueError("labels.csv is larger than 10 MiB")
            try:
                label_text = zf.read(m)[: 10 * _CHUNK].decode("utf-8")
            except UnicodeDecodeError:
                raise ValueError("labels.csv is not UTF-8 text") from None
            continue
        if member.suffix.lower() != ".bvh":
            raise ValueError(f"{m.filename[:200]!r} is not a BVH file")
        dest = staging / member
        dest.parent.mkdir(parents=True, exist_ok=True)
        with zf.open(m) as src, open(dest, "wb") as out:
            while chunk := src.read(_CHUNK):
                written += len(chunk)
                if written > max_bytes:  # counted as written, whatever the header declared
                    raise ValueError(f"the archive unpacks to more than {max_bytes // 2**20} MiB")
                out.write(chunk)
    if label_text is None:
        raise ValueError("the archive has no labels.csv")
    return label_text


def motion_database_import_zip(*, name: str, archive, max_bytes: int | None = None) -> MotionDatabase:
    """Extract a zip of BVH files and ``labels.csv`` safely and register the database.

    Raises ValueError with a message for the experimenter when the archive is refused; then
    nothing of it is left on disk or in the database.
    """
    max_bytes = max_bytes or settings.KINOPSIS_MAX_MOCAP_UPLOAD
    _check_name(name)
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError, EOFError):
        raise ValueError("the upload is not a zip archive") from None
    declared = sum(m.file_size for m in zf.infolist())
    if declared > max_bytes:
        raise ValueError(f"the archive unpacks to more than {max_bytes // 2**20} MiB")
    staging = _staging_dir()
    try:
        try:
            label_text = _extract(zf, staging, max_bytes=max_bytes)
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError) as exc:
            # Corrupt data, a CRC mismatch, an unsupported compression or an encrypted member.
            raise ValueError(f"the archive is damaged or unsupported ({type(exc).__name__})") from None
        return _finish(name, staging, label_text, source="labels.csv")
    finally:
        shutil.rmtree(staging, ignore_errors=True)
