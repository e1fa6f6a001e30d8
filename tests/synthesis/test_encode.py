"""Tests for synthesis/encode.py: WebM writing, read-back, posters, atomic output."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

from synthesis.encode import h264_available, probe_video, write_poster, write_video

ROOT = Path(__file__).resolve().parents[2]


def _frames(n: int, width: int = 160, height: int = 120):
    """A white square moving over a grey ramp: real content, cheap to encode."""
    ramp = np.tile(np.linspace(40, 200, width, dtype=np.uint8), (height, 1))
    for k in range(n):
        img = np.dstack([ramp, ramp, ramp]).copy()
        x = 10 + 3 * k % (width - 30)
        img[40:60, x : x + 20] = 255
        yield img


def test_written_clip_reads_back_with_its_size_rate_and_length(tmp_path):
    result = write_video(_frames(45), tmp_path / "clip.webm", fps=30.0)
    info = probe_video(tmp_path / "clip.webm")
    assert (info.width, info.height, info.n_frames) == (160, 120, 45)
    assert info.fps == pytest.approx(30.0)
    assert info.duration_s == pytest.approx(1.5)
    assert result.info == info
    assert result.renditions["webm"] == tmp_path / "clip.webm"
    with open(tmp_path / "clip.webm", "rb") as fh:
        assert fh.read(4) == b"\x1a\x45\xdf\xa3"  # EBML magic: a Matroska/WebM file


def test_decoded_frames_match_what_was_written(tmp_path):
    frames = list(_frames(10))
    write_video(iter(frames), tmp_path / "clip.webm")
    cap = cv2.VideoCapture(str(tmp_path / "clip.webm"))
    decoded = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        decoded.append(img)
    cap.release()
    assert len(decoded) == 10
    error = np.abs(np.stack(decoded).astype(int) - np.stack(frames).astype(int)).mean()
    assert error < 4.0  # lossy, but the picture survives


def _fourcc(path: Path) -> str:
    cap = cv2.VideoCapture(str(path))
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC))
    cap.release()
    return fourcc.to_bytes(4, "little").decode().upper()


def test_webm_codec_is_vp9_by_default_and_vp8_on_request(tmp_path):
    write_video(_frames(3), tmp_path / "clip.webm")
    assert _fourcc(tmp_path / "clip.webm") == "VP90"
    result = write_video(_frames(3), tmp_path / "old.webm", webm_codec="vp8")
    assert _fourcc(tmp_path / "old.webm") == "VP80"
    assert result.files["webm"].mime_type == 'video/webm; codecs="vp8"'


def _decode(path: Path) -> tuple[list[np.ndarray], dict]:
    """Every frame (BGR) of a file decoded by PyAV, and its stream's properties."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        props = {
            "codec": stream.codec_context.name,
            "pix_fmt": stream.codec_context.pix_fmt,
            "profile": stream.codec_context.profile,
            "format": container.format.name,
            "width": stream.codec_context.width,
            "height": stream.codec_context.height,
        }
        frames = [f.to_ndarray(format="bgr24") for f in container.decode(stream)]
    return frames, props


def _psnr(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    return float(np.mean([cv2.PSNR(x, y) for x, y in zip(a, b, strict=True)]))


@pytest.mark.parametrize("webm_codec", ["vp9", "vp8"])
def test_mp4_and_webm_decode_to_the_rendered_frames(tmp_path, webm_codec):
    """Both renditions of a real stick-figure clip: codec, profile, pixel format, size,
    frame count, ``+faststart``, checksum, and the content within a PSNR bound, frame by
    frame (VP8's encode breakout keeps every frame)."""
    import hashlib

    from synthesis.camera import Camera
    from synthesis.demo_actor import generate_clip
    from synthesis.render import RenderStyle, figure_from_motion, resample_to_video, stick_frames
    from synthesis.render.painter import Painter

    figure = figure_from_motion(generate_clip("walk", "happiness", rng=0))
    video = resample_to_video(figure.positions, fps=figure.fps)[:45]
    camera = Camera.fit(figure.positions)
    frames = list(stick_frames(video, figure.parents, camera, style=RenderStyle(), head=figure.head))
    stage = Painter(camera, RenderStyle()).background
    result = write_video(iter(frames), tmp_path / "clip.webm", mp4=True, webm_codec=webm_codec)
    assert list(result.files) == ["mp4", "webm"]  # the order of the <source> elements
    expected = {
        "mp4": ("h264", "mov,mp4,m4a,3gp,3g2,mj2", "Main"),
        "webm": (webm_codec, "matroska,webm", None),
    }
    for kind, rendition in result.files.items():
        decoded, props = _decode(rendition.path)
        codec, container, profile = expected[kind]
        assert props["codec"] == codec and props["format"] == container
        assert props["pix_fmt"] == "yuv420p"
        assert (props["width"], props["height"]) == (640, 480)
        if profile:
            assert props["profile"] == profile
        assert len(decoded) == len(frames) == rendition.info.n_frames
        assert rendition.size_bytes == rendition.path.stat().st_size
        assert rendition.sha256 == hashlib.sha256(rendition.path.read_bytes()).hexdigest()
        # thin coloured lines lose some chroma to 4:2:0; the picture stays (measured ~40 dB)
        assert _psnr(frames, decoded) > 34.0, kind
        # frame by frame too: the encoder frame is refilled in place for every frame
        assert min(cv2.PSNR(x, y) for x, y in zip(frames, decoded, strict=True)) > 32.0, kind
        assert _psnr(frames, [np.roll(f, 8, axis=1) for f in decoded]) < 30.0  # it can tell
        # The figure itself, where the full frame's PSNR hardly sees it (a few per cent of
        # the pixels): measured 27.0 dB (H.264), 28.4 (VP9), 28.9 (VP8, whose encode
        # breakout at 30,000 instead of 1,000 skips moving limbs: 26.4).
        figure_psnr = np.mean(
            [
                cv2.PSNR(x[mask], y[mask])
                for x, y in zip(frames, decoded, strict=True)
                for mask in [np.any(x != stage, axis=2)]
            ]
        )
        assert figure_psnr > {"h264": 26.0, "vp9": 27.3, "vp8": 27.9}[codec], (kind, figure_psnr)
    head = result.files["mp4"].path.read_bytes()
    assert head.find(b"moov") < head.find(b"mdat")  # +faststart: the index comes first


def test_poster_is_the_requested_frame(tmp_path):
    frames = list(_frames(20))
    result = write_video(iter(frames), tmp_path / "clip.webm", poster=tmp_path / "clip.png", poster_index=7)
    assert result.poster == tmp_path / "clip.png"
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "clip.png")), frames[7])
    write_poster(frames[3], tmp_path / "p.jpg")
    assert np.abs(cv2.imread(str(tmp_path / "p.jpg")).astype(int) - frames[3]).mean() < 3


def test_poster_survives_a_generator_that_reuses_one_array(tmp_path):
    """A renderer may draw every frame into one array (``reuse=True``): the poster is the
    requested frame, not whatever the array held last."""
    frames = list(_frames(20))

    def one_array():
        buffer = np.empty_like(frames[0])
        for frame in frames:
            buffer[...] = frame
            yield buffer

    for index, expected in ((7, 7), (0, 0), (99, 19)):  # past the end: the last frame
        poster = tmp_path / f"p{index}.png"
        write_video(one_array(), tmp_path / "clip.webm", poster=poster, poster_index=index, mp4=False)
        np.testing.assert_array_equal(cv2.imread(str(poster)), frames[expected])


def test_every_encoder_option_is_one_the_encoder_takes(tmp_path):
    """PyAV drops options no encoder took without a word; open_encoders refuses them."""
    import dataclasses

    from synthesis.codecs import CODECS, codec_available, open_encoders

    for codec, settings in CODECS.items():
        if not codec_available(codec):
            continue
        with open_encoders(
            {"x": (tmp_path / f"ok.{settings.container}", settings)}, fps=30, width=64, height=48
        ):
            pass
        wrong = dataclasses.replace(settings, options={**settings.options, "cpu-usd": "8"})
        with pytest.raises(ValueError, match="cpu-usd"):
            with open_encoders(
                {"x": (tmp_path / f"bad.{settings.container}", wrong)}, fps=30, width=64, height=48
            ):
                pass


def test_encoders_account_their_cpu_time_by_part(tmp_path):
    import time

    from synthesis.codecs import CODECS, open_encoders

    frames = list(_frames(30))
    targets = {"webm": (tmp_path / "a.webm", CODECS["vp9"]), "other": (tmp_path / "b.webm", CODECS["vp8"])}
    start = time.process_time()
    with open_encoders(targets, fps=30, width=160, height=120) as encoders:
        for frame in frames:
            encoders.write(frame)
        encoders.finish()
    spent = time.process_time() - start
    assert set(encoders.cpu_seconds) == {"feed", "webm", "other"}
    assert all(v > 0 for v in encoders.cpu_seconds.values()), encoders.cpu_seconds
    assert sum(encoders.cpu_seconds.values()) <= spent


@pytest.mark.parametrize("codec", ["h264", "vp9"])
def test_batching_frames_per_encoder_writes_the_same_file(tmp_path, codec):
    """Frames go to each encoder ``batch`` at a time; one encoder thread makes the output a
    function of the frames alone, so every batch size gives the same pictures (and for the
    MP4 the same bytes; Matroska writes a random segment UID in every file)."""
    from synthesis.codecs import CODECS, codec_available, open_encoders

    if not codec_available(codec):
        pytest.skip(f"no {codec} encoder")
    frames = list(_frames(37))  # not a multiple of the batch: the last one is partial
    written = []
    for batch in (1, 5, 16):
        path = tmp_path / f"b{batch}.{CODECS[codec].container}"
        with open_encoders({"x": (path, CODECS[codec])}, fps=30, width=160, height=120, batch=batch) as e:
            for frame in frames:
                e.write(frame)
            e.finish()
        written.append((path.read_bytes(), np.stack(_decode(path)[0])))
    if codec == "h264":
        assert written[0][0] == written[1][0] == written[2][0]
    for _, pictures in written[1:]:
        np.testing.assert_array_equal(pictures, written[0][1])
    assert probe_video(path).n_frames == 37
    with pytest.raises(ValueError, match="batch"):
        open_encoders({}, fps=30, width=160, height=120, batch=0).__enter__()


def test_regions_convert_only_the_figure_and_give_the_same_pictures(tmp_path):
    """With each frame's box (``stick_regions``), the colour conversion redoes only the
    union of the box and the one the pooled encoder frame held: the same bytes of MP4
    and the same decoded WebM as converting whole frames, and a box too small shows."""
    from synthesis.camera import Camera
    from synthesis.demo_actor import generate_clip
    from synthesis.render import (
        RenderStyle,
        figure_from_motion,
        resample_to_video,
        stick_frames,
        stick_regions,
    )

    figure = figure_from_motion(generate_clip("walk", "stress", rng=1))
    video = resample_to_video(figure.positions, fps=figure.fps)[:40]  # 2.5 batches
    style = RenderStyle(width=320, height=240)
    camera = Camera.fit(figure.positions, width=320, height=240)
    frames = list(stick_frames(video, figure.parents, camera, style=style, head=figure.head))
    boxes = stick_regions(video, figure.parents, camera, style=style, head=figure.head)
    assert np.mean((boxes[:, 1] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 2])) < 0.5 * 320 * 240
    shrunk = boxes.copy()
    shrunk[:, 1] -= (shrunk[:, 1] - shrunk[:, 0]) // 3  # a third of each figure left out
    outputs = {}
    for name, regions in (("whole", None), ("boxes", boxes), ("shrunk", shrunk)):
        result = write_video(iter(frames), tmp_path / f"{name}.webm", mp4=True, regions=regions)
        outputs[name] = {
            kind: (r.path.read_bytes(), np.stack(_decode(r.path)[0])) for kind, r in result.files.items()
        }
    assert outputs["boxes"]["mp4"][0] == outputs["whole"]["mp4"][0]
    np.testing.assert_array_equal(outputs["boxes"]["webm"][1], outputs["whole"]["webm"][1])
    assert outputs["shrunk"]["mp4"][0] != outputs["whole"]["mp4"][0]
    assert not np.array_equal(outputs["shrunk"]["webm"][1], outputs["whole"]["webm"][1])
    with pytest.raises(ValueError, match="regions"):
        write_video(iter(frames), tmp_path / "short.webm", regions=boxes[:-1])


def test_mp4_rendition_follows_the_encoder_probe(tmp_path):
    result = write_video(_frames(5), tmp_path / "clip.webm", mp4="auto")
    if h264_available():
        assert set(result.renditions) == {"webm", "mp4"}
        assert probe_video(result.renditions["mp4"]).n_frames == 5
    else:
        assert set(result.renditions) == {"webm"}
        assert not (tmp_path / "clip.mp4").exists()
        with pytest.raises(OSError, match="H.264"):
            write_video(_frames(5), tmp_path / "other.webm", mp4=True)
    no_mp4 = write_video(_frames(5), tmp_path / "plain.webm", mp4=False)
    assert set(no_mp4.renditions) == {"webm"}


def test_failure_midway_leaves_the_old_file_and_no_part_file(tmp_path):
    final = tmp_path / "clip.webm"
    write_video(_frames(5), final, mp4=True)
    before = final.read_bytes(), final.with_suffix(".mp4").read_bytes()

    def broken():
        yield from _frames(5)
        raise RuntimeError("renderer crashed")

    with pytest.raises(RuntimeError, match="crashed"):
        write_video(broken(), final, poster=tmp_path / "clip.png")
    assert (final.read_bytes(), final.with_suffix(".mp4").read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4", "clip.webm"]


def test_killed_process_never_leaves_a_video_under_the_final_name(tmp_path):
    script = textwrap.dedent(f"""
        import sys, time
        import numpy as np
        from synthesis.encode import write_video
        def frames():
            for k in range(10_000):
                if k == 10:
                    print("writing", flush=True)
                time.sleep(0.01)
                yield np.full((64, 64, 3), k % 255, np.uint8)
        write_video(frames(), {str(tmp_path / "clip.webm")!r})
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (tmp_path / "clip.webm").exists()
    leftovers = [p.name for p in tmp_path.iterdir()]
    assert all(name.startswith(".clip.") and ".part." in name for name in leftovers)


def test_probe_reports_missing_and_non_video_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        probe_video(tmp_path / "absent.webm")
    (tmp_path / "text.webm").write_text("not a video")
    with pytest.raises(OSError):
        probe_video(tmp_path / "text.webm")


@pytest.mark.parametrize(
    ("frames", "kwargs", "match"),
    [
        (lambda: _frames(2), {"path": "clip.mp4"}, "`path`"),
        (lambda: _frames(2), {"fps": 0}, "`fps`"),
        (lambda: _frames(2), {"mp4": "yes"}, "`mp4`"),
        (lambda: _frames(2), {"poster": "p.gif"}, "`poster`"),
        (lambda: iter([]), {}, "empty"),
        (lambda: iter([np.zeros((8, 8, 3), np.float32)]), {}, "uint8"),
        (lambda: iter([np.zeros((8, 8), np.uint8)]), {}, r"\(H, W, 3\)"),
        (lambda: iter([np.zeros((9, 8, 3), np.uint8)]), {}, "even"),
        (lambda: iter([np.zeros((8, 8, 3), np.uint8), np.zeros((8, 10, 3), np.uint8)]), {}, "first had"),
    ],
)
def test_bad_input_raises_value_error(tmp_path, frames, kwargs, match):
    kwargs = dict(kwargs)
    path = tmp_path / kwargs.pop("path", "clip.webm")
    if "poster" in kwargs:
        kwargs["poster"] = tmp_path / kwargs["poster"]
    with pytest.raises(ValueError, match=match):
        write_video(frames(), path, **kwargs)
    assert not path.exists()
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_missing_output_folder_is_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="folder"):
        write_video(_frames(2), tmp_path / "nope" / "clip.webm")
