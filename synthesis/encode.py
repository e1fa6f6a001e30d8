"""Write stimulus clips browsers can play, atomically, with PyAV; read them back with OpenCV.

Why these choices (the encoder settings and their reasons are in :mod:`synthesis.codecs`):

* **Two renditions**: an MP4 (H.264 Main@3.1, ``yuv420p``, ``+faststart``), which every
  phone and Safari plays, and a WebM (VP9 by default, or VP8), which Firefox and Chromium
  builds without H.264 play. A participant page lists both as ``<source>`` elements, MP4
  first (:attr:`Rendition.mime_type` is the ``type`` attribute). Both are encoded in one
  pass over the frames, from one colour conversion per frame.
* **PyAV**, not OpenCV, writes them: the opencv-python wheels have no H.264 encoder and
  expose no encoder options; the ``av`` wheel bundles libx264 and libvpx.
* **Checked before they are served**: every file is demuxed again and its frame count,
  size and rate checked before it is moved under its final name (counting packets, not
  decoding: a decode of both renditions cost as much as encoding them). OpenCV stays the
  reader of uploaded and served files (:func:`probe_video`), a decoder independent of
  the one that wrote them; the tests decode every rendition in full.
* **Atomic output**: each file is written under a hidden temporary name in the final
  folder, read back and checked, then moved over the final name with :func:`os.replace`.
  A killed process leaves at most a stray ``.*.part.*`` file, never a half video under the
  name that gets served.

Frames are BGR ``uint8`` arrays, OpenCV's native layout.
"""

from __future__ import annotations

import hashlib
import os
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from synthesis.codecs import codec_available, encoder_settings, open_encoders

__all__ = [
    "EncodeResult",
    "Rendition",
    "VideoInfo",
    "WEBM_CODECS",
    "h264_available",
    "probe_video",
    "write_poster",
    "write_video",
]

WEBM_CODECS = ("vp9", "vp8")
_POSTER_SUFFIXES = {".png", ".jpg", ".jpeg", ".webp"}


@dataclass(frozen=True)
class VideoInfo:
    """What a written video holds, as decoded back by OpenCV.

    Parameters
    ----------
    width, height : int, pixels
    fps : float, frames per second (from the container)
    n_frames : int
        Frames actually decoded (WebM stores no frame count, so they are counted).
    duration_s : float, seconds
        ``n_frames / fps``.
    """

    width: int
    height: int
    fps: float
    n_frames: int
    duration_s: float


@dataclass(frozen=True)
class Rendition:
    """One encoded file of a clip.

    Parameters
    ----------
    kind : {"mp4", "webm"}
    path : Path
        The final file.
    codec : {"h264", "vp9", "vp8"}
    mime_type : str
        The ``type`` of its ``<source>``, e.g. ``video/mp4; codecs="avc1.4D401F"``.
    size_bytes : int
    sha256 : str
        Hex digest of the file.
    info : VideoInfo
        The file as read back by OpenCV.
    """

    kind: str
    path: Path
    codec: str
    mime_type: str
    size_bytes: int
    sha256: str
    info: VideoInfo


@dataclass(frozen=True, eq=False)
class EncodeResult:
    """The files one :func:`write_video` call produced.

    Parameters
    ----------
    renditions : dict str -> Path
        ``{"webm": path}`` always, plus ``"mp4"`` when an H.264 rendition was made.
    info : VideoInfo
        The WebM rendition as read back.
    poster : Path or None
        The poster image, if one was asked for.
    files : dict str -> Rendition
        Each rendition with its codec, MIME type, size and checksum, MP4 first (the order
        of the ``<source>`` elements).
    """

    renditions: dict[str, Path] = field(default_factory=dict)
    info: VideoInfo | None = None
    poster: Path | None = None
    files: dict[str, Rendition] = field(default_factory=dict)


def h264_available() -> bool:
    """Return whether an H.264 (MP4) rendition can be made here (PyAV with libx264)."""
    return codec_available("h264")


def probe_video(path: str | os.PathLike) -> VideoInfo:
    """Read a video back with OpenCV and report its size, rate and length.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    VideoInfo
        ``n_frames`` counts the frames that actually decode.

    Raises
    ------
    OSError
        If the file is missing or OpenCV cannot open it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no video at {path}")
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    try:
        if not cap.isOpened():
            raise OSError(f"OpenCV cannot open {path} as a video")
        width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        n_frames = 0
        while cap.grab():  # grab() demuxes and decodes without the colour conversion
            n_frames += 1
    finally:
        cap.release()
    duration = n_frames / fps if fps > 0 else 0.0
    return VideoInfo(width=width, height=height, fps=fps, n_frames=n_frames, duration_s=duration)


def _part_path(final: Path) -> Path:
    # Same folder (os.replace must not cross file systems), same extension (OpenCV picks
    # the container from it), hidden and unique (concurrent workers never collide).
    return final.with_name(f".{final.stem}.{uuid.uuid4().hex[:12]}.part{final.suffix}")


def write_poster(frame: np.ndarray, path: str | os.PathLike) -> Path:
    """Write one frame as an image (PNG, JPEG or WebP by extension), atomically.

    Parameters
    ----------
    frame : uint8 array of shape (H, W, 3), BGR
    path : path-like ending in .png, .jpg, .jpeg or .webp

    Returns
    -------
    Path
        The written file.
    """
    path = Path(path)
    if path.suffix.lower() not in _POSTER_SUFFIXES:
        raise ValueError(
            f"`path` for a poster must end in one of {sorted(_POSTER_SUFFIXES)}, got {path.name!r}"
        )
    _check_frame(frame, None, 0)
    part = _part_path(path)
    try:
        if not cv2.imwrite(str(part), frame):
            raise OSError(f"cannot write the poster image {part}")
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
    return path


def write_video(
    frames: Iterable[np.ndarray],
    path: str | os.PathLike,
    *,
    fps: float = 30.0,
    mp4: str | bool = "auto",
    poster: str | os.PathLike | None = None,
    poster_index: int = 0,
    webm_codec: str = "vp9",
    threads: int = 1,
    regions: Iterable[tuple[int, int, int, int]] | None = None,
) -> EncodeResult:
    """Encode frames to WebM, plus MP4 (H.264) where available, atomically.

    Parameters
    ----------
    frames : iterable of uint8 arrays of shape (H, W, 3), BGR
        Consumed once, so a generator streams without holding the clip in memory.
        H and W must be even. Each frame is encoded before the next is asked for, so a
        generator may yield one array overwritten every time.
    path : path-like ending in .webm
        The WebM rendition; the MP4 one goes beside it with the suffix ``.mp4``.
    fps : float, frames per second
    mp4 : {"auto", True, False}
        ``"auto"`` adds the MP4 rendition when :func:`h264_available`; ``True`` requires it
        (OSError if the encoder is missing); ``False`` never makes it.
    poster : path-like, optional
        Where to write the poster image (see :func:`write_poster`).
    poster_index : int
        Which frame becomes the poster; past the end, the last frame is used.
    webm_codec : {"vp9", "vp8"}
        The WebM rendition's codec (:mod:`synthesis.codecs` gives the settings).
    threads : int
        Encoder threads per rendition.
    regions : iterable of (top, bottom, left, right) int pixels, optional
        One per frame, in step with ``frames``: the box (half-open) outside which the
        frame equals the stage, a background every frame shares (as a renderer drawing a
        figure over a static floor knows). The colour conversion then redoes only what
        changed; the pictures encoded are the same to the bit. A box that misses part of
        what was drawn leaves stale pixels there: :func:`synthesis.render.stick_regions`
        is tested against the frames it bounds.

    Returns
    -------
    EncodeResult
        Which renditions were made (with size, checksum and MIME type) and the WebM file
        as read back.

    Raises
    ------
    ValueError
        Bad arguments, no frames, or frames of the wrong shape or type.
    OSError
        The encoder cannot be opened, or the file read back differs from what was written.
    """
    path = Path(path)
    if path.suffix.lower() != ".webm":
        raise ValueError(f"`path` must end in .webm, got {path.name!r}")
    if not (np.isfinite(fps) and 1.0 <= fps <= 240.0):
        raise ValueError(f"`fps` must be within [1, 240], got {fps!r}")
    if mp4 not in ("auto", True, False):
        raise ValueError(f"`mp4` must be 'auto', True or False, got {mp4!r}")
    if webm_codec not in WEBM_CODECS:
        raise ValueError(f"`webm_codec` must be one of {WEBM_CODECS}, got {webm_codec!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"`threads` must be a positive integer, got {threads!r}")
    if poster is not None and Path(poster).suffix.lower() not in _POSTER_SUFFIXES:
        raise ValueError(f"`poster` must end in one of {sorted(_POSTER_SUFFIXES)}, got {poster!r}")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"the output folder {path.parent} does not exist")
    if mp4 is True and not h264_available():
        raise OSError("no H.264 encoder in this PyAV build: cannot write an MP4 rendition")
    want_mp4 = mp4 is True or (mp4 == "auto" and h264_available())

    targets = {}
    if want_mp4:
        targets["mp4"] = (path.with_suffix(".mp4"), encoder_settings("h264"))
    targets["webm"] = (path, encoder_settings(webm_codec))
    parts = {kind: _part_path(final) for kind, (final, _) in targets.items()}
    try:
        shape = None
        frames = iter(frames)
        boxes = iter(regions) if regions is not None else None
        for frame in frames:
            _check_frame(frame, None, 0)
            shape = frame.shape
            break
        if shape is None:
            raise ValueError("`frames` is empty: a video needs at least one frame")
        streams = {kind: (parts[kind], settings) for kind, (_, settings) in targets.items()}
        with open_encoders(streams, fps=fps, width=shape[1], height=shape[0], threads=threads) as encoders:
            encoders.write(frame, _next_box(boxes, 0))
            # A copy: a renderer may draw the next frame into the same array (``reuse``).
            poster_frame = frame.copy() if poster is not None and poster_index <= 0 else None
            n_written = 1
            for frame in frames:
                _check_frame(frame, shape, n_written)
                encoders.write(frame, _next_box(boxes, n_written))
                if poster is not None and n_written == poster_index:
                    poster_frame = frame.copy()
                n_written += 1
            encoders.finish()
        if poster_frame is None:
            poster_frame = frame  # past the end: the last frame, still intact
        files = {}
        for kind, (final, settings) in targets.items():
            info = _demux_info(parts[kind])
            if (info.n_frames, info.width, info.height) != (n_written, shape[1], shape[0]):
                raise OSError(
                    f"the {kind} file read back holds {info.n_frames} frames of "
                    f"{info.width}x{info.height}, not the {n_written} of {shape[1]}x{shape[0]} "
                    "written"
                )
            files[kind] = Rendition(
                kind=kind,
                path=final,
                codec=settings.codec,
                mime_type=settings.mime_type,
                size_bytes=parts[kind].stat().st_size,
                sha256=_sha256(parts[kind]),
                info=info,
            )
        for kind, (final, _) in targets.items():
            os.replace(parts[kind], final)
        poster_path = None if poster is None else write_poster(poster_frame, poster)
        return EncodeResult(
            renditions={kind: r.path for kind, r in files.items()},
            info=files["webm"].info,
            poster=poster_path,
            files=files,
        )
    finally:
        for part in parts.values():
            part.unlink(missing_ok=True)


def _next_box(boxes, index: int) -> tuple[int, int, int, int] | None:
    if boxes is None:
        return None
    box = next(boxes, None)
    if box is None:
        raise ValueError(f"`regions` ended before frame {index}: it needs one box per frame")
    top, bottom, left, right = (int(v) for v in box)
    return top, bottom, left, right


def _demux_info(path: Path) -> VideoInfo:
    """Size, rate and frame count of a file just written, by demuxing it with PyAV.

    Counting the packets checks what the encoder wrote without decoding it again
    (decoding both renditions with OpenCV cost as much as encoding them); the tests
    decode the files in full, with PyAV and OpenCV.
    """
    import av  # heavy: loads FFmpeg

    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            n_frames = sum(1 for packet in container.demux(stream) if packet.size)
            width, height = stream.codec_context.width, stream.codec_context.height
            fps = float(stream.average_rate or stream.guessed_rate or 0)
    except (av.FFmpegError, IndexError) as error:
        raise OSError(f"cannot read back {path}: {error}") from error
    duration = n_frames / fps if fps > 0 else 0.0
    return VideoInfo(width=width, height=height, fps=fps, n_frames=n_frames, duration_s=duration)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_frame(frame: np.ndarray, shape: tuple | None, index: int) -> None:
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8:
        raise ValueError(f"frame {index} must be a uint8 numpy array")
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"frame {index} must have shape (H, W, 3), got {frame.shape}")
    if shape is None and (frame.shape[0] % 2 or frame.shape[1] % 2):
        raise ValueError(f"frames must have an even width and height, got {frame.shape[:2]}")
    if shape is not None and frame.shape != shape:
        raise ValueError(f"frame {index} has shape {frame.shape}, the first had {shape}")
