"""Media files through Django's storage API: the local folder ``MEDIA_ROOT`` or an S3 bucket.

The default storage (``STORAGES["default"]``, chosen in ``webapp.settings.base`` by
``KINOPSIS_MEDIA_BUCKET``) holds every media file under a relative name (``clips/...webm``,
``mocap/<db>/x.bvh``, ``reports/<study>/report-3/report.html``). This module is the one
place that reaches it:

- :func:`local_path`: a stored file as a local path (synthesis reads BVH files by path). On
  the filesystem, the real path under ``MEDIA_ROOT``; on S3, a copy downloaded once into
  ``KINOPSIS_MEDIA_CACHE_DIR`` (names are written once: keyed by content, or random);
- :func:`save_file` / :func:`store_tree`: a file or folder produced locally, stored under a name
  (atomically on the filesystem: a copy renamed into place; one PUT per object on S3);
- :func:`exists`, :func:`checksum` (SHA-256, hex), :func:`verify`, :func:`names`, :func:`delete`;
- :func:`private_url`: a short-lived presigned URL for a private file (S3 only), which only the
  admin views that check a permission hand out (``studies.media.private_file_response``).

On S3 every object is uploaded with ``ChecksumAlgorithm=SHA256``: the client sends the
body's SHA-256, the store checks it and keeps it, and :func:`checksum` reads it back with a HEAD
(``ChecksumMode=ENABLED``) instead of downloading the object.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

from django.conf import settings
from django.core.files.storage import Storage, storages
from storages.backends.s3 import S3Storage

from studies.media_names import content_type, is_public_name

__all__ = [
    "MediaS3Storage",
    "MediaIntegrityError",
    "s3_enabled",
    "local_path",
    "scratch_path",
    "staging_dir",
    "save_file",
    "store_tree",
    "exists",
    "checksum",
    "verify",
    "names",
    "delete",
    "open_file",
    "public_url",
    "private_url",
    "sha256_file",
]

_CHUNK = 1 << 20


class MediaIntegrityError(Exception):
    """A stored object whose checksum is not the one recorded (a damaged or replaced upload)."""


class MediaS3Storage(S3Storage):
    """The S3 storage of media: presigned URLs for the public names only.

    A clip's video and poster (:func:`studies.media.is_public_name`) get a presigned URL valid
    for ``KINOPSIS_MEDIA_URL_EXPIRY_S`` (a session), or a URL under ``KINOPSIS_MEDIA_CDN_URL``.
    Any other name gets its plain, unsigned URL, which a private bucket refuses: a private file
    is reached only through :func:`private_url`, from an admin view that checked a permission.
    """

    def url(self, name, parameters=None, expire=None, http_method=None):
        if not is_public_name(name):
            return self.unsigned_connection.meta.client.generate_presigned_url(
                "get_object", Params={"Bucket": self.bucket_name, "Key": self._normalize_name(name)}
            )
        cdn = getattr(settings, "KINOPSIS_MEDIA_CDN_URL", "")
        if cdn:
            return f"{cdn.rstrip('/')}/{name}"
        return super().url(name, parameters=parameters, expire=expire, http_method=http_method)


def _storage() -> Storage:
    # The handler's instance (not the lazy ``default_storage``): reset when a test overrides STORAGES.
    return storages["default"]


def s3_enabled() -> bool:
    """Whether media live in an S3 bucket (else under ``MEDIA_ROOT``)."""
    return isinstance(_storage(), S3Storage)


def _s3() -> S3Storage:
    return _storage()


def _key(name: str) -> str:
    return _s3()._normalize_name(str(PurePosixPath(name)))


def _client():
    return _s3().connection.meta.client


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of the file at ``path``."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(_CHUNK), b""):
            digest.update(block)
    return digest.hexdigest()


def _fs_path(name: str | os.PathLike) -> Path:
    return Path(settings.MEDIA_ROOT) / name


def _cache_dir() -> Path:
    return Path(settings.KINOPSIS_MEDIA_CACHE_DIR)


def local_path(name: str | os.PathLike) -> Path:
    """The stored file ``name`` as a local path to read (downloaded once on S3).

    On the filesystem, the path under ``MEDIA_ROOT`` whether or not the file exists (as
    ``media_path`` always was). On S3 a missing object raises FileNotFoundError.
    """
    if not s3_enabled():
        return _fs_path(name)
    name = str(PurePosixPath(name))
    target = _cache_dir() / name
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".dl-", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            try:
                _client().download_fileobj(_s3().bucket_name, _key(name), fh)
            except Exception as exc:
                if _is_not_found(exc):
                    raise FileNotFoundError(f"No such file in the media bucket: {name!r}") from None
                raise
        os.replace(tmp, target)  # another worker's identical copy may win: same content
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return target


def scratch_path(name: str | os.PathLike) -> Path:
    """A local working path for ``name`` that is not stored (e.g. a source folder to import).

    On the filesystem it is the path under ``MEDIA_ROOT`` (as before); on S3, under the cache.
    """
    return _fs_path(name) if not s3_enabled() else _cache_dir() / name


@contextlib.contextmanager
def staging_dir(parent: str | os.PathLike) -> Iterator[Path]:
    """A fresh temporary folder to build an output in, removed afterwards.

    On the filesystem it is inside ``MEDIA_ROOT/parent`` (hidden), so :func:`store_tree` moves
    the finished folder into place with one rename; on S3, in the system's temporary folder.
    """
    if s3_enabled():
        base = None
    else:
        base = _fs_path(parent)
        base.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".staging-", dir=base))
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _put(client, *, bucket: str, key: str, body, **extra) -> None:
    """One PUT of ``body``; the SDK sends its SHA-256, which the store checks and keeps."""
    client.put_object(Bucket=bucket, Key=key, Body=body, ChecksumAlgorithm="SHA256", **extra)


def save_file(name: str | os.PathLike, source: str | os.PathLike) -> str:
    """Store the local file ``source`` under ``name`` (replacing it); return its SHA-256 (hex).

    On the filesystem a copy is renamed into place, so a reader never sees half a file.
    """
    name, source = str(PurePosixPath(name)), Path(source)
    digest = sha256_file(source)
    if not s3_enabled():
        target = _fs_path(name)
        if target.resolve() == source.resolve():
            return digest
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}-", dir=target.parent)
        os.close(fd)
        try:
            shutil.copyfile(source, tmp)
            os.chmod(tmp, 0o644)
            os.replace(tmp, target)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        return digest
    with open(source, "rb") as body:
        _put(
            _client(),
            bucket=_s3().bucket_name,
            key=_key(name),
            body=body,
            ContentType=content_type(name),
            Metadata={"sha256": digest},
        )
    cached = _cache_dir() / name
    if cached.exists():  # a stale local copy of an earlier object of that name
        cached.unlink()
    return digest


def store_tree(name: str | os.PathLike, folder: str | os.PathLike, *, replace: bool = False) -> list[str]:
    """Store every file under the local ``folder`` as ``name/<relative path>``; return the names.

    On the filesystem ``folder`` (from :func:`staging_dir`) is renamed to ``MEDIA_ROOT/name``,
    which must not exist yet (FileExistsError otherwise) unless ``replace`` (it is removed first).
    """
    folder, prefix = Path(folder), PurePosixPath(name)
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    stored = [str(prefix / p.relative_to(folder).as_posix()) for p in files]
    if not s3_enabled():
        target = _fs_path(prefix)
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.exists() and replace:
            shutil.rmtree(target)
        if target.exists():
            raise FileExistsError(f"{target} exists already")
        try:
            os.rename(folder, target)
        except OSError:  # another file system: copy, then it is in place
            shutil.copytree(folder, target)
        return stored
    for path, stored_name in zip(files, stored, strict=True):
        save_file(stored_name, path)
    return stored


def _is_not_found(exc: Exception) -> bool:
    code = getattr(exc, "response", {}).get("Error", {}).get("Code", "")
    return str(code) in ("404", "NoSuchKey", "NotFound")


def exists(name: str | os.PathLike) -> bool:
    """Whether ``name`` is stored (one HEAD on S3)."""
    if not s3_enabled():
        return _fs_path(name).is_file()
    return _storage().exists(str(PurePosixPath(name)))


def checksum(name: str | os.PathLike) -> str:
    """SHA-256 (hex) of the stored file ``name``; FileNotFoundError when it is not stored.

    On S3, the checksum the store computed on upload (one HEAD); an object stored without one
    (uploaded by another tool) is read and hashed.
    """
    name = str(PurePosixPath(name))
    if not s3_enabled():
        return sha256_file(_fs_path(name))
    try:
        head = _client().head_object(Bucket=_s3().bucket_name, Key=_key(name), ChecksumMode="ENABLED")
    except Exception as exc:
        if _is_not_found(exc):
            raise FileNotFoundError(f"No such file in the media bucket: {name!r}") from None
        raise
    stored = head.get("ChecksumSHA256", "")
    if stored and "-" not in stored:  # a multipart upload's is a checksum of checksums
        return base64.b64decode(stored).hex()
    digest = hashlib.sha256()
    with _storage().open(name, "rb") as fh:
        for block in iter(lambda: fh.read(_CHUNK), b""):
            digest.update(block)
    return digest.hexdigest()


def verify(name: str | os.PathLike, expected: str) -> None:
    """Raise MediaIntegrityError unless ``name`` is stored with SHA-256 ``expected`` (hex)."""
    try:
        found = checksum(name)
    except FileNotFoundError:
        raise MediaIntegrityError(f"{name} was not stored") from None
    if found != expected:
        raise MediaIntegrityError(
            f"{name} is stored with SHA-256 {found[:16]}..., not the {expected[:16]}... uploaded: "
            "the upload was damaged or replaced"
        )


def names(prefix: str = "") -> list[str]:
    """Every stored file's name (sorted), under ``prefix`` if given; no symlink on disk."""
    if not s3_enabled():
        root = Path(settings.MEDIA_ROOT)
        base = root / prefix
        if not base.exists():
            return []
        return sorted(
            p.relative_to(root).as_posix() for p in base.rglob("*") if p.is_file() and not p.is_symlink()
        )
    storage = _s3()
    location = storage._normalize_name("") if storage.location else ""
    strip = len(location.rstrip("/") + "/") if location else 0
    found = []
    for page in (
        _client()
        .get_paginator("list_objects_v2")
        .paginate(Bucket=storage.bucket_name, Prefix=location + prefix)
    ):
        found += [item["Key"][strip:] for item in page.get("Contents", [])]
    return sorted(found)


def delete(name: str | os.PathLike) -> None:
    """Remove the stored file ``name`` (nothing if absent)."""
    if not s3_enabled():
        with contextlib.suppress(FileNotFoundError):
            _fs_path(name).unlink()
        return
    _storage().delete(str(PurePosixPath(name)))


def open_file(name: str | os.PathLike):
    """The stored file ``name`` open for reading (binary)."""
    return _storage().open(str(PurePosixPath(name)), "rb")


def public_url(name: str) -> str:
    """The URL a participant's browser loads a public file (clip, poster) from."""
    return _storage().url(name)


def private_url(name: str, *, download_name: str, inline: bool) -> str:
    """A presigned URL of the private file ``name``, valid ``KINOPSIS_MEDIA_PRIVATE_URL_EXPIRY_S``.

    S3 only. The store answers with the given disposition and type, never cached.
    """
    disposition = "inline" if inline else "attachment"
    params = {
        "Bucket": _s3().bucket_name,
        "Key": _key(name),
        "ResponseContentDisposition": f'{disposition}; filename="{download_name}"',
        "ResponseContentType": content_type(name),
        "ResponseCacheControl": "private, no-store",
    }
    return _client().generate_presigned_url(
        "get_object", Params=params, ExpiresIn=settings.KINOPSIS_MEDIA_PRIVATE_URL_EXPIRY_S
    )
