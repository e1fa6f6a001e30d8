"""Write stimulus clips browsers can play, with OpenCV, atomically; read them back.

Why these choices:

* **WebM / VP8** (``'VP80'``) is the rendition every clip gets. The opencv-python wheels
  ship FFmpeg with libvpx but without an H.264 encoder (``'avc1'`` fails to open and
  ``'mp4v'`` writes MPEG-4 Part 2, which browsers do not play). VP8 rather than VP9:
  on this kind of content (flat background, thin lines) OpenCV's FFmpeg settings give both
  the same file size and quality (764 kB for 10 s at 640x480, PSNR 40.6 vs 40.7 dB), and
  VP8 encodes 2.5 to 5 times faster (``bench/bench_render.py``: 131 vs 25 frames per CPU
  second). Chromium plays the VP8 files to their ``ended`` event.
* **MP4 / H.264** is added only where the running OpenCV can open an ``'avc1'`` writer
  (probed once per process by :func:`h264_available`), so a build with H.264 gets the
  second ``<source>`` for free and the pip wheel is never asked for what it cannot do.
* **Atomic output**: each file is written under a hidden temporary name in the final
  folder, read back and checked, then moved over the final name with :func:`os.replace`.
  A killed process leaves at most a stray ``.*.part.*`` file, never a half video under the
  name that gets served.

Frames are BGR ``uint8`` arrays, OpenCV's native layout.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import tempfile
import uuid
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

__all__ = [
    "EncodeResult",
    "VideoInfo",
    "h264_available",
    "probe_video",
    "write_poster",
    "write_video",
]

_WEBM_FOURCC = "VP80"
_MP4_FOURCC = "avc1"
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
    """

    renditions: dict[str, Path] = field(default_factory=dict)
    info: VideoInfo | None = None
    poster: Path | None = None


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    # FFmpeg prints "tag 'VP80' is not supported with codec id 139 ..." straight to file
    # descriptor 2 on every WebM open (it then writes the right codec tag anyway), and the
    # H.264 probe makes it list every encoder it tries. Neither goes through OpenCV's
    # logger, so the descriptor itself is pointed at /dev/null, only for the open call.
    # Failures are still reported: the callers raise their own error when isOpened() fails.
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _open_writer(path: Path, fourcc: str, fps: float, size: tuple[int, int]) -> cv2.VideoWriter:
    with _quiet_stderr():
        return cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*fourcc),
                               float(fps), size)


@functools.cache
def h264_available() -> bool:
    """Return whether this OpenCV build can encode H.264 into MP4 (probed once).

    Opens an ``'avc1'`` writer on a temporary ``.mp4``, writes two frames and reads the
    file back: a build that merely opens the writer but cannot encode is reported as
    unavailable too.
    """
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "probe.mp4"
        writer = _open_writer(path, _MP4_FOURCC, 30.0, (64, 48))
        try:
            if not writer.isOpened():
                return False
            for _ in range(2):
                writer.write(np.zeros((48, 64, 3), dtype=np.uint8))
        finally:
            writer.release()
        try:
            return probe_video(path).n_frames == 2
        except OSError:
            return False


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
        raise ValueError(f"`path` for a poster must end in one of {sorted(_POSTER_SUFFIXES)}, "
                         f"got {path.name!r}")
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
) -> EncodeResult:
    """Encode frames to WebM (VP8), plus MP4 (H.264) where available, atomically.

    Parameters
    ----------
    frames : iterable of uint8 arrays of shape (H, W, 3), BGR
        Consumed once, so a generator streams without holding the clip in memory.
        H and W must be even.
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

    Returns
    -------
    EncodeResult
        Which renditions were made and the WebM file as read back.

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
    if poster is not None and Path(poster).suffix.lower() not in _POSTER_SUFFIXES:
        raise ValueError(f"`poster` must end in one of {sorted(_POSTER_SUFFIXES)}, got {poster!r}")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"the output folder {path.parent} does not exist")
    if mp4 is True and not h264_available():
        raise OSError("no H.264 encoder in this OpenCV build: cannot write an MP4 rendition")
    want_mp4 = mp4 is True or (mp4 == "auto" and h264_available())

    targets = {"webm": (path, _WEBM_FOURCC)}
    if want_mp4:
        targets["mp4"] = (path.with_suffix(".mp4"), _MP4_FOURCC)
    parts = {kind: _part_path(final) for kind, (final, _) in targets.items()}
    writers: dict[str, cv2.VideoWriter] = {}
    try:
        n_written, poster_frame, shape = 0, None, None
        for frame in frames:
            _check_frame(frame, shape, n_written)
            if shape is None:
                shape = frame.shape
                size = (shape[1], shape[0])
                for kind, (_, fourcc) in targets.items():
                    writers[kind] = _open_writer(parts[kind], fourcc, fps, size)
                    if not writers[kind].isOpened():
                        raise OSError(f"OpenCV cannot open a {fourcc} writer for {parts[kind]}")
            for writer in writers.values():
                writer.write(frame)
            if n_written <= poster_index:
                poster_frame = frame
            n_written += 1
        if n_written == 0:
            raise ValueError("`frames` is empty: a video needs at least one frame")
        for writer in writers.values():
            writer.release()
        infos = {kind: probe_video(part) for kind, part in parts.items()}
        for kind, info in infos.items():
            if (info.n_frames, info.width, info.height) != (n_written, shape[1], shape[0]):
                raise OSError(
                    f"the {kind} file read back holds {info.n_frames} frames of "
                    f"{info.width}x{info.height}, not the {n_written} of {shape[1]}x{shape[0]} "
                    "written"
                )
        renditions = {}
        for kind, (final, _) in targets.items():
            os.replace(parts[kind], final)
            renditions[kind] = final
        poster_path = None if poster is None else write_poster(poster_frame, poster)
        return EncodeResult(renditions=renditions, info=infos["webm"], poster=poster_path)
    finally:
        for writer in writers.values():
            writer.release()
        for part in parts.values():
            part.unlink(missing_ok=True)


def _check_frame(frame: np.ndarray, shape: tuple | None, index: int) -> None:
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8:
        raise ValueError(f"frame {index} must be a uint8 numpy array")
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"frame {index} must have shape (H, W, 3), got {frame.shape}")
    if shape is None and (frame.shape[0] % 2 or frame.shape[1] % 2):
        raise ValueError(f"frames must have an even width and height, got {frame.shape[:2]}")
    if shape is not None and frame.shape != shape:
        raise ValueError(f"frame {index} has shape {frame.shape}, the first had {shape}")
