"""The stick figure: the full body as bones (lines between each joint and its parent) and
joints (dots), the head as a larger dot, bones drawn far-to-near so nearer limbs cover
farther ones, and the figure's shadow on the floor.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from synthesis.camera import Camera
from synthesis.render.painter import ONE, Painter, bgr, check_camera
from synthesis.render.style import RenderStyle

__all__ = ["check_stick", "stick_frames", "stick_regions"]


def stick_frames(
    positions: np.ndarray,
    parents: np.ndarray,
    camera: Camera,
    *,
    style: RenderStyle = RenderStyle(),
    head: int | None = None,
    reuse: bool = False,
) -> Iterator[np.ndarray]:
    """Yield stick-figure frames, one per frame of ``positions``.

    Parameters
    ----------
    positions : float array of shape (F, J, 3), file unit
        World joint positions, already at the video rate.
    parents : int array of shape (J,)
        Parent of each joint, -1 for a root; a bone is drawn from each joint to its parent.
    camera : Camera
        Of the same size as ``style``.
    style : RenderStyle
    head : int, optional
        Index of the head joint, drawn as a larger dot.
    reuse : bool
        Yield the same array every time, overwritten by the next frame: for a consumer
        that is done with each frame before asking for the next (as
        :func:`synthesis.encode.write_video` is); it saves an allocation per frame.

    Yields
    ------
    uint8 array of shape (style.height, style.width, 3), BGR
    """
    positions, parents = check_stick(positions, parents)
    check_camera(camera, style)
    if head is not None and not 0 <= head < len(parents):
        raise ValueError(f"`head` must be a joint index in [0, {len(parents)}), got {head!r}")
    painter = Painter(camera, style)
    canvas, small = painter.canvases(reuse)
    child = np.flatnonzero(parents >= 0)
    parent = parents[child]
    pixels, scale = painter.project(positions)
    shadow_px, _ = painter.project(painter.on_floor(positions))
    pixels, shadow_px = pixels.tolist(), shadow_px.tolist()  # cv2 wants Python ints
    bone_bgr, joint_bgr, shadow_bgr = (
        bgr(c) for c in (style.bone_color, style.joint_color, style.shadow_color)
    )
    bone_scale = 0.5 * (scale[:, child] + scale[:, parent])
    # Far-to-near (small scale = far), so nearer bones and joints cover farther ones.
    bone_order = np.argsort(bone_scale, axis=1, kind="stable").tolist()
    joint_order = np.argsort(scale, axis=1, kind="stable").tolist()
    radii = np.full(len(parents), style.joint_px)
    if head is not None:
        radii[head] = style.head_px
    bone_width = (style.bone_px * bone_scale).tolist()
    joint_radius = (radii * scale).tolist()
    child, parent = child.tolist(), parent.tolist()
    for f in range(positions.shape[0]):
        img = painter.blank(canvas)
        px, shadow = pixels[f], shadow_px[f]
        if style.shadows:
            for c, p in zip(child, parent, strict=True):
                painter.line(img, shadow[c], shadow[p], style.bone_px * 1.3, shadow_bgr)
        for b in bone_order[f]:
            painter.line(img, px[child[b]], px[parent[b]], bone_width[f][b], bone_bgr)
        for j in joint_order[f]:
            painter.dot(img, px[j], joint_radius[f][j], joint_bgr)
        yield painter.finish(img, small)


def stick_regions(
    positions: np.ndarray,
    parents: np.ndarray,
    camera: Camera,
    *,
    style: RenderStyle = RenderStyle(),
    head: int | None = None,
) -> np.ndarray:
    """The box of each :func:`stick_frames` frame outside which it is the bare stage.

    For :func:`synthesis.encode.write_video`'s ``regions``: the colour conversion of a
    frame then covers the figure and its shadow, about a fifth of a 640x480 frame.

    Parameters
    ----------
    positions, parents, camera, style, head
        As for :func:`stick_frames`.

    Returns
    -------
    int array of shape (F, 4), pixels
        Top, bottom, left, right (half-open, clipped to the image): the projected joints
        and shadow joints, widened by the thickest line's half width or the largest dot's
        radius, plus 2 drawing pixels of anti-aliasing and one output pixel of the
        supersampling filter.
    """
    positions, parents = check_stick(positions, parents)
    check_camera(camera, style)
    painter = Painter(camera, style)
    ss = style.supersample
    pixels, scale = painter.project(positions)
    radii = np.full(len(parents), style.joint_px)
    if head is not None:
        radii[head] = style.head_px
    # What stick_frames draws, in drawing pixels: lines of whole-pixel thickness (at
    # least 1) and dots of radius at least one pixel.
    thickest = np.max(np.round(style.bone_px * scale * ss), initial=1.0)  # bone scale <= max joint's
    points = [pixels]
    if style.shadows:
        points.append(painter.project(painter.on_floor(positions))[0])
        thickest = max(thickest, round(style.bone_px * 1.3 * ss))
    largest_dot = max(1.0, float(np.max(radii * scale)) * ss)
    margin = (max(thickest / 2.0, largest_dot) + 2.0) / ss + 1.0
    xy = np.concatenate(points, axis=1) / (ONE * ss)  # (F, K, 2) output pixels, x then y
    low = np.floor(xy.min(axis=1) - margin)
    high = np.ceil(xy.max(axis=1) + margin) + 1
    boxes = np.stack([low[:, 1], high[:, 1], low[:, 0], high[:, 0]], axis=1)
    limits = np.array([style.height, style.height, style.width, style.width])
    return np.clip(boxes, 0, limits).astype(np.int64)


def check_stick(positions: np.ndarray, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[0] < 1:
        raise ValueError(f"`positions` must have shape (F, J, 3), got {positions.shape}")
    if not np.all(np.isfinite(positions)):
        raise ValueError("`positions` contains NaN or infinite values")
    parents_arr = np.asarray(parents)
    if parents_arr.shape != (positions.shape[1],) or not np.issubdtype(parents_arr.dtype, np.integer):
        raise ValueError(
            f"`parents` must be an integer array of shape ({positions.shape[1]},), "
            f"got {parents_arr.dtype} {parents_arr.shape}"
        )
    if (
        np.any(parents_arr < -1)
        or np.any(parents_arr >= positions.shape[1])
        or np.any(parents_arr == np.arange(len(parents_arr)))
    ):
        raise ValueError("`parents` must hold joint indices or -1 (root), never the joint itself")
    return positions, parents_arr.astype(np.int64)
