"""Render clips to video files: timing, camera, and the encoder.

Motion is first resampled from the capture rate to the video rate by linear interpolation
at the video frame times ``t_k = k / video_fps``, ``k < round(duration * video_fps)``, so a
10 s capture gives a 10 s clip whatever the capture rate (:func:`resample_to_video`). The
camera is fitted to the clip, or a study's :class:`~synthesis.camera.Framing` centred on
it; the frames stream to :func:`synthesis.encode.write_video` one at a time.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np

from synthesis.camera import Camera, Framing, camera_for
from synthesis.encode import EncodeResult, write_video
from synthesis.render.figure import Figure, figure_from_motion
from synthesis.render.painter import check_camera
from synthesis.render.points import as_point_array, points_frames
from synthesis.render.stick import check_stick, stick_frames, stick_regions
from synthesis.render.style import RenderStyle
from synthesis.skeleton import Motion

__all__ = ["REPRESENTATIONS", "render_motion", "render_points", "render_stick", "resample_to_video"]

REPRESENTATIONS = ("stick", "points")


def resample_to_video(positions: np.ndarray, *, fps: float, video_fps: float = 30.0) -> np.ndarray:
    """Resample a capture to the video frame rate, keeping its duration.

    Parameters
    ----------
    positions : float array of shape (F, ...), any unit
        F frames captured at ``fps`` (frame ``i`` at time ``i / fps``).
    fps : float, frames per second
        Capture rate.
    video_fps : float, frames per second
        Video rate.

    Returns
    -------
    float array of shape (round(F / fps * video_fps), ...)
        Linear interpolation at ``t_k = k / video_fps``; times past the last captured frame
        hold it.

    Examples
    --------
    >>> x = np.arange(2000.0)  # 10 s at 200 fps, x = frame index
    >>> y = resample_to_video(x, fps=200.0)
    >>> y.shape, y[:3].tolist(), float(y[-1])
    ((300,), [0.0, 6.666666666666667, 13.333333333333334], 1993.3333333333333)
    """
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim < 1 or positions.shape[0] < 1:
        raise ValueError(f"`positions` must have at least one frame, got shape {positions.shape}")
    for name, value in (("fps", fps), ("video_fps", video_fps)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"`{name}` must be a positive number, got {value!r}")
    n_in = positions.shape[0]
    n_out = max(1, round(n_in / fps * video_fps))
    # Source index k * fps / video_fps, computed in that order so equal rates copy exactly.
    source = np.minimum(np.arange(n_out) * fps / video_fps, n_in - 1)
    lower = np.floor(source).astype(np.int64)
    upper = np.minimum(lower + 1, n_in - 1)
    weight = (source - lower).reshape((-1,) + (1,) * (positions.ndim - 1))
    return positions[lower] * (1.0 - weight) + positions[upper] * weight


def render_stick(
    positions: np.ndarray,
    parents: np.ndarray,
    path: str | os.PathLike,
    *,
    fps: float,
    camera: Camera | Framing | None = None,
    style: RenderStyle = RenderStyle(),
    up: str = "y",
    facing: np.ndarray | None = None,
    head: int | None = None,
    video_fps: float = 30.0,
    poster: str | os.PathLike | None = None,
    mp4: str | bool = "auto",
    webm_codec: str = "vp9",
) -> EncodeResult:
    """Render a stick-figure clip to WebM (and MP4 where H.264 is available).

    Parameters
    ----------
    positions : float array of shape (F, J, 3), file unit
        World joint positions at the capture rate.
    parents : int array of shape (J,)
        Parent of each joint, -1 for a root.
    path : path-like ending in .webm
    fps : float, frames per second
        Capture rate of ``positions``.
    camera : Camera, Framing or None
        A Camera is used as is; a Framing (shared by a study, see
        :func:`synthesis.camera.fit_framing`) is centred on this clip; None frames this clip
        alone.
    style : RenderStyle
    up : {"y", "z"}
        World up axis, used when ``camera`` is None.
    facing : float array of shape (3,), optional
        The character's facing direction (see :func:`synthesis.camera.estimate_facing`).
    head : int, optional
        Index of the head joint.
    video_fps : float, frames per second
    poster : path-like, optional
        Poster image of the middle frame.
    mp4 : {"auto", True, False}
        See :func:`synthesis.encode.write_video`.
    webm_codec : {"vp9", "vp8"}
        See :func:`synthesis.encode.write_video`.

    Returns
    -------
    EncodeResult
    """
    positions, parents = check_stick(positions, parents)
    cam = _camera(positions, camera, style, up, facing)
    video = resample_to_video(positions, fps=fps, video_fps=video_fps)
    frames = stick_frames(video, parents, cam, style=style, head=head, reuse=True)
    return write_video(
        frames,
        path,
        fps=video_fps,
        mp4=mp4,
        poster=poster,
        poster_index=len(video) // 2,
        webm_codec=webm_codec,
        # the figure's box per frame: the colour conversion skips the bare stage
        regions=stick_regions(video, parents, cam, style=style, head=head),
    )


def render_points(
    points: Mapping[str, np.ndarray] | np.ndarray,
    path: str | os.PathLike,
    *,
    fps: float,
    camera: Camera | Framing | None = None,
    style: RenderStyle = RenderStyle(),
    up: str = "y",
    facing: np.ndarray | None = None,
    video_fps: float = 30.0,
    poster: str | os.PathLike | None = None,
    mp4: str | bool = "auto",
    webm_codec: str = "vp9",
) -> EncodeResult:
    """Render an end-effector clip (dots and fading trails) to WebM (and MP4).

    Parameters
    ----------
    points : dict name -> float array of shape (F, 3), or float array of shape (F, K, 3)
        World positions in the file unit at the capture rate.
    path, fps, camera, style, up, facing, video_fps, poster, mp4, webm_codec
        As for :func:`render_stick`.

    Returns
    -------
    EncodeResult
    """
    array, _ = as_point_array(points)
    cam = _camera(array, camera, style, up, facing)
    video = resample_to_video(array, fps=fps, video_fps=video_fps)
    frames = points_frames(video, cam, fps=video_fps, style=style, reuse=True)
    return write_video(
        frames,
        path,
        fps=video_fps,
        mp4=mp4,
        poster=poster,
        poster_index=len(video) // 2,
        webm_codec=webm_codec,
    )


def render_motion(
    motion: Motion | Figure,
    path: str | os.PathLike,
    *,
    representation: str = "stick",
    camera: Camera | Framing | None = None,
    style: RenderStyle = RenderStyle(),
    video_fps: float = 30.0,
    poster: str | os.PathLike | None = None,
    mp4: str | bool = "auto",
    webm_codec: str = "vp9",
) -> EncodeResult:
    """Render a motion as a stick figure or as end-effector points.

    Parameters
    ----------
    motion : Motion or Figure
        A Motion is turned into a Figure with :func:`figure_from_motion` (Y up).
    path : path-like ending in .webm
    representation : {"stick", "points"}
    camera : Camera, Framing or None
        As for :func:`render_stick`. The camera is fitted to the whole body in both
        representations, so the two versions of a clip are framed identically.
    style, video_fps, poster, mp4, webm_codec
        As for :func:`render_stick`.

    Returns
    -------
    EncodeResult
    """
    if representation not in REPRESENTATIONS:
        raise ValueError(f"`representation` must be one of {REPRESENTATIONS}, got {representation!r}")
    figure = motion if isinstance(motion, Figure) else figure_from_motion(motion)
    cam = _camera(figure.positions, camera, style, figure.up, figure.facing)
    if representation == "stick":
        return render_stick(
            figure.positions,
            figure.parents,
            path,
            fps=figure.fps,
            camera=cam,
            style=style,
            head=figure.head,
            video_fps=video_fps,
            poster=poster,
            mp4=mp4,
            webm_codec=webm_codec,
        )
    return render_points(
        figure.effectors,
        path,
        fps=figure.fps,
        camera=cam,
        style=style,
        video_fps=video_fps,
        poster=poster,
        mp4=mp4,
        webm_codec=webm_codec,
    )


def _camera(
    positions: np.ndarray,
    camera: Camera | Framing | None,
    style: RenderStyle,
    up: str,
    facing: np.ndarray | None,
) -> Camera:
    if camera is None:
        return Camera.fit(positions, up=up, facing=facing, width=style.width, height=style.height)
    if isinstance(camera, Framing):
        camera = camera_for(positions, camera, facing=facing)
    check_camera(camera, style)
    return camera
