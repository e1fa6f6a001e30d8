"""Media: what is public (participants' clips and posters), what is private, and serving both.

Only two kinds of file are ever public: a clip's video and its poster, under a random (or
secret-keyed) 128-bit name that says nothing of the content, the emotion or the upload's
name (``clips/3f9c...e1.webm``, ``posters/...png``). Everything else under ``MEDIA_ROOT`` —
reports, exports, motion databases, re-sampled sequences, candidate previews — is private:
the public route answers 404 for it whatever the path, and staff reach it through admin
views that check a model permission (:func:`private_file_response`).

Browsers seek in a <video> (and Safari refuses to play at all) unless the server answers
``Range: bytes=a-b`` with 206 Partial Content. Django's static ``serve`` view does not, and
WhiteNoise serves only collected static files, so this small view does it; behind nginx the
web server can take over ``/media/clips/`` and ``/media/posters/`` (never all of ``/media/``),
or, with ``KINOPSIS_MEDIA_ACCEL_REDIRECT``, send every file this view has checked (X-Accel-Redirect
to an internal location; ``KINOPSIS_MEDIA_X_SENDFILE`` for X-Sendfile), so no app worker is held
for a transfer. With media in S3 (``studies.media_store``), clips and posters are presigned
bucket (or CDN) URLs the browser fetches itself, ranges included; this route only redirects.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import re
import secrets
from pathlib import Path

from django.conf import settings
from django.http import (
    FileResponse,
    Http404,
    HttpRequest,
    HttpResponse,
    HttpResponseRedirect,
    StreamingHttpResponse,
)
from django.utils._os import safe_join
from django.views.decorators.http import require_safe

from studies import media_store
from studies.media_names import CONTENT_TYPES, content_type, is_public_name
from synthesis.codecs import CODECS  # settings only (numpy): no encoder is loaded

__all__ = [
    "serve_media",
    "is_public_name",
    "random_public_name",
    "keyed_public_name",
    "clip_upload_to",
    "video_sources",
    "clip_sources",
    "content_type",
    "poster_upload_to",
    "private_file_response",
    "REPORT_CSP",
]

_CONTENT_TYPES = CONTENT_TYPES
_VIDEO_SUFFIXES = {".webm", ".mp4"}
_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")
# A report opened in the browser runs no script, loads nothing, submits nothing, and cannot
# reach the admin's origin (``sandbox`` without ``allow-same-origin`` gives it an opaque one).
REPORT_CSP = "sandbox; default-src 'none'; img-src data:; style-src 'unsafe-inline'; frame-ancestors 'none'"


def random_public_name(kind: str, suffix: str) -> str:
    """A fresh public name, e.g. ``random_public_name("clips", ".webm")``."""
    return _public_name(kind, secrets.token_hex(16), suffix)


def keyed_public_name(kind: str, key: str, suffix: str) -> str:
    """A public name derived from ``key`` under the server's secret.

    Generated stimuli are cached by a hash of their (public) inputs; naming the file by that
    hash would let anyone who has the BVH compute the URL and the emotion behind it. Keying
    with ``SECRET_KEY`` keeps the cache (same inputs, same name) without the leak.
    """
    digest = hmac.new(settings.SECRET_KEY.encode(), f"{kind}:{key}".encode(), hashlib.sha256)
    return _public_name(kind, digest.hexdigest()[:32], suffix)


def _public_name(kind: str, stem: str, suffix: str) -> str:
    name = f"{kind}/{stem}{suffix.lower()}"
    if not is_public_name(name):
        raise ValueError(f"not a public media name: {name!r}")
    return name


def video_sources(name: str, url: str, *, renditions: list[str] | None = None) -> list[dict[str, str]]:
    """The renditions of a clip's video as ``<source>`` entries, H.264 MP4 first.

    A generated clip's WebM has its MP4 beside it under the same name (``synthesis.stimulus``
    writes both); an uploaded clip has its one file. Types name the codec where it is known
    (the pipeline's H.264 is Main@3.1), so a browser skips what it cannot play. ``renditions``
    (``Clip.renditions``, recorded by the render) says whether the MP4 exists; unknown (None),
    the disk is looked at on the filesystem, and on S3 only the video itself is offered (a HEAD
    per request would cost more than the MP4 saves).
    """
    path = Path(name)
    if path.suffix == ".webm" and is_public_name(name):
        mp4_name = path.with_suffix(".mp4").as_posix()
        if renditions is not None:
            has_mp4 = "mp4" in renditions
        else:
            has_mp4 = not media_store.s3_enabled() and media_store.exists(mp4_name)
        if has_mp4:
            if media_store.s3_enabled():  # each object's URL is signed for its own name
                mp4_url = media_store.public_url(mp4_name)
            else:
                mp4_url = url[: -len(".webm")] + ".mp4"
            return [{"url": mp4_url, "type": CODECS["h264"].mime_type}, {"url": url, "type": "video/webm"}]
    return [{"url": url, "type": _CONTENT_TYPES.get(path.suffix, "video/webm")}]


def clip_sources(clip, *, url: str | None = None) -> list[dict[str, str]]:
    """:func:`video_sources` of a ``Clip`` (none for a clip without a video).

    ``url``: the video's URL if the caller has it already (on S3 each ``.url`` signs anew).
    """
    if not clip.video:
        return []
    return video_sources(clip.video.name, url or clip.video.url, renditions=clip.renditions)


def clip_upload_to(instance, filename: str) -> str:
    """``upload_to`` of ``Clip.video``: a random name; only the (checked) extension is kept."""
    suffix = Path(filename).suffix.lower()
    return random_public_name("clips", suffix if suffix in _VIDEO_SUFFIXES else ".webm")


def poster_upload_to(instance, filename: str) -> str:
    """``upload_to`` of ``Clip.poster``: posters are re-encoded to PNG before they are saved."""
    return random_public_name("posters", ".png")


class _RangeFile:
    """A file object limited to ``length`` bytes from ``start`` (for FileResponse)."""

    def __init__(self, path: Path, start: int, length: int) -> None:
        self._fh = open(path, "rb")  # noqa: SIM115  (closed by FileResponse)
        self._fh.seek(start)
        self._left = length

    def read(self, size: int = -1) -> bytes:
        if self._left <= 0:
            return b""
        size = self._left if size < 0 else min(size, self._left)
        data = self._fh.read(size)
        self._left -= len(data)
        return data

    def close(self) -> None:
        self._fh.close()


async def _async_chunks(fh, block: int = 1 << 16):
    """Read a file in blocks off the event loop (ASGI): a slow client holds a coroutine only."""
    try:
        while chunk := await asyncio.to_thread(fh.read, block):
            yield chunk
    finally:
        fh.close()


def _streamed(request: HttpRequest, fh, *, status: int, content_type: str) -> HttpResponse:
    # Under ASGI Django consumes a synchronous iterator whole before sending (into memory);
    # an async one is sent block by block. Under WSGI, FileResponse streams as it should.
    if hasattr(request, "scope"):
        return StreamingHttpResponse(_async_chunks(fh), status=status, content_type=content_type)
    return FileResponse(fh, status=status, content_type=content_type)


def _media_file(name: str) -> Path:
    try:
        full = Path(safe_join(settings.MEDIA_ROOT, name))
    except Exception:
        raise Http404("not found") from None
    if not full.is_file() or any(part.startswith(".") for part in Path(name).parts):
        raise Http404("not found")
    return full


def _offloaded(full: Path, name: str, content_type: str) -> HttpResponse | None:
    """The web server sends the file (X-Accel-Redirect or X-Sendfile), if a setting says so."""
    prefix = settings.KINOPSIS_MEDIA_ACCEL_REDIRECT
    if prefix:
        response = HttpResponse(content_type=content_type)
        # nginx un-escapes the URI of an internal redirect; the names are plain ASCII.
        response["X-Accel-Redirect"] = prefix.rstrip("/") + "/" + Path(name).as_posix()
    elif settings.KINOPSIS_MEDIA_X_SENDFILE:
        response = HttpResponse(content_type=content_type)
        response["X-Sendfile"] = str(full)
    else:
        return None
    response["X-Content-Type-Options"] = "nosniff"
    return response


def _file_response(request: HttpRequest, full: Path, content_type: str, name: str = "") -> HttpResponse:
    if name and (offloaded := _offloaded(full, name, content_type)) is not None:
        return offloaded
    size = full.stat().st_size
    match = _RANGE.match(request.headers.get("Range", "").strip())
    if match and (match.group(1) or match.group(2)):
        first, last = match.groups()
        if first:
            start, end = int(first), int(last) if last else size - 1
        else:
            start, end = max(size - int(last), 0), size - 1
        end = min(end, size - 1)
        if start > end or start >= size:
            response = HttpResponse(status=416)
            response["Content-Range"] = f"bytes */{size}"
            return response
        response = _streamed(
            request, _RangeFile(full, start, end - start + 1), status=206, content_type=content_type
        )
        response["Content-Range"] = f"bytes {start}-{end}/{size}"
        response["Content-Length"] = str(end - start + 1)
    else:
        response = _streamed(request, open(full, "rb"), status=200, content_type=content_type)  # noqa: SIM115
        response["Content-Length"] = str(size)
    response["Accept-Ranges"] = "bytes"
    response["X-Content-Type-Options"] = "nosniff"
    return response


@require_safe
def serve_media(request: HttpRequest, path: str) -> HttpResponse:
    """The public media route: clips and posters only, everything else 404."""
    if not is_public_name(path):
        raise Http404("not found")
    if media_store.s3_enabled():  # the browser gets it from the bucket (or CDN), ranges and all
        return HttpResponseRedirect(media_store.public_url(path))
    full = _media_file(path)
    response = _file_response(request, full, _CONTENT_TYPES[full.suffix], path)
    # The names are unguessable, not secret: participants' browsers and caches may keep them.
    response["Cache-Control"] = "public, max-age=86400"
    return response


def private_file_response(
    request: HttpRequest, name: str, *, download_name: str = "", inline: bool = False
) -> HttpResponse:
    """Serve a private media file to a caller the admin view has already authorised.

    Everything is an attachment, except ``inline=True`` for an HTML report (shown under
    :data:`REPORT_CSP`) or a video (a candidate preview). Never cached by shared caches.
    """
    suffix = Path(name).suffix.lower()
    shown_inline = inline and (suffix == ".html" or suffix in _VIDEO_SUFFIXES)
    filename = (download_name or Path(name).name).replace('"', "")
    if media_store.s3_enabled():
        response = _private_s3_response(request, name, filename=filename, inline=shown_inline)
    else:
        full = _media_file(name)
        # A report's HTML or SVG leaves with its sandboxing CSP from here, never offloaded.
        offload = "" if suffix in (".html", ".svg") else name
        response = _file_response(request, full, content_type(name), offload)
    response["Content-Disposition"] = f'{"inline" if shown_inline else "attachment"}; filename="{filename}"'
    if suffix in (".html", ".svg"):
        response["Content-Security-Policy"] = REPORT_CSP

    response["Cache-Control"] = "private, no-store"
    return response


def _private_s3_response(request: HttpRequest, name: str, *, filename: str, inline: bool) -> HttpResponse:
    """A private file in S3: a short-lived presigned URL, or the file itself for HTML and SVG.

    A report (HTML, SVG) is streamed from here so that it leaves under :data:`REPORT_CSP`,
    which a bucket cannot add; anything else (videos, archives, CSV) is a redirect to a URL
    signed for this one request's disposition, valid ``KINOPSIS_MEDIA_PRIVATE_URL_EXPIRY_S``.
    """
    if any(part.startswith(".") or part == ".." for part in Path(name).parts) or not media_store.exists(name):
        raise Http404("not found")
    if Path(name).suffix.lower() in (".html", ".svg"):
        fh = media_store.open_file(name)
        response = _streamed(request, fh, status=200, content_type=content_type(name))
        response["X-Content-Type-Options"] = "nosniff"
        return response
    return HttpResponseRedirect(media_store.private_url(name, download_name=filename, inline=inline))
