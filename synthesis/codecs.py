"""Encoder settings for stimulus clips, and a PyAV writer that feeds several encoders.

Why PyAV: the opencv-python wheels ship FFmpeg without an H.264 encoder, and OpenCV's
writer exposes no encoder options (OpenCV's VP8 is its FFmpeg default, about 1.1 MB for
10 s of stick figure). The ``av`` wheel bundles libx264, libvpx (VP8 and VP9), so every
rendition is made here with options chosen for this content: a flat background, a few
thin lines and dots that move, 640x480 or so at 30 fps (``bench/bench_codecs.py`` prints
speed, size and PSNR of each against OpenCV's VP8 on identical frames).

* **MP4 / H.264**, ``yuv420p``, Main profile, level 3.1, ``+faststart`` (the index in
  front, so a browser starts playing before the download ends). Main@3.1 is the
  profile every phone decodes in hardware (iPhone 4 and later, Android devices, which
  the Android CDD requires to decode Baseline and which all decode Main); it is what
  Apple's HLS guidelines list for the widest reach. High would save a few per cent and
  is not needed at this size; level 3.1 covers up to 1280x720 at 30 fps, so a larger
  study size still fits. x264 ``preset=veryfast``, ``crf=21``, with ``bframes=0``,
  ``subme=1``, ``me=dia`` and ``rc-lookahead=5``: on these clips (a static stage, a few
  thin lines moving a few pixels a frame) B-frames, sub-pixel refinement beyond one pass
  and the hexagon search buy about nothing, while MB-tree, which the lookahead feeds,
  is what keeps the static stage cheap (about half the size of ``superfast``, which turns
  it off). Against the previous ``veryfast``/``tune=animation``/``crf=23``: 1.6x the
  encoding speed, the same PSNR (39.8 dB), a file about 18 % larger. The loop filter
  stays on: turning it off (``no-deblock``) looked 0.1-0.5 ms faster a frame under load
  and was not, within 0.1 ms of 1.8-2.6, in alternated runs on a quiet core (order
  reversed, best of 10). One thread per encoder, since a render worker is one process
  per core.
* **WebM**, VP9 by default (``deadline=realtime``, speed 9, constant quality ``crf=32``,
  ``lag-in-frames=0``): on these clips about 40 % smaller than VP8 at the same PSNR.
  Speed 9 is set with FFmpeg's ``speed`` alias of ``cpu-used``, whose own range stops at 8
  in this build; it is 15-20 % faster than 8 for a file about 12 % larger. No lag: the
  realtime mode makes no alternate reference frames, so buffered frames only cost time.
  VP8 (``cpu-used=16``, its fastest realtime speed, ``crf=10``, a 1 Mbit/s cap, no lag)
  stays available for old WebM players. Its ``static-thresh=1000`` (encode breakout: a
  macroblock whose best prediction so far leaves a luma sum of squared errors under 1000,
  and a chroma one under 500, is coded as a skip without searching further) halves its
  time on a static stage at the same size (PSNR 40.3 dB against 40.0: the bits the stage
  no longer takes under the 1 Mbit/s cap go to the figure). What a skip can leave is
  bounded: the error is against the decoded reference, so it never accumulates past an
  RMS of 2 levels per pixel in a macroblock (a bone moved by a tenth of a pixel already
  leaves 10^4). VP9's ``static-thresh`` (its realtime encode breakout) changed nothing
  measurable, so it is not set.
* Colour: frames are drawn in BGR and converted once per frame to I420 with OpenCV
  (BT.601, limited range; faster than swscale and shared by every encoder), into a pool
  of encoder frames reused for the whole clip; the streams are tagged BT.601 / limited
  range (smpte170m), so players do not guess. Given each frame's box outside which it is
  the bare stage (:func:`synthesis.render.stick_regions`), only the box joined with the
  one the pooled frame held is converted (the same bits; the stick figure's boxes cover
  about a fifth of the frame).
* Speed (``bench/bench_codecs.py``, one core; the shared 2-core machine under load 8 to 9,
  so every figure is against its same-run baseline): drawing and encoding both renditions
  with WebM VP8 took 3.70 ms a frame against 5.09 with commit c4d0c56's settings and
  whole-frame colour conversion (alternated runs, best of 6: 1.38x); MP4 + VP9 gained only
  the colour conversion's 0.05-0.1 ms (VP9 and x264 unchanged). On the empty stage (no figure at all)
  x264 still costs about 1.1 ms a frame and libvpx's VP9 about 1.0 (the lookahead, the
  skip decisions, the reference frames' filtering and borders): with the figure's own
  cost (H.264 about 0.7-1.0 ms more, VP9 about 1.0-1.5) and drawing (0.4), MP4 + VP9
  needs about 4 ms even on an idle core, over the 3.33 ms of 300 frames/s. With VP8 as
  the WebM (about 1.6x the VP9 file at the same PSNR) the pair took 3.70 ms under that
  load (270 frames/CPU-s); it was not measured on an idle core.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["BATCH", "CODECS", "EncoderSettings", "codec_available", "encoder_settings", "open_encoders"]


@dataclass(frozen=True)
class EncoderSettings:
    """One rendition's encoder.

    Parameters
    ----------
    codec : str
        Our name: ``"h264"``, ``"vp8"`` or ``"vp9"``.
    library : str
        FFmpeg encoder (``libx264``, ``libvpx``, ``libvpx-vp9``).
    container : {"mp4", "webm"}
    options : dict of str to str
        Encoder private options.
    container_options : dict of str to str
        Muxer options (``movflags=+faststart`` for MP4).
    mime_type : str
        For ``<source type=...>``; the H.264 one names Main@3.1 (``avc1.4D401F``).
    """

    codec: str
    library: str
    container: str
    options: dict[str, str] = field(default_factory=dict)
    container_options: dict[str, str] = field(default_factory=dict)
    mime_type: str = ""


CODECS = {
    "h264": EncoderSettings(
        codec="h264",
        library="libx264",
        container="mp4",
        options={
            "preset": "veryfast",
            "crf": "21",
            "x264-params": "bframes=0:subme=1:me=dia:rc-lookahead=5",
            "profile": "main",
            "level": "3.1",
        },
        container_options={"movflags": "+faststart"},
        mime_type='video/mp4; codecs="avc1.4D401F"',
    ),
    "vp9": EncoderSettings(
        codec="vp9",
        library="libvpx-vp9",
        container="webm",
        options={
            "deadline": "realtime",
            "speed": "9",
            "crf": "32",
            "b": "0",
            "lag-in-frames": "0",
            "row-mt": "1",
        },
        mime_type='video/webm; codecs="vp9"',
    ),
    "vp8": EncoderSettings(
        codec="vp8",
        library="libvpx",
        container="webm",
        options={
            "deadline": "realtime",
            "cpu-used": "16",
            "crf": "10",
            "b": "1M",
            "lag-in-frames": "0",
            "static-thresh": "1000",
        },
        mime_type='video/webm; codecs="vp8"',
    ),
}


BATCH = 16  # frames per encoder turn (see _Encoders); 16 at 640x480 are 7.4 MB of I420


def encoder_settings(codec: str) -> EncoderSettings:
    """The settings of ``codec`` (one of :data:`CODECS`)."""
    if codec not in CODECS:
        raise ValueError(f"`codec` must be one of {sorted(CODECS)}, got {codec!r}")
    return CODECS[codec]


@functools.cache
def codec_available(codec: str) -> bool:
    """Whether the installed PyAV can encode ``codec`` (checked once per process)."""
    import av  # heavy: loads FFmpeg

    try:
        av.codec.Codec(encoder_settings(codec).library, "w")
    except (av.codec.codec.UnknownCodecError, ValueError):
        return False
    return True


class _Encoders:
    """Open PyAV containers, one per rendition, fed the same I420 frames."""

    def __init__(
        self,
        targets: dict[str, tuple[Path, EncoderSettings]],
        *,
        fps: float,
        width: int,
        height: int,
        threads: int,
        batch: int = BATCH,
    ) -> None:
        import av  # heavy: loads FFmpeg

        self._av = av
        self._outputs = []
        rate = _rate(fps)
        for kind, (path, settings) in targets.items():
            container = av.open(
                str(path), "w", format=settings.container, options=dict(settings.container_options)
            )
            try:
                stream = container.add_stream(settings.library, rate=rate, options=dict(settings.options))
                stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
                context = stream.codec_context
                context.thread_count = threads
                context.color_range = 1  # MPEG / limited range
                context.colorspace = context.color_primaries = context.color_trc = 6  # smpte170m
                context.open()
                # FFmpeg hands back the options no encoder took, and PyAV drops them
                # silently: a misspelt or out-of-build option would change nothing unseen.
                unknown = dict(context.options)
                if unknown:
                    raise ValueError(f"{settings.library} does not know the options {unknown}")
            except Exception:
                container.close()
                raise
            self._outputs.append((kind, container, stream))
        self.width, self.height = width, height
        # CPU seconds of this process in the colour conversion ("feed") and in each
        # rendition's encoder and muxer, summed over the frames (where a render's time
        # goes; a clock read costs 1-3 microseconds of a frame's milliseconds).
        self.cpu_seconds = dict.fromkeys(["feed", *targets], 0.0)
        # A pool of ``batch`` encoder frames refilled in place for the whole clip: a fresh
        # 0.46 MB array from cvtColor and a fresh AVFrame per frame cost 0.1-0.8 ms a frame in
        # allocation and first-touch page faults, against 0.2 ms for the conversion itself
        # (bench/bench_codecs.py, "frame feed"). The frames go to each encoder ``batch`` at a
        # time: handing every frame to one encoder and then the other made each evict the
        # other's reference frames from the cache, and the two together cost about a third
        # more than each alone (same bench, "batch"). Both encoders copy a frame into their
        # own buffers before ``encode`` returns (x264's and libvpx's input copies), so a
        # pool frame is refilled once every encoder has had it; the tests decode every
        # frame back against what was drawn.
        if isinstance(batch, bool) or not isinstance(batch, int) or not 1 <= batch <= 64:
            raise ValueError(f"`batch` must be an integer within [1, 64], got {batch!r}")
        self._i420 = np.empty((height * 3 // 2, width), dtype=np.uint8)
        self._scratch = np.empty(height * width * 3 // 2, dtype=np.uint8)  # a box's I420
        quarter = (height // 2) * (width // 2)
        chroma = self._i420[height:].reshape(-1)
        sources = [self._i420[:height]] + [
            chroma[k * quarter : (k + 1) * quarter].reshape(height // 2, -1) for k in (0, 1)
        ]
        self._pool = []
        for _ in range(batch):
            frame = av.VideoFrame(width, height, "yuv420p")
            frame.color_range = 1
            frame.colorspace = 6
            copies = [
                (_plane(frame, i, rows, cols), source)
                for i, (rows, cols), source in zip(
                    range(3), [(height, width)] + [(height // 2, width // 2)] * 2, sources, strict=True
                )
            ]
            self._pool.append((frame, copies))
        # The box (top, bottom, left, right) outside which each pool frame holds the stage,
        # None when it may differ anywhere (or holds nothing yet).
        self._boxes: list[tuple[int, int, int, int] | None] = [None] * batch
        self._pending = 0

    def write(self, bgr: np.ndarray, box: tuple[int, int, int, int] | None = None) -> None:
        """Convert one BGR frame (H, W, 3) for every rendition; encoded with its batch.

        ``box``, pixels (top, bottom, left, right), half-open: the frame equals the stage
        (one background common to every frame given a box) outside it. The pool frame it
        refills then gets only the union of this box and the one it held converted, the
        rest being the stage in both; OpenCV converts each pixel (each 2x2 block, for the
        chroma) alone, so the result is the full conversion's to the bit (tested). The
        stick figure covers about a fifth of a 640x480 frame.
        """
        import cv2

        start = time.process_time()
        slot = self._pending
        frame, copies = self._pool[slot]
        held, self._boxes[slot] = self._boxes[slot], box
        if box is None or held is None:
            cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_I420, dst=self._i420)
            for plane, source in copies:
                plane[...] = source
        else:
            self._convert_box(bgr, copies, _union_even(box, held, self.height, self.width))
        frame.pts = None  # each stream numbers its frames, as for a fresh frame
        self._pending += 1
        self.cpu_seconds["feed"] += time.process_time() - start
        if self._pending == len(self._pool):
            self._encode_pending()

    def _convert_box(self, bgr: np.ndarray, copies: list, box: tuple[int, int, int, int]) -> None:
        """Convert ``bgr[top:bottom, left:right]`` (even bounds) into the frame's planes."""
        import cv2

        top, bottom, left, right = box
        rows, cols = bottom - top, right - left
        if rows <= 0 or cols <= 0:
            return
        luma = rows * cols
        i420 = self._scratch[: luma * 3 // 2].reshape(rows * 3 // 2, cols)
        cv2.cvtColor(bgr[top:bottom, left:right], cv2.COLOR_BGR2YUV_I420, dst=i420)
        flat = self._scratch
        (y_plane, _), (u_plane, _), (v_plane, _) = copies
        y_plane[top:bottom, left:right] = i420[:rows]
        half = (slice(top // 2, bottom // 2), slice(left // 2, right // 2))
        u_plane[half] = flat[luma : luma * 5 // 4].reshape(rows // 2, cols // 2)
        v_plane[half] = flat[luma * 5 // 4 : luma * 3 // 2].reshape(rows // 2, cols // 2)

    def _encode_pending(self) -> None:
        now = time.process_time()
        for kind, container, stream in self._outputs:
            for frame, _ in self._pool[: self._pending]:
                for packet in stream.encode(frame):
                    container.mux(packet)
            done = time.process_time()
            self.cpu_seconds[kind] += done - now
            now = done
        self._pending = 0

    def finish(self) -> None:
        """Encode the last batch, flush the encoders and close the files."""
        self._encode_pending()
        for _, container, stream in self._outputs:
            for packet in stream.encode(None):
                container.mux(packet)
        self.close()

    def close(self) -> None:
        for _, container, _ in self._outputs:
            container.close()
        self._outputs = []


def _union_even(
    a: tuple[int, int, int, int], b: tuple[int, int, int, int], height: int, width: int
) -> tuple[int, int, int, int]:
    """The bounding box of boxes ``a`` and ``b``, widened to even bounds (4:2:0 chroma
    covers 2x2 pixels) and clipped to the frame."""
    top = max(0, min(a[0], b[0])) & ~1
    left = max(0, min(a[2], b[2])) & ~1
    bottom = min(height, max(a[1], b[1]) + 1) & ~1
    right = min(width, max(a[3], b[3]) + 1) & ~1
    return top, bottom, left, right


def _plane(frame, index: int, rows: int, cols: int) -> np.ndarray:
    """A writable view (rows, cols) of one plane of ``frame`` (its rows may be padded)."""
    plane = frame.planes[index]
    return np.frombuffer(plane, dtype=np.uint8).reshape(rows, plane.line_size)[:, :cols]


def _rate(fps: float):
    from fractions import Fraction

    return Fraction(fps).limit_denominator(1001)


@contextlib.contextmanager
def open_encoders(
    targets: dict[str, tuple[Path, EncoderSettings]],
    *,
    fps: float,
    width: int,
    height: int,
    threads: int = 1,
    batch: int = BATCH,
) -> Iterator[_Encoders]:
    """Open one encoder per ``{kind: (path, settings)}``; closed on exit, flushed by
    :meth:`_Encoders.finish`.

    Parameters
    ----------
    targets : dict of str to (Path, EncoderSettings)
    fps : float, frames per second
    width, height : int, pixels, even
    threads : int
        Encoder threads per rendition (1: a render worker is one process per core).
    batch : int
        Frames handed to one encoder before the next gets them (1: frame by frame), held
        as I420 (0.46 MB each at 640x480).
    """
    encoders = _Encoders(targets, fps=fps, width=width, height=height, threads=threads, batch=batch)
    try:
        yield encoders
    finally:
        encoders.close()
