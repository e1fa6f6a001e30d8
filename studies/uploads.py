"""Checks on the clips experimenters upload: a real video a browser plays, within the size limit.

The file name proves nothing, so the container is recognised by its first bytes (WebM's EBML
header with the ``webm`` doc type, MP4's ``ftyp`` box) and the whole file must then decode
with OpenCV (:func:`synthesis.encode.probe_video`), which also gives the true duration.
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass
from pathlib import Path

from django.core.exceptions import ValidationError
from django.core.files.uploadedfile import UploadedFile

from synthesis.encode import VideoInfo, probe_video

__all__ = ["CheckedVideo", "video_upload_check"]

_EBML = b"\x1a\x45\xdf\xa3"
_SUFFIXES = {".webm": "webm", ".mp4": "mp4"}


@dataclass(frozen=True)
class CheckedVideo:
    container: str  # "webm" or "mp4"
    info: VideoInfo
    sha256: str


def _container(head: bytes) -> str | None:
    if head.startswith(_EBML) and b"webm" in head[:64]:
        return "webm"
    if head[4:8] == b"ftyp":
        return "mp4"
    return None


def video_upload_check(upload: UploadedFile, *, max_bytes: int) -> CheckedVideo:
    """Accept ``upload`` only if it is a decodable WebM or MP4 of at most ``max_bytes``.

    Raises ValidationError with a message for the experimenter otherwise.
    """
    if upload.size is None or upload.size > max_bytes:
        raise ValidationError(
            f"The video is {(upload.size or 0) / 1e6:.1f} MB; the limit is {max_bytes / 1e6:.0f} MB."
        )
    suffix = Path(upload.name or "").suffix.lower()
    if suffix not in _SUFFIXES:
        raise ValidationError("Upload a WebM (.webm) or MP4 (.mp4) video.")
    upload.seek(0)
    head = upload.read(64)
    if _container(head) != _SUFFIXES[suffix]:
        raise ValidationError(f"This file is not a {_SUFFIXES[suffix].upper()} video.")
    digest = hashlib.sha256()
    with tempfile.NamedTemporaryFile(suffix=suffix) as copy:
        upload.seek(0)
        for chunk in upload.chunks():
            digest.update(chunk)
            copy.write(chunk)
        copy.flush()
        try:
            info = probe_video(copy.name)
        except OSError:
            info = None
    upload.seek(0)
    if info is None or info.n_frames < 1 or info.width < 1 or info.height < 1 or info.fps <= 0:
        raise ValidationError("This video cannot be decoded (damaged or an unsupported codec).")
    return CheckedVideo(container=_SUFFIXES[suffix], info=info, sha256=digest.hexdigest())
