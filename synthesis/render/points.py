"""The point-light display: only the end effectors the paper's trajectories describe
(head, hands, elbows, feet, pelvis) as dots, each followed by the trace of its recent
trajectory, which fades out over ``RenderStyle.trail_seconds``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np

from synthesis.camera import Camera
from synthesis.render.painter import Painter, bgr, check_camera
from synthesis.render.style import RenderStyle

__all__ = ["as_point_array", "points_frames"]


def as_point_array(points: Mapping[str, np.ndarray] | np.ndarray) -> tuple[np.ndarray, tuple]:
    """Turn the points input into one array.

    Parameters
    ----------
    points : dict name -> float array of shape (F, 3), or float array of shape (F, K, 3)

    Returns
    -------
    array : float array of shape (F, K, 3)
    names : tuple of str, length K (``"0"``, ``"1"``, ... for an array input)
    """
    if isinstance(points, Mapping):
        if not points:
            raise ValueError("`points` must name at least one point")
        names = tuple(str(k) for k in points)
        arrays = [np.asarray(v, dtype=np.float64) for v in points.values()]
        shapes = {a.shape for a in arrays}
        if len(shapes) != 1 or arrays[0].ndim != 2 or arrays[0].shape[1] != 3:
            raise ValueError(f"every entry of `points` must have the same shape (F, 3), got {sorted(shapes)}")
        array = np.stack(arrays, axis=1)
    else:
        array = np.asarray(points, dtype=np.float64)
        if array.ndim != 3 or array.shape[2] != 3:
            raise ValueError(f"`points` must have shape (F, K, 3), got {array.shape}")
        names = tuple(str(k) for k in range(array.shape[1]))
    if array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(f"`points` must hold at least one frame and one point, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError("`points` contains NaN or infinite values")
    return array, names


def points_frames(
    points: Mapping[str, np.ndarray] | np.ndarray,
    camera: Camera,
    *,
    fps: float,
    style: RenderStyle = RenderStyle(),
    reuse: bool = False,
) -> Iterator[np.ndarray]:
    """Yield end-effector frames: dots and their fading trails.

    Parameters
    ----------
    points : dict name -> float array of shape (F, 3), or float array of shape (F, K, 3)
        World positions in the file unit, already at the video rate.
    camera : Camera
        Of the same size as ``style``.
    fps : float, frames per second
        Rate of ``points`` (the video rate), to turn ``style.trail_seconds`` into frames.
    style : RenderStyle
    reuse : bool
        Yield the same array every time, overwritten by the next frame: for a consumer
        that is done with each frame before asking for the next (as
        :func:`synthesis.encode.write_video` is); it saves an allocation per frame.

    Yields
    ------
    uint8 array of shape (style.height, style.width, 3), BGR
    """
    array, _ = as_point_array(points)
    check_camera(camera, style)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"`fps` must be a positive number, got {fps!r}")
    painter = Painter(camera, style)
    canvas, small = painter.canvases(reuse)
    pixels, scale = painter.project(array)
    shadow_px, _ = painter.project(painter.on_floor(array))
    pixels, shadow_px = pixels.tolist(), shadow_px.tolist()  # cv2 wants Python ints
    n_trail = round(style.trail_seconds * fps)
    point_bgr, shadow_bgr = bgr(style.point_color), bgr(style.shadow_color)
    trail, back = np.array(style.trail_color, float)[::-1], np.array(style.background, float)[::-1]
    # Segment i of the trail joins frames f - i - 1 and f - i; its age fades it towards the
    # background (an alpha blend over the plain background, without a second image).
    ages = (np.arange(n_trail) + 0.5) / max(n_trail, 1)
    trail_bgr = [tuple(float(c) for c in (1 - a) * trail + a * back) for a in ages]
    trail_px = (style.trail_px * (1.0 - 0.7 * ages)).tolist()
    n_points = array.shape[1]
    order = np.argsort(scale, axis=1, kind="stable").tolist()
    radius = (style.point_px * scale).tolist()
    scale = scale.tolist()
    for f in range(array.shape[0]):
        img = painter.blank(canvas)
        if style.shadows:
            for k in range(n_points):
                painter.dot(img, shadow_px[f][k], 0.8 * radius[f][k], shadow_bgr)
        for i in range(min(n_trail, f) - 1, -1, -1):  # oldest first, newest on top
            old, new, sc = pixels[f - i - 1], pixels[f - i], scale[f - i]
            for k in range(n_points):
                painter.line(img, old[k], new[k], trail_px[i] * sc[k], trail_bgr[i])
        for k in order[f]:
            painter.dot(img, pixels[f][k], radius[f][k], point_bgr)
        yield painter.finish(img, small)
