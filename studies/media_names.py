"""Media names: which are public (a clip's video or poster) and the type each is served with.

Shared by ``studies.media`` (serving) and ``studies.media_store`` (storing), which import it and
not each other.
"""

from __future__ import annotations

import re
from pathlib import PurePosixPath

__all__ = ["is_public_name", "content_type", "CONTENT_TYPES"]

# The only public media: a kind, a 32-hex-digit name, an extension of a type served inline.
PUBLIC_NAME = re.compile(r"^(clips|posters)/[0-9a-f]{32}\.(webm|mp4|png|jpg)$")
CONTENT_TYPES = {
    ".webm": "video/webm",
    ".mp4": "video/mp4",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".html": "text/html; charset=utf-8",
    ".csv": "text/csv; charset=utf-8",
    ".json": "application/json",
    ".svg": "image/svg+xml",
    ".bvh": "text/plain; charset=utf-8",
}


def is_public_name(name: str) -> bool:
    """Whether a storage name is one of the public kinds (a clip's video or poster)."""
    return bool(PUBLIC_NAME.match(name))


def content_type(name: str) -> str:
    """The Content-Type a media file of this name is served with."""
    return CONTENT_TYPES.get(PurePosixPath(name).suffix.lower(), "application/octet-stream")
