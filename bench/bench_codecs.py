"""Codecs for stimulus clips: the tuned PyAV settings against the previous ones, on identical frames.

The frames are the demo actor's walk (looped to 10 s, 200 fps capture), drawn once as a stick
figure at 640x480 and 30 fps and kept in memory, so every encoder gets the same pictures.
Printed, all in the same run (the machine is shared: compare within a run, never across):

* per codec, the previous settings (:data:`BASELINE`, the baseline), those of commit c4d0c56
  where they differ (:data:`BEFORE`: VP8 without the encode breakout) and the current
  ones (:data:`synthesis.codecs.CODECS`): encode frames per CPU second (one encoder thread,
  the frames fed through :func:`synthesis.codecs.open_encoders`, BGR to I420 included),
  file size, and PSNR (dB, BGR, the mean and the worst frame) of the file decoded by PyAV
  against the drawn frames; OpenCV's ``VideoWriter`` VP8 (the encoder before PyAV) as a
  further reference;
* each encoder's floor: the same number of frames of the empty stage (the floor without a
  figure), what the library costs a frame whatever is drawn;
* the frame feed (BGR to I420 into an encoder frame) as it was (fresh arrays per frame), with
  buffers reused over whole frames, and as it is: only each frame's region
  (:func:`synthesis.render.stick_regions`, its cost included) joined with the one the pooled
  frame held;
* drawing and encoding both renditions, with the previous settings frame by frame (the
  baseline), the current ones frame by frame (``batch=1``), those of :data:`BEFORE` and the
  current ones in turns of :data:`synthesis.codecs.BATCH` frames per encoder (the default),
  over whole frames (as at c4d0c56) and over the figure's regions (as ``render_stick`` now);
  the production path, ``render_stick`` (resample, draw, encode MP4 and WebM, read both
  back, checksum) with WebM VP9 or VP8 and with one rendition alone, and where its
  milliseconds per frame go, against the target of 300 frames/s;
* with ``--sweep``, every option set tried for each codec (:data:`SWEEP`), against the
  previous settings in the same run.

Run: ``.venv/bin/python bench/bench_codecs.py [--seconds 10] [--repeat 3] [--pipeline-repeat N]
[--sweep]``. Exits 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_render import demo_figure  # noqa: E402

from synthesis.camera import Camera  # noqa: E402
from synthesis.codecs import BATCH, CODECS, EncoderSettings, open_encoders  # noqa: E402
from synthesis.render import (  # noqa: E402
    RenderStyle,
    render_stick,
    resample_to_video,
    stick_frames,
    stick_regions,
)
from synthesis.render.painter import Painter  # noqa: E402

# The settings before this tuning (commit 9abaf22), kept as the baseline.
BASELINE = {
    "h264": dataclasses.replace(
        CODECS["h264"],
        options={"preset": "veryfast", "tune": "animation", "crf": "23", "profile": "main", "level": "3.1"},
    ),
    "vp9": dataclasses.replace(
        CODECS["vp9"], options={"deadline": "realtime", "cpu-used": "8", "crf": "32", "b": "0", "row-mt": "1"}
    ),
    "vp8": dataclasses.replace(
        CODECS["vp8"], options={"deadline": "realtime", "cpu-used": "8", "crf": "10", "b": "1M"}
    ),
}

# The settings of commit c4d0c56 where the current ones differ: VP8 without the encode
# breakout (``static-thresh``); H.264 and VP9 are unchanged.
BEFORE = {
    "h264": CODECS["h264"],
    "vp9": CODECS["vp9"],
    "vp8": dataclasses.replace(
        CODECS["vp8"], options={k: v for k, v in CODECS["vp8"].options.items() if k != "static-thresh"}
    ),
}


def _with(codec: str, **options: str) -> EncoderSettings:
    merged = {**BASELINE[codec].options, **options}
    return dataclasses.replace(BASELINE[codec], options={k: v for k, v in merged.items() if v is not None})


_VF = "bframes=0:subme=1:me=dia"  # veryfast without B-frames, one sub-pixel pass, diamond search
_VF5 = _VF + ":rc-lookahead=5"
_SF = "mbtree=1:rc-lookahead=10:bframes=0"  # superfast with MB-tree back
_S9 = {"cpu-used": None, "speed": "9", "lag-in-frames": "0"}
_UF = "cabac=1:deblock=0,0:mbtree=1:rc-lookahead=10"  # ultrafast with CABAC, deblocking, MB-tree back
SWEEP = {
    "h264": [
        ("veryfast", _with("h264", tune=None)),
        ("veryfast anim bframes=0", _with("h264", **{"x264-params": "bframes=0"})),
        ("veryfast bf=0 subme=1 me=dia", _with("h264", tune=None, **{"x264-params": _VF})),
        ("veryfast bf=0 subme=1 me=dia crf=21", _with("h264", crf="21", tune=None, **{"x264-params": _VF})),
        (
            "veryfast bf=0 subme=1 me=dia la=5 crf=21",
            _with("h264", crf="21", tune=None, **{"x264-params": _VF5}),
        ),
        (
            "veryfast bf=0 subme=1 me=dia la=5 crf=22",
            _with("h264", crf="22", tune=None, **{"x264-params": _VF5}),
        ),
        ("veryfast zerolatency", _with("h264", tune="zerolatency")),
        (
            "veryfast bf=0 subme=1 me=dia la=5 crf=21 no-deblock",
            _with("h264", crf="21", tune=None, **{"x264-params": _VF5 + ":no-deblock=1"}),
        ),
        ("superfast", _with("h264", preset="superfast", tune=None)),
        ("superfast zerolatency", _with("h264", preset="superfast", tune="zerolatency")),
        ("superfast mbtree la=10 bf=0", _with("h264", preset="superfast", tune=None, **{"x264-params": _SF})),
        (
            "superfast mbtree la=10 bf=0 crf=21",
            _with("h264", preset="superfast", crf="21", tune=None, **{"x264-params": _SF}),
        ),
        ("superfast anim mbtree la=10 bf=0", _with("h264", preset="superfast", **{"x264-params": _SF})),
        ("ultrafast", _with("h264", preset="ultrafast", tune=None)),
        (
            "ultrafast +cabac,deblock,mbtree la=10",
            _with("h264", preset="ultrafast", tune=None, **{"x264-params": _UF}),
        ),
        (
            "ultrafast +cabac,deblock,mbtree aq=1 crf=20",
            _with("h264", preset="ultrafast", crf="20", tune=None, **{"x264-params": _UF + ":aq-mode=1"}),
        ),
    ],
    "vp9": [
        ("lag-in-frames=0", _with("vp9", **{"lag-in-frames": "0"})),
        ("lag0 speed=9 (cpu-used's alias)", _with("vp9", **_S9)),
        ("lag0 speed=9 crf=34", _with("vp9", crf="34", **_S9)),
        ("lag0 speed=9 tile-columns=0", _with("vp9", **_S9, **{"tile-columns": "0"})),
        ("lag0 tile-columns=0", _with("vp9", **{"lag-in-frames": "0", "tile-columns": "0"})),
        ("lag0 error-resilient", _with("vp9", **{"lag-in-frames": "0", "error-resilient": "1"})),
        ("aq-mode=3 (cyclic)", _with("vp9", **{"aq-mode": "3"})),
        ("tune-content=screen", _with("vp9", **{"tune-content": "screen"})),
        ("cpu-used=7", _with("vp9", **{"cpu-used": "7"})),
        ("crf=36", _with("vp9", crf="36")),
        ("lag0 CBR 500k", _with("vp9", crf=None, b="500k", **{"lag-in-frames": "0"})),
    ],
    "vp8": [
        ("cpu-used=16", _with("vp8", **{"cpu-used": "16"})),
        ("cpu-used=16 lag0", _with("vp8", **{"cpu-used": "16", "lag-in-frames": "0"})),
        ("cpu-used=16 lag0 crf=20", _with("vp8", crf="20", **{"cpu-used": "16", "lag-in-frames": "0"})),
        ("cpu-used=16 screen-content", _with("vp8", **{"cpu-used": "16", "screen-content-mode": "1"})),
    ],
}


def _best_cpu(tasks: dict, repeat: int, samples: dict | None = None) -> dict:
    """Best CPU seconds of each task over ``repeat`` rounds, the tasks interleaved in each
    round (other jobs on the machine then disturb every task alike); ``samples``, if
    given, receives every round's seconds per task."""
    best = dict.fromkeys(tasks, np.inf)
    for _ in range(repeat):
        for name, fn in tasks.items():
            start = time.process_time()
            fn()
            seconds = time.process_time() - start
            best[name] = min(best[name], seconds)
            if samples is not None:
                samples.setdefault(name, []).append(seconds)
    return best


def _opencv_vp8(frames: list[np.ndarray], path: Path) -> None:
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(
        str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"VP80"), 30.0, (width, height)
    )
    for frame in frames:
        writer.write(frame)
    writer.release()


def _encode(
    frames,
    targets: dict[str, tuple[Path, EncoderSettings]],
    size=(640, 480),
    batch: int = BATCH,
    boxes=None,
) -> dict[str, float]:
    """Encode; return the encoders' CPU seconds by part (``feed`` and each target).

    ``boxes``: a callable giving each frame's region (``stick_regions``), called inside the
    timing, or None to convert whole frames.
    """
    regions = None if boxes is None else boxes().tolist()
    with open_encoders(targets, fps=30.0, width=size[0], height=size[1], batch=batch) as encoders:
        for k, frame in enumerate(frames):
            encoders.write(frame, None if regions is None else regions[k])
        encoders.finish()
    return encoders.cpu_seconds


def _old_feed(frames: list[np.ndarray]) -> None:
    """The previous frame feed: a fresh I420 array and a fresh encoder frame per frame."""
    import av

    for bgr in frames:
        frame = av.VideoFrame.from_ndarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2YUV_I420), format="yuv420p")
        frame.color_range, frame.colorspace = 1, 6


def _new_feed(frames: list[np.ndarray], boxes=None) -> None:
    """The current feed without an encoder: :class:`synthesis.codecs._Encoders` with no
    target, whole frames or (``boxes``, a callable) each frame's region."""
    height, width = frames[0].shape[:2]
    regions = None if boxes is None else boxes().tolist()
    with open_encoders({}, fps=30.0, width=width, height=height) as encoders:
        for k, frame in enumerate(frames):
            encoders.write(frame, None if regions is None else regions[k])


def _psnr(frames: list[np.ndarray], path: Path) -> tuple[float, float, int]:
    """Mean and worst PSNR (dB) of the decoded file against ``frames``, and frames decoded."""
    import av

    scores = []
    with av.open(str(path)) as container:
        for frame, decoded in zip(frames, container.decode(video=0), strict=False):
            scores.append(cv2.PSNR(frame, decoded.to_ndarray(format="bgr24")))
    return float(np.mean(scores)), float(np.min(scores)), len(scores)


def _table(frames, runs: dict[str, tuple[Path, object]], repeat: int) -> dict[str, float]:
    seconds = _best_cpu({label: (lambda fn=fn, p=p: fn(p)) for label, (p, fn) in runs.items()}, repeat)
    n = len(frames)
    for label, (path, _) in runs.items():
        psnr, worst, decoded = _psnr(frames, path)
        print(
            f"  {label:<44} {n / seconds[label]:>8,.0f} {seconds[label] / n * 1e3:>6.2f} "
            f"{path.stat().st_size / 1e3:>8,.0f} {psnr:>8.2f} {worst:>6.2f} {decoded:>6}"
        )
    return seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="clip length (10)")
    parser.add_argument("--repeat", type=int, default=3, help="rounds, best kept (3)")
    parser.add_argument("--sweep", action="store_true", help="also every option set of SWEEP")
    parser.add_argument(
        "--pipeline-repeat",
        type=int,
        default=None,
        help="rounds of the render + encode section (default --repeat; more under load)",
    )
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cv2.setNumThreads(1)
    capture, parents, head, _ = demo_figure(args.seconds)
    video = resample_to_video(capture, fps=200.0)
    style = RenderStyle()
    cam = Camera.fit(capture)
    frames = list(stick_frames(video, parents, cam, style=style, head=head))
    n = len(frames)

    def regions():
        return stick_regions(video, parents, cam, style=style, head=head)

    draw = _best_cpu(
        {
            "drawing, streamed, one reused array": lambda: sum(
                1 for _ in stick_frames(video, parents, cam, style=style, head=head, reuse=True)
            ),
            "drawing, streamed, a new array per frame": lambda: sum(
                1 for _ in stick_frames(video, parents, cam, style=style, head=head)
            ),
            "drawing, all 300 frames kept (a list)": lambda: list(
                stick_frames(video, parents, cam, style=style, head=head)
            ),
            "frame feed before (fresh arrays)": lambda: _old_feed(frames),
            "frame feed, whole frames (reused buffers)": lambda: _new_feed(frames),
            "frame feed now, the figure's regions": lambda: _new_feed(frames, regions),
        },
        args.repeat,
    )
    print(f"{n} frames of {style.width}x{style.height} at 30 fps (stick figure, demo walk), load {_load()}")
    for label, seconds in draw.items():
        print(f"  {label:<44} {n / seconds:>8,.0f} frames/CPU-s {seconds / n * 1e3:>6.2f} ms/frame")
    header = (
        f"  {'encoder':<44} {'frames/CPU-s':>8} {'ms':>6} {'size kB':>8} {'PSNR dB':>8} {'worst':>6} "
        f"{'frames':>6}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        print(f"\nencoders, previous settings (baseline) against current, load {_load()}\n{header}")
        runs = {"OpenCV VP8 (before PyAV)": (tmp / "opencv.webm", lambda p: _opencv_vp8(frames, p))}
        for codec in ("h264", "vp9", "vp8"):
            ext = CODECS[codec].container
            tags = [("previous", BASELINE[codec]), ("c4d0c56", BEFORE[codec]), ("current", CODECS[codec])]
            for tag, settings in tags:
                if tag == "c4d0c56" and settings == CODECS[codec]:
                    continue
                label = f"{codec} {tag}: {_describe(settings)}"
                runs[label] = (
                    tmp / f"{codec}-{tag}.{ext}",
                    lambda p, s=settings: _encode(frames, {"x": (p, s)}),
                )
        _table(frames, runs, args.repeat)
        stage = [Painter(cam, style).background] * n  # the empty stage, every frame alike
        print(f"\neach encoder's floor: {n} frames of the empty stage, load {_load()}\n{header}")
        _table(
            stage,
            {
                f"{codec} current, empty stage": (
                    tmp / f"stage-{codec}.{CODECS[codec].container}",
                    lambda p, s=CODECS[codec]: _encode(stage, {"x": (p, s)}),
                )
                for codec in ("h264", "vp9", "vp8")
            },
            args.repeat,
        )
        if args.sweep:
            for codec, sets in SWEEP.items():
                print(f"\nsweep: {codec}, each option set against the previous settings, load {_load()}")
                print(header)
                ext = CODECS[codec].container
                sweep = {f"previous: {_describe(BASELINE[codec])}": BASELINE[codec], **dict(sets)}
                _table(
                    frames,
                    {
                        label: (tmp / f"sweep-{i}.{ext}", lambda p, s=s: _encode(frames, {"x": (p, s)}))
                        for i, (label, s) in enumerate(sweep.items())
                    },
                    args.repeat,
                )

        def render(webm: str, mp4: bool = True):
            return lambda: render_stick(
                capture,
                parents,
                tmp / "clip.webm",
                fps=200.0,
                head=head,
                camera=cam,
                mp4=mp4,
                webm_codec=webm,
            )

        def render_mp4_only():
            # write_video always makes the WebM: the MP4 alone is timed through open_encoders,
            # with the same drawing and frame feed (the figure's regions, as render_stick).
            return _encode(
                stick_frames(video, parents, cam, style=style, head=head, reuse=True),
                {"mp4": (tmp / "alone.mp4", CODECS["h264"])},
                boxes=regions,
            )

        def draw_and_encode(settings: dict[str, EncoderSettings], batch: int = BATCH, boxes=None):
            return lambda: _encode(
                stick_frames(video, parents, cam, style=style, head=head, reuse=True),
                {k: (tmp / f"both.{s.container}", s) for k, s in settings.items()},
                batch=batch,
                boxes=boxes,
            )

        both = {"h264": CODECS["h264"], "vp9": CODECS["vp9"]}
        both_vp8 = {"h264": CODECS["h264"], "vp8": CODECS["vp8"]}
        splits = {"vp9": {}, "vp8": {}}  # the encoders' own split of the fastest draw + encode run

        def timed_draw_and_encode(settings, split):
            def run():
                start = time.process_time()
                parts = draw_and_encode(settings, boxes=regions)()
                total = time.process_time() - start
                if total < split.get("total", np.inf):
                    split.update(parts, total=total)

            return run

        rounds: dict[str, list[float]] = {}
        pipeline = _best_cpu(
            {
                "draw + MP4 + WebM VP9, previous settings": draw_and_encode(
                    {"h264": BASELINE["h264"], "vp9": BASELINE["vp9"]}, batch=1
                ),
                "draw + both, current settings, batch=1": draw_and_encode(both, batch=1),
                f"draw + MP4 + WebM VP9, c4d0c56, batch={BATCH}": draw_and_encode(
                    {"h264": BEFORE["h264"], "vp9": BEFORE["vp9"]}
                ),
                f"draw + MP4 + WebM VP8, c4d0c56, batch={BATCH}": draw_and_encode(
                    {"h264": BEFORE["h264"], "vp8": BEFORE["vp8"]}
                ),
                "draw + MP4 + WebM VP9, current, whole frames": draw_and_encode(both),
                f"draw + MP4 + WebM VP9, current, batch={BATCH}": timed_draw_and_encode(both, splits["vp9"]),
                f"draw + MP4 + WebM VP8, current, batch={BATCH}": timed_draw_and_encode(
                    both_vp8, splits["vp8"]
                ),
                "render_stick, MP4 + WebM VP9 (default)": render("vp9"),
                "render_stick, MP4 + WebM VP8": render("vp8"),
                "draw + MP4 alone (open_encoders)": render_mp4_only,
                "render_stick, WebM VP9 alone": render("vp9", mp4=False),
                "render_stick, WebM VP8 alone": render("vp8", mp4=False),
            },
            args.pipeline_repeat or args.repeat,
            rounds,
        )
        print(f"\nrender + encode both renditions (target >= 300 frames/CPU-s), load {_load()}")
        print(f"  {'(best of the rounds; the median in brackets)':<44}")
        for label, seconds in pipeline.items():
            median = float(np.median(rounds[label]))
            print(
                f"  {label:<44} {n / seconds:>8,.0f} frames/CPU-s {seconds / n * 1e3:>6.2f} ms/frame "
                f"({n / median:,.0f}, {median / n * 1e3:.2f})"
            )
        for webm, split in splits.items():
            total = pipeline[
                f"render_stick, MP4 + WebM {webm.upper()}" + (" (default)" if webm == "vp9" else "")
            ]
            parts = {
                f"{webm.upper()} encoder + muxer": split[webm],
                "H.264 encoder + muxer": split["h264"],
                "drawing (and the generator)": split["total"] - split[webm] - split["h264"] - split["feed"],
                "BGR -> I420 into the encoder frame (the figure's region)": split["feed"],
                "the rest of render_stick (resample, read-back, SHA-256)": total - split["total"],
            }
            print(
                f"  where render_stick's {total / n * 1e3:.2f} ms per frame go with WebM {webm.upper()} "
                "(the target allows 3.33):"
            )
            for label, seconds in parts.items():
                print(f"    {label:<56} {seconds / n * 1e3:>6.2f} ms {100 * seconds / total:>5.1f} %")
    return 0


def _describe(settings: EncoderSettings) -> str:
    o = settings.options
    keys = ("preset", "tune", "crf", "b", "cpu-used", "lag-in-frames", "x264-params")
    return " ".join(f"{k}={o[k]}" for k in keys if k in o and not (k == "b" and o[k] == "0"))


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


if __name__ == "__main__":
    sys.exit(main())
