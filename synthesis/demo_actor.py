"""The demo actor: a procedural, expressive "motion capture database" the product ships.

Kinopsis cannot ship real motion capture, so this module generates its own: one actor
(``"demo"``) on a documented 21-joint skeleton (:func:`demo_skeleton`, described in
:mod:`synthesis.demo.skeleton`: cm, Y up, facing +Z, T-pose rest, every rotation in YXZ
order), at 200 frames/s, performing the four movement categories of :data:`ACTIONS`
(``walk``, ``wave``, ``bow`` and ``pick`` = pick-and-place) in the five emotional states of
Carreno-Medrano, Gibet & Marteau (2018), :data:`EMOTIONS`, several repetitions each.

Emotion shows in the kinematics the way the literature describes it (Montepare et al.
1987; Wallbott 1998; Roether et al. 2009; Gross, Crane & Fredrickson 2012; Carreno-Medrano
et al. 2018; each cue and its source in :mod:`synthesis.demo.emotions`), relative to
``neutral``:

============  =====  =========  =============  ==================  ========================
emotion       tempo  amplitude  expansiveness  head / trunk        quality
============  =====  =========  =============  ==================  ========================
happiness     1.25   1.35       +12 deg arms   up -8 / back -6     smooth, upright
relaxedness   0.80   1.00       +5 deg         up -6 / back -4     smoothest, dropped
                                                                   shoulders, loose elbows
sadness       0.72   0.60       -6 deg         down +20 / +14      smooth, rounded shoulders
stress        1.30   0.85       -9 deg         +4 / +5             tremor 8-12 Hz, irregular
                                                                   timing, raised shoulders,
                                                                   bent elbows
============  =====  =========  =============  ==================  ========================

Repetitions differ by a per-clip random stream: tempo, amplitude, duration and reach
targets vary by a few per cent, each joint drifts slowly (about half a degree), gait and
wave phases start anywhere. Clips last 4 to 8 s. Feet stay on the floor: the root height
keeps the lowest sole point at ``y = 0`` (within a few mm) and the stance foot of the walk
is locked (median slide under 1 cm/s) (:mod:`synthesis.demo.grounding`). The walk's legs and
arms swing in the sagittal plane with the ankles about 13 cm apart, the bow is a 50-70
degree flexion at the hips, the pick reaches down to an object on the floor
(:mod:`synthesis.motion_features` measures all three). Every posture lies
inside the IK's joint limits (``synthesis/data/joint_limits.json``), knees bending in
their hinge plane only. :mod:`synthesis.demo.measures` measures the emotion in a clip.

Every curve is an array expression over all frames (no per-frame loop); the whole database
(60 clips) takes a few seconds. Written by hand because no library generates expressive
procedural motion; it uses scipy for splines, filtering and nothing else.
"""

from __future__ import annotations

import csv
import pathlib

import numpy as np

from synthesis.bvh import write_bvh
from synthesis.demo.actions import ACTIONS, LOCOMOTION, clip_duration, generate_angles
from synthesis.demo.cast import ACTOR, ACTORS
from synthesis.demo.emotions import EMOTIONS, STYLES, EmotionStyle
from synthesis.demo.grounding import grounded_motion
from synthesis.demo.skeleton import demo_skeleton
from synthesis.skeleton import Motion, Skeleton

__all__ = [
    "ACTIONS",
    "ACTOR",
    "ACTORS",
    "DEMO_ACTOR_VERSION",
    "EMOTIONS",
    "METADATA_COLUMNS",
    "demo_skeleton",
    "generate_clip",
    "write_demo_database",
]

# Bumped whenever the generated motion changes, so that stored copies of the database (e.g.
# the platform's seeded "demo actor" folder) can tell they are stale. 2: sagittal gait with
# a step width, hip bow, pick from the floor, relaxedness set apart (issue 11).
DEMO_ACTOR_VERSION = "2"
METADATA_COLUMNS = ("file", "actor", "emotion", "action", "repetition", "fps", "n_frames", "duration_s")
_MIN_DURATION, _MAX_DURATION = 4.0, 8.0  # seconds


def _check_clip(action: str, emotion: str, repetition: int, fps: float) -> None:
    if action not in ACTIONS:
        raise ValueError(f"`action` must be one of {ACTIONS}, got {action!r}")
    if emotion not in EMOTIONS:
        raise ValueError(f"`emotion` must be one of {EMOTIONS}, got {emotion!r}")
    if isinstance(repetition, bool) or not isinstance(repetition, int | np.integer) or repetition < 0:
        raise ValueError(f"`repetition` must be a non-negative integer, got {repetition!r}")
    if not (isinstance(fps, int | float) and np.isfinite(fps) and 10.0 <= fps <= 1000.0):
        raise ValueError(f"`fps` must be a number between 10 and 1000, got {fps!r}")


def _clip_rng(
    rng: np.random.Generator | int | None, action: str, emotion: str, repetition: int
) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is not None and (isinstance(rng, bool) or not isinstance(rng, int | np.integer) or rng < 0):
        raise ValueError(f"`rng` must be a numpy Generator, a non-negative int or None, got {rng!r}")
    # One independent stream per clip: the seed plus the clip's identity.
    key = (ACTIONS.index(action), EMOTIONS.index(emotion), int(repetition))
    return np.random.default_rng(np.random.SeedSequence(rng, spawn_key=key))


def _varied(style: EmotionStyle, rng: np.random.Generator) -> EmotionStyle:
    """The same emotion as performed once: tempo and amplitude vary by a few per cent."""
    return EmotionStyle(
        **{
            **style.__dict__,
            "tempo": style.tempo * rng.normal(1.0, 0.03),
            "amplitude": style.amplitude * rng.normal(1.0, 0.04),
        }
    )


def _scaled(motion: Motion, factor: float) -> Motion:
    """The same motion on a skeleton ``factor`` times the size (rotations unchanged)."""
    sk = motion.skeleton
    skeleton = Skeleton(
        sk.names,
        sk.parents,
        sk.offsets * factor,
        sk.channels,
        tuple(None if e is None else e * factor for e in sk.end_sites),
    )
    values = motion.values.copy()
    starts = sk.channel_offsets()
    for j, channels in enumerate(sk.channels):
        for c, name in enumerate(channels):
            if name.endswith("position"):
                values[:, starts[j] + c] *= factor
    return Motion(skeleton, motion.frame_time, values)


def generate_clip(
    action: str,
    emotion: str,
    *,
    repetition: int = 0,
    rng: np.random.Generator | int | None = None,
    fps: float = 200.0,
    actor: str = ACTOR,
) -> Motion:
    """Generate one clip of the demo actor.

    Parameters
    ----------
    action : str
        One of :data:`ACTIONS`.
    emotion : str
        One of :data:`EMOTIONS`.
    repetition : int
        Which performance: with an int or None ``rng`` it selects an independent random
        stream, so repetitions of the same seed differ but are reproducible.
    rng : numpy.random.Generator, int or None
        A Generator is used as is (``repetition`` then only documents the call); an int
        seeds a stream keyed by ``(action, emotion, repetition)``; None draws fresh entropy.
    fps : float, frames per second
        Sampling rate (200 by default, as the paper's recordings).
    actor : str
        One of :data:`ACTORS`: each has its own body scale and random stream.

    Returns
    -------
    Motion
        On :func:`demo_skeleton`, 4 to 8 seconds, positions in cm, rotations in degrees.

    Examples
    --------
    >>> clip = generate_clip("wave", "happiness", rng=0)
    >>> clip.fps, 4.0 <= clip.duration <= 8.0
    (200.0, True)
    """
    _check_clip(action, emotion, repetition, fps)
    if actor not in ACTORS:
        raise ValueError(f"`actor` must be one of {tuple(ACTORS)}, got {actor!r}")
    if actor != ACTOR and isinstance(rng, int | np.integer):
        rng = int(rng) + 1_000_003 * list(ACTORS).index(actor)
    gen = _clip_rng(rng, action, emotion, repetition)
    style = _varied(STYLES[emotion], gen)
    duration = clip_duration(action, style) * gen.normal(1.0, 0.02)
    n_frames = int(round(np.clip(duration, _MIN_DURATION, _MAX_DURATION) * fps))
    t = np.arange(n_frames) / fps
    angles = generate_angles(action, style, t, fps, gen)
    motion = grounded_motion(angles, fps, locomotion=action in LOCOMOTION)
    return motion if ACTORS[actor] == 1.0 else _scaled(motion, ACTORS[actor])


def _check_database(repetitions: int, seed: int) -> None:
    if isinstance(repetitions, bool) or not isinstance(repetitions, int | np.integer) or repetitions < 1:
        raise ValueError(f"`repetitions` must be a positive integer, got {repetitions!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"`seed` must be a non-negative integer, got {seed!r}")


def write_demo_database(
    outdir: str | pathlib.Path,
    *,
    repetitions: int = 3,
    seed: int = 0,
    fps: float = 200.0,
    actors: tuple[str, ...] = (ACTOR,),
) -> pathlib.Path:
    """Write every clip of the demo database as BVH plus ``metadata.csv``.

    Files are ``OUTDIR/demo_<action>_<emotion>_<rep:02d>.bvh``; the CSV has one row per
    file with the columns of :data:`METADATA_COLUMNS` (``file`` is the name inside
    ``outdir``). The same seed gives byte-identical files.

    Parameters
    ----------
    outdir : path
        Created if missing; existing files of the same names are overwritten.
    repetitions : int
        Performances per (action, emotion) pair.
    seed : int
        Seed of the whole database.
    fps : float, frames per second
    actors : tuple of str
        Which of :data:`ACTORS` perform (file names start with the actor).

    Returns
    -------
    pathlib.Path
        The path of ``metadata.csv``.
    """
    _check_database(repetitions, seed)
    _check_clip(ACTIONS[0], EMOTIONS[0], 0, fps)
    outdir = pathlib.Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    unknown = [a for a in actors if a not in ACTORS]
    if not actors or unknown:
        raise ValueError(f"`actors` must be a non-empty tuple of {tuple(ACTORS)}, got {actors!r}")
    rows = []
    for actor in actors:
        for action in ACTIONS:
            for emotion in EMOTIONS:
                for rep in range(repetitions):
                    clip = generate_clip(action, emotion, repetition=rep, rng=seed, fps=fps, actor=actor)
                    name = f"{actor}_{action}_{emotion}_{rep:02d}.bvh"
                    write_bvh(clip, outdir / name)
                    rows.append(
                        (name, actor, emotion, action, rep, f"{fps:g}", clip.n_frames, f"{clip.duration:.4f}")
                    )
    metadata = outdir / "metadata.csv"
    with metadata.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(METADATA_COLUMNS)
        writer.writerows(rows)
    return metadata
