"""From a motion-capture file to a study clip: the steps the stimulus pipeline composes.

The platform's Celery tasks call these with paths and JSON-ready parameters; each step is
a thin composition of the library (BVH reading, IK reconstruction, LGB re-sampling,
rendering, the expressiveness measure), so the web app never reaches into numerical code
and the same steps can be run from a notebook.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from synthesis.bvh import read_bvh
from synthesis.camera import Framing
from synthesis.encode import probe_video
from synthesis.expressiveness import energy_ratios, expressiveness_scores, motion_features
from synthesis.render import (
    Figure,
    RenderStyle,
    figure_from_motion,
    fit_figure_framing,
    in_place,
    render_motion,
)
from synthesis.skeleton import Motion

__all__ = [
    "RESAMPLE_VERSION",
    "SOURCES",
    "in_place",
    "load",
    "source_motion",
    "framing_for",
    "render",
    "render_clip",
    "probe",
    "features",
    "observed_features",
    "score",
    "resample_candidates",
]

RESAMPLE_VERSION = "7"  # bump when the re-sampling changes, so keyed outputs are regenerated
SOURCES = ("mocap", "ik", "resampled")


def load(path: str | os.PathLike) -> Motion:
    """Read a BVH file."""
    return read_bvh(path)


def source_motion(motion: Motion, source: str) -> Motion:
    """Return the motion a clip of ``source`` shows: the capture, or its IK reconstruction."""
    if source == "mocap" or source == "resampled":
        return motion
    if source == "ik":
        from synthesis.ik import reconstruct

        return reconstruct(motion)[0]
    raise ValueError(f"`source` must be one of {SOURCES}, got {source!r}")


def _style(size: Sequence[int]) -> RenderStyle:
    width, height = (int(v) for v in size)
    return dataclasses.replace(RenderStyle(), width=width, height=height)


def _figure(motion: Motion) -> Figure:
    return in_place(figure_from_motion(motion))


def framing_for(motions: Iterable[Motion], *, style: str = "stick", size: Sequence[int] = (640, 480)) -> dict:
    """Return the one framing (as a JSON-ready dict) that fits every motion at one scale.

    ``style`` is accepted for symmetry: both representations are framed on the whole body,
    so a clip looks the same size as a stick figure and as points.
    """
    figures = [_figure(m) for m in motions]
    if not figures:
        raise ValueError("`motions` is empty")
    return dataclasses.asdict(fit_figure_framing(figures, style=_style(size)))


def render(
    motion: Motion,
    out: str | os.PathLike,
    *,
    style: str = "stick",
    framing: Mapping | None = None,
    size: Sequence[int] = (640, 480),
    poster: str | os.PathLike | None = None,
    mp4: str | bool = "auto",
    webm_codec: str = "vp9",
) -> dict:
    """Render ``motion`` to ``out`` (.webm, atomically) with a poster; return the renditions.

    Returns ``{kind: path}`` (``"mp4"`` and ``"webm"``); :func:`render_clip` returns the
    same files with their codecs, sizes and checksums.
    """
    result = _render(
        motion, out, style=style, framing=framing, size=size, poster=poster, mp4=mp4, webm_codec=webm_codec
    )
    return {kind: str(path) for kind, path in result.renditions.items()}


def render_clip(
    motion: Motion,
    out: str | os.PathLike,
    *,
    style: str = "stick",
    framing: Mapping | None = None,
    size: Sequence[int] = (640, 480),
    poster: str | os.PathLike | None = None,
    mp4: str | bool = "auto",
    webm_codec: str = "vp9",
) -> dict:
    """Render one clip to an MP4 (H.264) and a WebM (``out``) and describe both, JSON-ready.

    One call per clip, so a task per clip can fan the renders of a study out over workers.
    ``out`` names the WebM (``.webm``); the MP4 is written beside it (``.mp4``), each one
    atomically and read back before it gets its final name.

    Returns
    -------
    dict
        ``renditions``: a list, MP4 first (the order of the ``<source>`` elements), of
        ``{"kind", "path", "codec", "mime_type", "size_bytes", "sha256", "width",
        "height", "fps", "n_frames", "duration_s"}``; ``poster``: its path or None.
    """
    result = _render(
        motion, out, style=style, framing=framing, size=size, poster=poster, mp4=mp4, webm_codec=webm_codec
    )
    renditions = []
    for rendition in result.files.values():
        entry = {
            "kind": rendition.kind,
            "path": str(rendition.path),
            "codec": rendition.codec,
            "mime_type": rendition.mime_type,
            "size_bytes": rendition.size_bytes,
            "sha256": rendition.sha256,
        }
        entry.update(dataclasses.asdict(rendition.info))
        renditions.append(entry)
    return {"renditions": renditions, "poster": None if result.poster is None else str(result.poster)}


def _render(
    motion: Motion,
    out: str | os.PathLike,
    *,
    style: str,
    framing: Mapping | None,
    size: Sequence[int],
    poster: str | os.PathLike | None,
    mp4: str | bool,
    webm_codec: str,
):
    camera = Framing(**framing) if framing else None
    return render_motion(
        _figure(motion),
        Path(out),
        representation=style,
        camera=camera,
        style=_style(size),
        poster=poster,
        mp4=mp4,
        webm_codec=webm_codec,
    )


def probe(path: str | os.PathLike) -> dict:
    """Return width, height, fps, n_frames and duration_s of a video file."""
    return dataclasses.asdict(probe_video(path))


def _points(motion: Motion) -> dict[str, np.ndarray]:
    figure = figure_from_motion(motion)
    eff = figure.effectors
    return {
        "pelvis": eff["pelvis"],
        "head": eff["head"],
        "hand_l": eff["hand_l"],
        "hand_r": eff["hand_r"],
        "foot_l": eff["ankle_l"],
        "foot_r": eff["ankle_r"],
    }


def features(motion: Motion) -> np.ndarray:
    """Expressiveness features of a motion (see :mod:`synthesis.expressiveness`)."""
    return motion_features(_points(motion), frame_time=motion.frame_time)


def observed_features(labelled: Iterable[tuple[str, str | os.PathLike]]) -> dict[str, np.ndarray]:
    """Features of observed recordings, grouped by emotion: ``{emotion: (m, d) array}``."""
    grouped: dict[str, list[np.ndarray]] = {}
    for emotion, path in labelled:
        grouped.setdefault(emotion, []).append(features(load(path)))
    return {e: np.array(v) for e, v in grouped.items()}


def score(candidate_features: np.ndarray, observed: Mapping[str, np.ndarray], *, emotion: str) -> np.ndarray:
    """Expressiveness scores of candidates of ``emotion`` (higher: more typical)."""
    return expressiveness_scores(candidate_features, observed, emotion=emotion)


def energy(
    candidate_features: np.ndarray,
    observed: Mapping[str, np.ndarray],
    *,
    emotion: str,
    durations: Mapping[str, np.ndarray] | None = None,
) -> np.ndarray:
    """Motion energy of candidates relative to their emotion's capture (1: its time average)."""
    return energy_ratios(candidate_features, observed, emotion=emotion, durations=durations)


def resample_candidates(
    paths: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    *,
    n_frames: int,
    seed: int,
    n_candidates: int = 8,
    seconds: float = 8.0,
    video_fps: float = 30.0,
    lowpass_hz: float | None = 6.0,
) -> dict:
    """Re-sample one emotion into a long sequence and write candidate segments as BVH.

    The four LGB processes generate ``n_frames`` frames of new trajectories (section
    5.2.1; 30,000 in the paper); ``n_candidates`` windows of ``seconds`` are cut from them
    at regular intervals, subsampled to about the video rate, and only those go through IK:
    the clips show nothing else, and IK is the costly step. ``lowpass_hz`` smooths the
    generated targets (not in the paper: each LGB step may jump to another grid cell,
    which shows as jitter; see :func:`synthesis.resample.resample_trajectories`).

    Returns
    -------
    dict
        ``candidates``: list of ``{"file", "start_frame", "n_frames", "features"}`` (file
        names inside ``out_dir``; frames of the long sequence), and ``report``: the LGB
        fidelity and novelty figures of each process.
    """
    from synthesis.bvh import write_bvh
    from synthesis.mapping import detect_chain_map
    from synthesis.resample import (
        emotion_trajectories,
        ik_options_like,
        resample_trajectories,
        solve_ik_like,
        window_trajectories,
    )

    motions = [load(p) for p in paths]
    if not motions:
        raise ValueError("`paths` is empty")
    chain_maps = [detect_chain_map(m.skeleton) for m in motions]
    inputs = emotion_trajectories(motions, chain_maps=chain_maps)
    fps = inputs[0].fps
    lowpass = lowpass_hz if lowpass_hz is not None and lowpass_hz < fps / 2 else None
    resampled = resample_trajectories(inputs, int(n_frames), rng=int(seed), lowpass_hz=lowpass)
    long = resampled.trajectories
    length = min(int(round(seconds * fps)), long.n_frames)
    step = max(1, int(round(fps / video_fps)))
    starts = np.linspace(0, long.n_frames - length, max(1, int(n_candidates))).astype(int)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    candidates = []
    prepared = ik_options_like(motions[0], chain_maps[0], motions)  # once for every window
    for i, start in enumerate(starts):
        window = window_trajectories(long, int(start), length, step=step)
        motion = solve_ik_like(window, motions[0], chain_maps[0], prepared=prepared).motion
        name = f"candidate-{i:02d}.bvh"
        write_bvh(motion, out_dir / name)
        candidates.append(
            {
                "file": name,
                "start_frame": int(start),
                "n_frames": length,
                "features": features(motion).tolist(),
            }
        )
    return {"candidates": candidates, "report": _json_ready(resampled.report(inputs))}


def _json_ready(value):
    """Turn numpy scalars and arrays inside a report into plain JSON values."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
