"""Tests for synthesis/render: timing, framing, drawing of both representations."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from synthesis.__main__ import main
from synthesis.bvh import read_bvh
from synthesis.camera import Camera, camera_for, fit_framing
from synthesis.encode import probe_video
from synthesis.kinematics import forward_kinematics
from synthesis.render import (
    EFFECTOR_ROLES,
    RenderStyle,
    as_point_array,
    figure_from_motion,
    fit_figure_framing,
    points_frames,
    render_points,
    render_stick,
    resample_to_video,
    stick_frames,
    stick_regions,
)
from synthesis.render.painter import Painter

# pelvis, spine, neck, head, shoulder/elbow/hand l, r, hip/knee/ankle l, r
PARENTS = np.array([-1, 0, 1, 2, 2, 4, 5, 2, 7, 8, 0, 10, 11, 0, 13, 14])
EFFECTORS = [3, 6, 9, 5, 8, 12, 15, 0]  # head, hands, elbows, ankles, pelvis
PLAIN = RenderStyle(floor=False, shadows=False)


def walker(n_frames: int = 60, fps: float = 30.0, speed: float = 0.0) -> np.ndarray:
    """A Y-up figure in cm facing +Z, swinging arms and legs at 1 Hz, shape (F, 16, 3)."""
    t = np.arange(n_frames) / fps
    phase = 2 * np.pi * t
    pos = np.zeros((n_frames, 16, 3))
    root = np.column_stack([np.zeros_like(t), 0.95 + 0.02 * np.sin(2 * phase), speed * t])
    pos[:, 0], pos[:, 1], pos[:, 2], pos[:, 3] = (root + [0, h, 0] for h in (0, 0.25, 0.55, 0.72))

    def limb(start, angle, length):
        return start + length * np.column_stack([0 * t, -np.cos(angle), np.sin(angle)])

    for side, (x, j) in enumerate([(0.18, 4), (-0.18, 7)]):
        swing = 0.5 * np.sin(phase + np.pi * side)
        pos[:, j] = pos[:, 2] + [x, -0.02, 0]
        pos[:, j + 1] = limb(pos[:, j], swing, 0.3)
        pos[:, j + 2] = limb(pos[:, j + 1], swing + 0.5, 0.27)
    for side, (x, j) in enumerate([(0.1, 10), (-0.1, 13)]):
        swing = 0.4 * np.sin(phase + np.pi * (1 - side))
        pos[:, j] = root + [x, 0, 0]
        pos[:, j + 1] = limb(pos[:, j], swing, 0.45)
        pos[:, j + 2] = limb(pos[:, j + 1], swing - 0.2, 0.45)
    return 100.0 * pos


def _ink(frame: np.ndarray, style: RenderStyle) -> np.ndarray:
    """Boolean mask of pixels that differ from the plain background."""
    return np.any(np.abs(frame.astype(int) - style.background[::-1]) > 8, axis=2)


# --- timing -----------------------------------------------------------------------------


def test_200_fps_capture_gives_a_30_fps_clip_of_the_same_duration():
    t = np.arange(2000) / 200.0  # 10 s
    pos = np.stack([t, 2 * t, -t], axis=1)[:, None, :]  # linear in time: exact interpolation
    out = resample_to_video(pos, fps=200.0)
    assert out.shape == (300, 1, 3)
    tk = np.arange(300) / 30.0
    np.testing.assert_allclose(out[:, 0], np.stack([tk, 2 * tk, -tk], axis=1), atol=1e-12)


@pytest.mark.parametrize(
    ("n_in", "fps", "n_out"), [(195, 1 / 0.0333333, 195), (250, 25.0, 300), (1, 30.0, 1), (2001, 200.0, 300)]
)
def test_frame_count_is_duration_times_30(n_in, fps, n_out):
    assert len(resample_to_video(np.zeros((n_in, 2, 3)), fps=fps)) == n_out == max(1, round(n_in / fps * 30))


def test_same_rate_is_an_exact_copy():
    pos = np.random.default_rng(0).normal(size=(97, 4, 3))
    np.testing.assert_array_equal(resample_to_video(pos, fps=30.0), pos)


def test_upsampling_interpolates_between_captured_frames():
    t = np.arange(100) / 10.0
    out = resample_to_video(np.sin(t), fps=10.0)  # 10 fps -> 30 fps
    tk = np.arange(300) / 30.0
    idx = np.minimum((tk * 10).astype(int), 98)
    w = tk * 10 - idx
    expected = np.where(tk <= t[-1], (1 - w) * np.sin(t[idx]) + w * np.sin(t[idx + 1]), np.sin(t[-1]))
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_rendered_clip_lasts_as_long_as_the_capture(tmp_path):
    pos = resample_to_video(walker(300), fps=30.0, video_fps=200.0)  # 10 s at 200 fps
    assert pos.shape[0] == 2000
    result = render_stick(
        pos,
        PARENTS,
        tmp_path / "s.webm",
        fps=200.0,
        head=3,
        style=RenderStyle(width=160, height=120),
        poster=tmp_path / "s.png",
    )
    info = probe_video(tmp_path / "s.webm")
    assert (info.n_frames, info.fps, info.width, info.height) == (300, 30.0, 160, 120)
    assert info.duration_s == pytest.approx(10.0)
    assert result.poster.is_file()


# --- framing ----------------------------------------------------------------------------


@pytest.mark.parametrize("speed", [0.0, 1.2])
def test_every_joint_projects_inside_the_picture_with_a_margin(speed):
    pos = walker(150, speed=speed)
    cam = Camera.fit(pos)
    px, depth = cam.project(pos)
    margin = 0.05 * cam.height
    assert np.all(depth > 0)
    assert np.all((px >= margin) & (px <= np.array([cam.width, cam.height]) - margin))


def test_drawn_figure_stays_inside_the_picture():
    pos = walker(60, speed=1.2)
    cam = Camera.fit(pos)
    for frame in stick_frames(pos, PARENTS, cam, style=PLAIN, head=3):
        ink = _ink(frame, PLAIN)
        assert ink.any()
        rows, cols = np.nonzero(ink)
        assert rows.min() > 10 and cols.min() > 10
        assert rows.max() < 470 and cols.max() < 630


def test_floor_and_shadow_are_drawn_below_the_figure():
    pos = walker(1)
    cam = Camera.fit(pos)
    style = RenderStyle()
    (frame,) = stick_frames(pos, PARENTS, cam, style=style)
    (bare,) = stick_frames(pos, PARENTS, cam, style=dataclasses.replace(style, floor=False, shadows=False))
    floor_px = np.all(frame == style.floor_color[::-1], axis=2)
    (pelvis, foot), _ = cam.project(pos[0, [0, 12]])
    assert floor_px.sum() > 0.1 * floor_px.size
    assert np.nonzero(floor_px)[0].min() > pelvis[1]  # a floor seen from above the waist
    below_foot = frame[int(foot[1]) + 12, int(foot[0]) - 3 : int(foot[0]) + 4]
    # Under the foot is floor or shadow, not the background: the figure stands on the floor.
    assert np.all(np.abs(below_foot.astype(int) - style.background[::-1]).sum(axis=1) > 30)
    shadow = np.all(frame == style.shadow_color[::-1], axis=2)
    assert shadow.sum() > 20 and not np.all(bare == style.shadow_color[::-1], axis=2).any()


def test_character_stands_in_the_centre():
    pos = walker(30)
    cam = Camera.fit(pos)
    (frame,) = list(stick_frames(pos[:1], PARENTS, cam, style=PLAIN))
    rows, cols = np.nonzero(_ink(frame, PLAIN))
    assert abs(0.5 * (cols.min() + cols.max()) - 320) < 40
    assert abs(0.5 * (rows.min() + rows.max()) - 240) < 40


def test_shared_framing_keeps_one_scale_across_clips(tmp_path):
    still, walking = walker(60), walker(60, speed=1.5)
    framing = fit_framing([still, walking])
    heights = []
    for clip in (still, walking):
        (first,) = stick_frames(clip[:1], PARENTS, camera_for(clip, framing), style=PLAIN)
        rows = np.nonzero(_ink(first, PLAIN))[0]
        heights.append(rows.max() - rows.min())
    # The same standing figure at each clip's centre depth: the same height on screen,
    # give or take the depth of the first frame of the walk within its clip.
    assert heights[0] == pytest.approx(heights[1], rel=0.35)
    alone = list(stick_frames(still[:1], PARENTS, Camera.fit(still), style=PLAIN))[0]
    rows = np.nonzero(_ink(alone, PLAIN))[0]
    assert rows.max() - rows.min() > 1.3 * heights[0]  # framed alone it would be bigger
    result = render_stick(walking, PARENTS, tmp_path / "w.webm", fps=30.0, camera=framing)
    assert result.info.n_frames == 60


# --- drawing ----------------------------------------------------------------------------


def test_colours_and_size_follow_the_style():
    style = RenderStyle(
        width=320,
        height=240,
        background=(10, 20, 30),
        bone_color=(0, 255, 0),
        joint_color=(0, 255, 0),
        floor=False,
        shadows=False,
    )
    pos = walker(1)
    cam = Camera.fit(pos, width=320, height=240)
    (frame,) = stick_frames(pos, PARENTS, cam, style=style)
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert tuple(frame[0, 0]) == (30, 20, 10)  # BGR of the RGB background
    assert np.all(frame == (0, 255, 0), axis=2).sum() > 100


def test_points_are_drawn_where_they_project():
    pos = walker(1)[:, EFFECTORS]
    cam = Camera.fit(walker(1))
    style = dataclasses.replace(PLAIN, trail_seconds=0.0)
    (frame,) = points_frames(pos, cam, fps=30.0, style=style)
    red = np.all(frame == style.point_color[::-1], axis=2)
    px = np.round(cam.project(pos[0])[0]).astype(int)
    assert all(red[r, c] for c, r in px)
    assert red.sum() < 8 * np.pi * (style.point_px * 2.5) ** 2


def test_trail_fades_with_age_and_has_the_configured_length():
    # One point moving right to left across the picture at constant speed.
    n = 40
    x = np.linspace(100.0, -100.0, n)
    pts = np.stack([x, np.full(n, 100.0), np.zeros(n)], axis=1)[:, None, :]
    cam = Camera(eye=[0, 100, 1000], target=[0, 100, 0], up=[0, 1, 0], focal_px=600)
    style = dataclasses.replace(PLAIN, trail_seconds=0.5, point_px=4.0, trail_px=3.0)
    frames = list(points_frames(pts, cam, fps=30.0, style=style))
    px = cam.project(pts[:, 0])[0]
    f = 30
    row = frames[f][int(round(px[f, 1]))].astype(int)
    back = np.array(style.background[::-1])
    strength = np.abs(row - back).sum(axis=1)  # how far from the background, per column
    ages = [2, 6, 10, 14]
    cols = [int(round(px[f - a, 0])) for a in ages]
    values = [strength[c] for c in cols]
    assert all(v > 10 for v in values)
    assert values == sorted(values, reverse=True)  # older = fainter
    beyond = int(round(px[f - 17, 0]))
    assert strength[beyond] < 5  # past 0.5 s (15 frames) nothing is drawn
    (none,) = list(
        points_frames(pts[f : f + 1], cam, fps=30.0, style=dataclasses.replace(style, trail_seconds=0.0))
    )
    assert _ink(none, style).sum() < _ink(frames[f], style).sum() / 3


def test_dict_and_array_inputs_draw_the_same_frames():
    pos = walker(10)
    cam = Camera.fit(pos)
    names = ["head", "hand_l", "hand_r", "elbow_l", "elbow_r", "ankle_l", "ankle_r", "pelvis"]
    as_dict = {name: pos[:, j] for name, j in zip(names, EFFECTORS, strict=True)}
    array, got_names = as_point_array(as_dict)
    assert got_names == tuple(names)
    a = list(points_frames(as_dict, cam, fps=30.0))
    b = list(points_frames(pos[:, EFFECTORS], cam, fps=30.0))
    np.testing.assert_array_equal(np.stack(a), np.stack(b))


def test_z_up_data_renders_like_the_same_scene_y_up():
    pos_y = walker(5)
    pos_z = pos_y @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]).T  # (x, y, z) -> (x, -z, y)
    np.testing.assert_allclose(pos_z[..., 2], pos_y[..., 1])
    frames_y = list(stick_frames(pos_y, PARENTS, Camera.fit(pos_y, up="y")))
    frames_z = list(stick_frames(pos_z, PARENTS, Camera.fit(pos_z, up="z")))
    assert np.abs(np.stack(frames_y).astype(int) - np.stack(frames_z)).max() <= 1


@pytest.mark.parametrize("supersample", [1, 2])
def test_reused_buffer_yields_the_same_frames_into_one_array(supersample):
    """``reuse=True`` (what render_stick/render_points stream to the encoder) draws the
    same pictures as new arrays per frame, into one array overwritten every frame."""
    pos = walker(12)
    cam = Camera.fit(pos)
    style = RenderStyle(supersample=supersample)
    fresh = list(stick_frames(pos, PARENTS, cam, style=style, head=3))
    seen, ids = [], set()
    for frame in stick_frames(pos, PARENTS, cam, style=style, head=3, reuse=True):
        seen.append(frame.copy())
        ids.add(id(frame))
    assert len(ids) == 1
    np.testing.assert_array_equal(np.stack(seen), np.stack(fresh))
    fresh = list(points_frames(pos[:, EFFECTORS], cam, fps=30.0, style=style))
    reused = [f.copy() for f in points_frames(pos[:, EFFECTORS], cam, fps=30.0, style=style, reuse=True)]
    np.testing.assert_array_equal(np.stack(reused), np.stack(fresh))
    assert len({f.tobytes() for f in fresh}) == len(fresh)  # the frames differ: the check can fail


@pytest.mark.parametrize(
    "style",
    [
        RenderStyle(),
        RenderStyle(supersample=2),
        RenderStyle(shadows=False),
        RenderStyle(floor=False, bone_px=11.0, joint_px=2.0, head_px=19.0),
        RenderStyle(supersample=3, bone_px=0.5, joint_px=0.3, head_px=0.5),
    ],
)
@pytest.mark.parametrize("speed", [0.0, 1.2])
def test_each_frame_is_the_bare_stage_outside_its_region(style, speed):
    """``stick_regions`` bounds everything ``stick_frames`` draws (the encoder converts
    only inside it), and stays much smaller than the frame (else it saves nothing)."""
    pos = walker(90, speed=speed)
    cam = Camera.fit(pos, width=style.width, height=style.height)
    painter = Painter(cam, style)
    stage = painter.finish(painter.blank())  # what a frame without a figure shows
    boxes = stick_regions(pos, PARENTS, cam, style=style, head=3)
    assert boxes.shape == (90, 4)
    areas = []
    for frame, (top, bottom, left, right) in zip(
        stick_frames(pos, PARENTS, cam, style=style, head=3), boxes, strict=True
    ):
        outside = np.ones(frame.shape[:2], bool)
        outside[top:bottom, left:right] = False
        assert np.array_equal(frame[outside], stage[outside])
        areas.append((bottom - top) * (right - left) / outside.size)
    assert np.mean(areas) < 0.3, np.mean(areas)


def test_supersampling_keeps_the_picture():
    pos = walker(1)
    cam = Camera.fit(pos)
    (one,) = stick_frames(pos, PARENTS, cam, style=PLAIN)
    (two,) = stick_frames(pos, PARENTS, cam, style=dataclasses.replace(PLAIN, supersample=2))
    assert two.shape == one.shape
    overlap = (_ink(one, PLAIN) & _ink(two, PLAIN)).sum() / _ink(one, PLAIN).sum()
    assert overlap > 0.6


def test_render_points_writes_a_clip(tmp_path):
    pos = walker(45)
    result = render_points(pos[:, EFFECTORS], tmp_path / "p.webm", fps=30.0, poster=tmp_path / "p.jpg")
    assert result.info.n_frames == 45 and result.poster.is_file()


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda c: list(stick_frames(np.zeros((2, 3)), PARENTS, c)), ValueError, "`positions`"),
        (lambda c: list(stick_frames(walker(2), PARENTS[:-1], c)), ValueError, "`parents`"),
        (lambda c: list(stick_frames(walker(2), PARENTS.astype(float), c)), ValueError, "`parents`"),
        (lambda c: list(stick_frames(walker(2), np.arange(16), c)), ValueError, "itself"),
        (lambda c: list(stick_frames(walker(2), PARENTS, c, head=99)), ValueError, "`head`"),
        (lambda c: list(stick_frames(np.full((2, 16, 3), np.nan), PARENTS, c)), ValueError, "NaN"),
        (
            lambda c: list(stick_frames(walker(2), PARENTS, c, style=RenderStyle(width=320))),
            ValueError,
            "320x480",
        ),
        (lambda c: list(stick_frames(walker(2), PARENTS, "cam")), TypeError, "`camera`"),
        (
            lambda c: list(points_frames({"a": np.zeros((3, 3)), "b": np.zeros((2, 3))}, c, fps=30)),
            ValueError,
            "same shape",
        ),
        (lambda c: list(points_frames({}, c, fps=30)), ValueError, "at least one"),
        (lambda c: list(points_frames(np.zeros((3, 3)), c, fps=30)), ValueError, r"\(F, K, 3\)"),
        (lambda c: list(points_frames(np.zeros((3, 1, 3)), c, fps=0)), ValueError, "`fps`"),
        (lambda c: resample_to_video(np.zeros((0, 3)), fps=30), ValueError, "at least one"),
        (lambda c: resample_to_video(np.zeros((3, 3)), fps=-1), ValueError, "`fps`"),
        (lambda c: RenderStyle(width=641), ValueError, "`width`"),
        (lambda c: RenderStyle(bone_color=(0, 0, 256)), ValueError, "`bone_color`"),
        (lambda c: RenderStyle(bone_color="red"), ValueError, "`bone_color`"),
        (lambda c: RenderStyle(trail_seconds=-1.0), ValueError, "`trail_seconds`"),
        (lambda c: RenderStyle(supersample=8), ValueError, "`supersample`"),
    ],
)
def test_bad_input_raises_naming_the_parameter(call, error, match):
    cam = Camera.fit(walker(2))
    with pytest.raises(error, match=match):
        call(cam)


def test_points_behind_the_camera_are_refused():
    cam = Camera(eye=[0, 100, 300], target=[0, 100, 0], up=[0, 1, 0], focal_px=500)
    with pytest.raises(ValueError, match="behind the camera"):
        list(points_frames(np.array([[[0.0, 100.0, 400.0]]]), cam, fps=30.0))


# --- motions and the command line -----------------------------------------------------


def test_cli_refuses_bad_input_with_one_line(tmp_path, capsys):
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT x {\n")
    cases = [
        [str(tmp_path / "absent.bvh"), str(tmp_path / "o.webm")],
        [str(tmp_path / "bad.bvh"), str(tmp_path / "o.webm")],
        [str(tmp_path / "bad.bvh"), str(tmp_path / "o.webm"), "--size", "640"],
        [str(tmp_path / "bad.bvh"), str(tmp_path / "o.mp4")],
    ]
    for argv in cases:
        assert main(["render", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and "\n" not in err, err
    assert not (tmp_path / "o.webm").exists()


def _bandai(bandai_dir, name):
    return read_bvh(bandai_dir / f"dataset-1_{name}_001.bvh")


def test_real_motion_becomes_a_figure_without_the_ground_root(bandai_dir):
    motion = _bandai(bandai_dir, "walk_happy")
    figure = figure_from_motion(motion)
    world = forward_kinematics(motion)
    assert "joint_Root" not in figure.names and figure.names[0] == "Hips"
    assert figure.positions.shape == (motion.n_frames, 21, 3)
    assert list(figure.parents).count(-1) == 1
    assert tuple(figure.effectors) == EFFECTOR_ROLES
    names = motion.skeleton.names
    np.testing.assert_array_equal(figure.effectors["pelvis"], world[:, names.index("Hips")])
    np.testing.assert_array_equal(figure.effectors["hand_l"], world[:, names.index("Hand_L")])
    assert figure.names[figure.head] == "Head"
    # Bandai walks go along +Z: the figure faces where it goes.
    travel = world[-1, names.index("Hips")] - world[0, names.index("Hips")]
    travel[1] = 0
    assert figure.facing @ travel / np.linalg.norm(travel) > 0.9


def test_shared_framing_frames_every_real_clip(bandai_dir):
    figures = [figure_from_motion(read_bvh(p)) for p in sorted(bandai_dir.glob("*.bvh"))]
    assert len(figures) == 20
    framing = fit_figure_framing(figures)
    for figure in figures:
        cam = camera_for(figure.positions, framing, facing=figure.facing)
        for pts in (figure.positions, np.stack(list(figure.effectors.values()), axis=1)):
            px, depth = cam.project(pts)
            assert np.all(depth > 0)
            assert np.all(px >= 0.05 * cam.height)
            assert np.all(px <= np.array([cam.width, cam.height]) - 0.05 * cam.height)


@pytest.mark.parametrize("style", ["stick", "points"])
def test_cli_renders_a_real_bvh(bandai_dir, tmp_path, capsys, style):
    motion = _bandai(bandai_dir, "bow_sad")
    out, poster = tmp_path / f"{style}.webm", tmp_path / f"{style}.png"
    argv = [
        "render",
        str(bandai_dir / "dataset-1_bow_sad_001.bvh"),
        str(out),
        "--style",
        style,
        "--size",
        "320x240",
        "--poster",
        str(poster),
        "--trail",
        "0.3",
    ]
    assert main(argv) == 0
    assert "wrote" in capsys.readouterr().out
    info = probe_video(out)
    assert (info.width, info.height, info.fps) == (320, 240, 30.0)
    assert info.n_frames == round(motion.duration * 30)
    assert info.duration_s == pytest.approx(motion.duration, abs=1 / 30)
    assert cv2.imread(str(poster)).shape == (240, 320, 3)
