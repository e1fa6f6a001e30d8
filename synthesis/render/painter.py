"""The stage and the drawing primitives both representations share.

:class:`Painter` projects world points through the :class:`~synthesis.camera.Camera` to
fixed-point pixels (OpenCV's anti-aliased primitives with 4 bits of sub-pixel precision,
``shift=4``, so slow movements do not jump from pixel to pixel), scales sizes with depth,
and draws the floor disc and its grid once per clip (with a single static perspective
view, the floor and the shadows are what make depth readable). Supersampling draws at a
multiple of the size and shrinks with an area filter.
"""

from __future__ import annotations

import cv2
import numpy as np

from synthesis.camera import Camera
from synthesis.render.style import RGB, RenderStyle

__all__ = ["ONE", "Painter", "bgr", "check_camera"]

_SHIFT = 4  # sub-pixel bits for cv2 drawing
_ONE = ONE = 1 << _SHIFT  # a pixel in the fixed-point coordinates of Painter.project


class Painter:
    """Projection, floor and drawing primitives shared by both representations."""

    def __init__(self, camera: Camera, style: RenderStyle) -> None:
        self.camera, self.style, self.ss = camera, style, style.supersample
        self.reference_depth = float(camera.to_camera(camera.target)[2])
        self.background = self._floor_layer()

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fixed-point pixels (..., 2) at the drawing resolution, and size scale (...)."""
        pixels, depth = self.camera.project(points)
        if np.any(depth <= 0):
            raise ValueError("some points lie behind the camera: the camera does not frame this motion")
        # Perspective size cue, clipped so a point near the lens does not fill the image.
        scale = np.clip(self.reference_depth / depth, 0.4, 2.5)
        return _fixed(pixels * self.ss), scale

    def on_floor(self, points: np.ndarray) -> np.ndarray:
        up = self.camera.up
        return points - ((points @ up) - self.camera.floor)[..., None] * up

    def blank(self, out: np.ndarray | None = None) -> np.ndarray:
        """The stage without a figure: a new array, or ``out`` overwritten (see :meth:`canvases`)."""
        if out is None:
            return self.background.copy()
        np.copyto(out, self.background)
        return out

    def finish(self, img: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The drawn image at the output size (``out``, if given, receives a supersampled one)."""
        if self.ss == 1:
            return img
        size = (self.style.width, self.style.height)
        return cv2.resize(img, size, dst=out, interpolation=cv2.INTER_AREA)

    def canvases(self, reuse: bool) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Buffers for :meth:`blank` and :meth:`finish`, or (None, None) for new arrays per frame.

        Reused buffers save a 0.9 MB allocation and its first-touch page faults per frame
        (at 640x480 they cost more than drawing the figure), for a consumer that is done
        with each frame before it asks for the next.
        """
        if not reuse:
            return None, None
        small = None if self.ss == 1 else np.empty((self.style.height, self.style.width, 3), np.uint8)
        return self.background.copy(), small

    def line(self, img: np.ndarray, a: list, b: list, width: float, color: tuple) -> None:
        thickness = max(1, round(width * self.ss))
        cv2.line(img, a, b, color, thickness, cv2.LINE_AA, _SHIFT)

    def dot(self, img: np.ndarray, centre: list, radius: float, color: tuple) -> None:
        r = max(_ONE, round(radius * self.ss * _ONE))
        cv2.circle(img, centre, r, color, -1, cv2.LINE_AA, _SHIFT)

    def _floor_layer(self) -> np.ndarray:
        style, cam, ss = self.style, self.camera, self.ss
        img = np.empty((style.height * ss, style.width * ss, 3), dtype=np.uint8)
        img[:] = bgr(style.background)
        if not style.floor:
            return img
        # A disc as wide as the picture at the clip centre's depth, with a grid of a round
        # spacing (1, 2 or 5 times a power of ten in the file unit): a bounded stage whose
        # perspective foreshortening shows the ground's orientation.
        radius = 0.5 * style.width * self.reference_depth / cam.focal_px
        centre = cam.target - ((cam.target @ cam.up) - cam.floor) * cam.up
        e1, e2 = _ground_axes(cam.up)
        angle = np.linspace(0.0, 2.0 * np.pi, 97)
        rim = centre + radius * (np.cos(angle)[:, None] * e1 + np.sin(angle)[:, None] * e2)
        spacing = _round_spacing(radius / 3.0)
        lines = []
        for axis, other in ((e1, e2), (e2, e1)):
            c0 = centre @ axis
            ks = np.arange(np.ceil((c0 - radius) / spacing), np.floor((c0 + radius) / spacing) + 1)
            for c in ks * spacing - c0:  # lines at multiples of the spacing: fixed in the world
                if abs(c) < radius:
                    half = np.sqrt(radius**2 - c**2)
                    mid = centre + c * axis
                    lines.append((mid - half * other, mid + half * other))
        rim_px, rim_depth = cam.project(rim)
        if np.any(rim_depth <= 0):
            return img  # camera inside the stage: no meaningful floor to draw
        cv2.fillPoly(img, [_fixed(rim_px * ss)], bgr(style.floor_color), cv2.LINE_AA, _SHIFT)
        grid = bgr(style.grid_color)
        for a, b in lines:
            (pa, pb), _ = cam.project(np.stack([a, b]))
            cv2.line(
                img, _fixed(pa * ss).tolist(), _fixed(pb * ss).tolist(), grid, max(1, ss), cv2.LINE_AA, _SHIFT
            )
        cv2.polylines(img, [_fixed(rim_px * ss)], True, grid, max(1, ss), cv2.LINE_AA, _SHIFT)
        return img


def _ground_axes(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two world axes spanning the ground plane (the grid follows the world axes)."""
    axes = np.eye(3)[np.argsort(np.abs(up))[:2]]
    e1 = axes[0] - axes[0] @ up * up
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(up, e1)


def _round_spacing(target: float) -> float:
    power = 10.0 ** np.floor(np.log10(target))
    return float(power * min((1, 2, 5, 10), key=lambda m: abs(np.log(m * power / target))))


def _fixed(points: np.ndarray) -> np.ndarray:
    """Pixel coordinates as int32 with ``_SHIFT`` fractional bits (cv2's sub-pixel form)."""
    return np.round(np.asarray(points) * _ONE).astype(np.int32)


def bgr(rgb: RGB) -> tuple[int, int, int]:
    return (rgb[2], rgb[1], rgb[0])


def check_camera(camera: Camera, style: RenderStyle) -> None:
    if not isinstance(camera, Camera):
        raise TypeError(f"`camera` must be a Camera, got {type(camera).__name__}")
    if (camera.width, camera.height) != (style.width, style.height):
        raise ValueError(
            f"the camera is {camera.width}x{camera.height} but the style is {style.width}x{style.height}"
        )
