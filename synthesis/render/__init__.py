"""Draw stimulus clips: a stick figure or end-effector points with fading trails.

The two representations of Carreno-Medrano et al. 2018, section 7.1.1:

* **stick** - the full body as bones (lines between each joint and its parent) and joints
  (dots), the head as a larger dot;
* **points** - only the end effectors the paper's trajectories describe (head, hands,
  elbows, feet, pelvis) as dots, each followed by the trace of its recent trajectory, which
  fades out over ``RenderStyle.trail_seconds``.

Both stand on a floor disc with a grid and receive a soft shadow (their vertical projection
on the floor): with a single static perspective view these are what make depth readable.
Sizes shrink with depth, and bones are drawn far-to-near so nearer limbs cover farther ones.

Motion is first resampled from the capture rate to the video rate by linear interpolation
at the video frame times ``t_k = k / video_fps``, ``k < round(duration * video_fps)``, so a
10 s capture gives a 10 s clip whatever the capture rate (:func:`resample_to_video`).

Drawing uses OpenCV's anti-aliased primitives with 4 bits of sub-pixel precision
(``shift=4``) so slow movements do not jump from pixel to pixel; the static floor is drawn
once per clip. The frames stream to :func:`synthesis.encode.write_video` one at a time.

Inputs are plain arrays (:func:`render_stick`: joint positions and parents;
:func:`render_points`: named or stacked point trajectories). :func:`figure_from_motion`
bridges from a :class:`~synthesis.skeleton.Motion`: forward kinematics
(:mod:`synthesis.kinematics`) for the world positions, the chain map
(:mod:`synthesis.mapping`) for the body (the pelvis and its descendants: a ground-level
root joint above the pelvis is not drawn) and for the end effectors and the facing
direction. :func:`fit_figure_framing` gives a study its one :class:`Framing`; both
representations of a clip are framed on the whole body, so they match.

Colours are RGB triples (0-255), as in CSS; OpenCV's BGR stays inside the drawing code.

The package, by concern: :mod:`~synthesis.render.style` (:class:`RenderStyle`),
:mod:`~synthesis.render.painter` (projection, floor, primitives),
:mod:`~synthesis.render.stick` and :mod:`~synthesis.render.points` (the two
representations, frame by frame), :mod:`~synthesis.render.figure` (a motion as the
renderer draws it, and a study's framing), :mod:`~synthesis.render.video` (clips to
video files). Everything public is importable from ``synthesis.render``.
"""

from synthesis.render.figure import EFFECTOR_ROLES, Figure, figure_from_motion, fit_figure_framing, in_place
from synthesis.render.points import as_point_array, points_frames
from synthesis.render.stick import stick_frames, stick_regions
from synthesis.render.style import RenderStyle
from synthesis.render.video import (
    REPRESENTATIONS,
    render_motion,
    render_points,
    render_stick,
    resample_to_video,
)

__all__ = [
    "EFFECTOR_ROLES",
    "REPRESENTATIONS",
    "Figure",
    "RenderStyle",
    "as_point_array",
    "figure_from_motion",
    "fit_figure_framing",
    "in_place",
    "points_frames",
    "render_motion",
    "render_points",
    "render_stick",
    "resample_to_video",
    "stick_frames",
    "stick_regions",
]
