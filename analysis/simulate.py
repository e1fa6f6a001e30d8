"""A generative model of crowd raters, to validate the analysis on data with known truth.

The model (all random choices from one :class:`numpy.random.Generator`):

* **Clips.** Each emotion has ``clips_per_emotion`` clips; clip ``c`` has a perceivability
  offset ``b_c ~ N(0, clip_sd)`` on the logit scale (some clips are easier to read).
* **Diligent raters.** Rater ``r`` has a diligence ``d_r ~ N(0, diligence_sd)`` (logit) and
  rating biases ``u_r, v_r ~ N(0, rating_bias_sd)``. On a presentation of clip ``c`` of emotion
  ``e`` to a rater of group ``g``, the rater *perceives* the intended emotion with probability
  ``sigmoid(base_logit + b_c + d_r + effect["accuracy"][(g, e)])`` and then answers it;
  otherwise they answer one of the other emotions, uniformly. Valence and arousal are the
  answered emotion's profile (:data:`EMOTION_PROFILES`, Russell's circumplex) plus the rater's
  bias, the planted shift ``effect["valence"][(g, e)]`` (resp. arousal) and ``N(0,
  rating_sd)`` noise, rounded and clipped to 1..7.
* **Random clickers.** A share ``random_clicker_share`` of the raters answer every trial with
  a uniformly random emotion and uniformly random ratings, faster, and often without watching
  to the end.

So, with ``effect=None``, the groups differ in nothing (the null for the group effect and the
interaction) while the emotions do (the clips differ). The same per-response model is exposed
as :func:`answer` for the crowd simulator that answers the platform over HTTP.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from analysis.io import RATING_RANGE, REQUIRED_COLUMNS

__all__ = [
    "EMOTION_PROFILES",
    "CrowdModel",
    "Rater",
    "SimulatedStudy",
    "Trial",
    "answer",
    "crowd_model",
    "rater_draw",
    "simulate_responses",
]

#: Mean (valence, arousal) on 1..7 of each emotion, after the circumplex of Russell (1980);
#: an emotion not listed gets the neutral profile (4, 4).
EMOTION_PROFILES: dict[str, tuple[float, float]] = {
    "joy": (6.0, 5.5),
    "happiness": (6.0, 5.5),
    "anger": (2.0, 6.0),
    "fear": (2.0, 5.5),
    "sadness": (2.0, 2.0),
    "pride": (5.5, 4.5),
    "relief": (5.0, 2.5),
    "shame": (2.5, 3.5),
    "surprise": (4.5, 6.0),
    "disgust": (2.0, 4.5),
    "neutral": (4.0, 3.0),
}
_NEUTRAL = (4.0, 4.0)
_EFFECT_KEYS = ("accuracy", "valence", "arousal")


@dataclass(frozen=True)
class Trial:
    """What a rater sees on one presentation.

    Attributes
    ----------
    clip, intended_emotion : str
        The clip and the emotion it was made to express.
    labels : tuple of str
        The emotions offered by the forced choice.
    logit : float
        ``base_logit + b_c + effect["accuracy"][(group, emotion)]``: how perceivable the clip
        is for the rater's group, before the rater's diligence.
    valence_shift, arousal_shift : float
        Planted rating shifts for the rater's group and this emotion.
    rating_sd : float
        Standard deviation of the rating noise (scale points).
    """

    clip: str
    intended_emotion: str
    labels: tuple[str, ...]
    logit: float
    valence_shift: float = 0.0
    arousal_shift: float = 0.0
    rating_sd: float = 0.8


@dataclass(frozen=True)
class Rater:
    """A simulated participant: random clicker or diligent rater with a diligence (logit)."""

    participant: str
    group: str
    random_clicker: bool
    diligence: float = 0.0
    valence_bias: float = 0.0
    arousal_bias: float = 0.0


@dataclass(frozen=True)
class CrowdModel:
    """Parameters of the generative model (see the module docstring)."""

    labels: tuple[str, ...]
    groups: tuple[str, ...]
    clip_logits: Mapping[str, float]
    clip_emotions: Mapping[str, str]
    base_logit: float = 1.2
    diligence_sd: float = 0.3
    rating_sd: float = 0.8
    rating_bias_sd: float = 0.4
    random_clicker_share: float = 0.1
    effect: Mapping[str, Mapping[tuple[str, str], float]] = field(default_factory=dict)

    def trial(self, clip: str, *, group: str) -> Trial:
        """The :class:`Trial` of ``clip`` for a rater of ``group``."""
        if clip not in self.clip_logits:
            raise ValueError(f"clip: unknown clip {clip!r}")
        emotion = self.clip_emotions[clip]
        key = (group, emotion)
        return Trial(
            clip=clip,
            intended_emotion=emotion,
            labels=self.labels,
            logit=self.base_logit + self.clip_logits[clip] + self.effect.get("accuracy", {}).get(key, 0.0),
            valence_shift=self.effect.get("valence", {}).get(key, 0.0),
            arousal_shift=self.effect.get("arousal", {}).get(key, 0.0),
            rating_sd=self.rating_sd,
        )


@dataclass(frozen=True)
class SimulatedStudy:
    """A simulated export, and the truth behind it."""

    responses: pd.DataFrame
    random_clickers: frozenset[str]
    model: CrowdModel


def crowd_model(
    *,
    labels: Sequence[str],
    groups: Sequence[str],
    clips_per_emotion: int = 2,
    effect: Mapping[str, Mapping[tuple[str, str], float]] | None = None,
    random_clicker_share: float = 0.1,
    clip_sd: float = 0.6,
    rng: np.random.Generator,
    **parameters: float,
) -> CrowdModel:
    """Draw the clips of a :class:`CrowdModel` (other parameters: the dataclass fields)."""
    labels, groups = _check_names(labels, "labels"), _check_names(groups, "groups")
    if not (isinstance(clips_per_emotion, int) and clips_per_emotion >= 1):
        raise ValueError(f"clips_per_emotion must be a positive integer, got {clips_per_emotion!r}")
    if not 0 <= random_clicker_share < 1:
        raise ValueError(f"random_clicker_share must be in [0, 1), got {random_clicker_share!r}")
    effect = _check_effect(effect, labels, groups)
    clips = [f"{e}-{j + 1}" for e in labels for j in range(clips_per_emotion)]
    offsets = rng.normal(0.0, clip_sd, size=len(clips))
    return CrowdModel(
        labels=labels,
        groups=groups,
        clip_logits=dict(zip(clips, offsets.tolist(), strict=True)),
        clip_emotions={c: c.rsplit("-", 1)[0] for c in clips},
        random_clicker_share=random_clicker_share,
        effect=effect,
        **parameters,
    )


def rater_draw(model: CrowdModel, *, participant: str, group: str, rng: np.random.Generator) -> Rater:
    """Draw one rater of ``group``: a random clicker with probability
    ``model.random_clicker_share``, else a diligent rater with random diligence and biases."""
    clicker = bool(rng.random() < model.random_clicker_share)
    dil, vb, ab = rng.normal(0.0, [model.diligence_sd, model.rating_bias_sd, model.rating_bias_sd])
    return Rater(participant, group, clicker, float(dil), float(vb), float(ab))


def answer(trial: Trial, rater: Rater, rng: np.random.Generator) -> dict[str, object]:
    """One response of ``rater`` to ``trial``: ``{"emotion", "valence", "arousal",
    "response_ms", "watched_to_end"}`` (ratings integers in 1..7)."""
    out = _answer_many(
        labels=trial.labels,
        intended=np.array([trial.labels.index(trial.intended_emotion)]),
        logit=np.array([trial.logit + rater.diligence]),
        valence_shift=np.array([trial.valence_shift + rater.valence_bias]),
        arousal_shift=np.array([trial.arousal_shift + rater.arousal_bias]),
        clicker=np.array([rater.random_clicker]),
        rating_sd=trial.rating_sd,
        rng=rng,
    )
    return {
        "emotion": trial.labels[int(out["choice"][0])],
        "valence": int(out["valence"][0]),
        "arousal": int(out["arousal"][0]),
        "response_ms": float(out["response_ms"][0]),
        "watched_to_end": bool(out["watched_to_end"][0]),
    }


def simulate_responses(
    *,
    n_per_group: int,
    groups: Sequence[str],
    labels: Sequence[str],
    clips_per_emotion: int = 2,
    repetitions: int = 2,
    effect: Mapping[str, Mapping[tuple[str, str], float]] | None = None,
    random_clicker_share: float = 0.1,
    rng: np.random.Generator,
) -> SimulatedStudy:
    """Simulate a whole study in the platform's export format.

    Parameters
    ----------
    n_per_group : int
        Participants per group.
    groups, labels : sequence of str
        The between-subject groups and the emotions of the forced choice.
    clips_per_emotion, repetitions : int
        Clips per emotion; presentations of each clip to each participant (in random order).
    effect : dict, optional
        Planted effects: ``{"accuracy": {(group, emotion): logit_shift}, "valence":
        {(group, emotion): shift}, "arousal": {...}}``; None plants nothing.
    random_clicker_share : float
        Probability that a participant is a random clicker.
    rng : numpy.random.Generator
        The only source of randomness.

    Returns
    -------
    SimulatedStudy
        ``.responses`` with exactly the columns of :data:`analysis.io.REQUIRED_COLUMNS`,
        ``.random_clickers`` the planted random clickers' participant ids, ``.model``.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    for name, value in (("n_per_group", n_per_group), ("repetitions", repetitions)):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    model = crowd_model(
        labels=labels,
        groups=groups,
        clips_per_emotion=clips_per_emotion,
        effect=effect,
        random_clicker_share=random_clicker_share,
        rng=rng,
    )
    clips = list(model.clip_logits)
    raters = [
        rater_draw(model, participant=f"{g}-{i + 1:03d}", group=g, rng=rng)
        for g in model.groups
        for i in range(n_per_group)
    ]
    n_trials = len(clips) * repetitions
    # Trial tables, one row per presentation, participants in blocks of n_trials.
    clip_idx = np.tile(np.repeat(np.arange(len(clips)), repetitions), len(raters))
    rep = np.tile(np.tile(np.arange(1, repetitions + 1), len(clips)), len(raters))
    order = np.concatenate([rng.permutation(n_trials) for _ in raters])
    rater_idx = np.repeat(np.arange(len(raters)), n_trials)
    trials = {(g, c): model.trial(c, group=g) for g in model.groups for c in clips}
    table = [trials[(raters[r].group, clips[c])] for r, c in zip(rater_idx, clip_idx, strict=True)]
    dil = np.array([raters[r].diligence for r in rater_idx])
    out = _answer_many(
        labels=model.labels,
        intended=np.array([model.labels.index(t.intended_emotion) for t in table]),
        logit=np.array([t.logit for t in table]) + dil,
        valence_shift=np.array(
            [t.valence_shift + raters[r].valence_bias for t, r in zip(table, rater_idx, strict=True)]
        ),
        arousal_shift=np.array(
            [t.arousal_shift + raters[r].arousal_bias for t, r in zip(table, rater_idx, strict=True)]
        ),
        clicker=np.array([raters[r].random_clicker for r in rater_idx]),
        rating_sd=model.rating_sd,
        rng=rng,
    )
    # Position of each presentation in the participant's schedule, and timestamps.
    position = np.empty_like(order)
    for r in range(len(raters)):
        block = slice(r * n_trials, (r + 1) * n_trials)
        position[block] = np.argsort(order[block]) + 1
    start = pd.Timestamp("2026-01-05T09:00:00Z") + pd.to_timedelta(
        rng.uniform(0, 7 * 24 * 3600, size=len(raters)), unit="s"
    )
    clip_seconds = 6.0
    served = start[rater_idx] + pd.to_timedelta((position - 1) * (clip_seconds + 4.0), unit="s")
    answered = served + pd.to_timedelta(clip_seconds * 1000 + out["response_ms"], unit="ms")
    intended = np.array([t.intended_emotion for t in table])
    chosen = np.array(model.labels)[out["choice"]]
    ages = rng.integers(18, 70, size=len(raters))
    genders = rng.choice(np.array(["female", "male", "other"]), p=[0.48, 0.48, 0.04], size=len(raters))
    frame = pd.DataFrame(
        {
            "study": "simulated",
            "group": [raters[r].group for r in rater_idx],
            "participant": [raters[r].participant for r in rater_idx],
            "age": ages[rater_idx],
            "gender": genders[rater_idx],
            "clip": [clips[c] for c in clip_idx],
            "intended_emotion": intended,
            "source": "mocap",
            "representation": "stick-figure",
            "repetition": rep,
            "position": position,
            "chosen_emotion": chosen,
            "correct": chosen == intended,
            "valence": out["valence"],
            "arousal": out["arousal"],
            "response_ms": out["response_ms"].round(),
            "watched_to_end": out["watched_to_end"],
            "served_at": served,
            "answered_at": answered,
        },
        columns=list(REQUIRED_COLUMNS),
    )
    frame = frame.sort_values(["participant", "position"], kind="stable").reset_index(drop=True)
    clickers = frozenset(r.participant for r in raters if r.random_clicker)
    return SimulatedStudy(responses=frame, random_clickers=clickers, model=model)


def _answer_many(
    *, labels, intended, logit, valence_shift, arousal_shift, clicker, rating_sd, rng
) -> dict[str, np.ndarray]:
    """Vectorised core of :func:`answer`; arrays of shape (n_trials,)."""
    n, n_labels = len(intended), len(labels)
    perceived = rng.random(n) < 1.0 / (1.0 + np.exp(-logit))
    # A wrong answer: one of the other labels, uniformly (offset 1..n_labels-1 from intended).
    wrong = (intended + rng.integers(1, n_labels, size=n)) % n_labels
    choice = np.where(perceived, intended, wrong)
    uniform = rng.integers(0, n_labels, size=n)
    choice = np.where(clicker, uniform, choice)
    profiles = np.array([EMOTION_PROFILES.get(label, _NEUTRAL) for label in labels])
    low, high = RATING_RANGE
    valence = profiles[choice, 0] + valence_shift + rng.normal(0, rating_sd, size=n)
    arousal = profiles[choice, 1] + arousal_shift + rng.normal(0, rating_sd, size=n)
    valence = np.where(clicker, rng.integers(low, high + 1, size=n), valence)
    arousal = np.where(clicker, rng.integers(low, high + 1, size=n), arousal)
    response_ms = np.where(
        clicker, rng.lognormal(np.log(900), 0.4, size=n), rng.lognormal(np.log(3500), 0.35, size=n)
    )
    watched = np.where(clicker, rng.random(n) < 0.5, rng.random(n) < 0.97)
    return {
        "choice": choice,
        "valence": np.clip(np.rint(valence), low, high).astype(np.int64),
        "arousal": np.clip(np.rint(arousal), low, high).astype(np.int64),
        "response_ms": response_ms,
        "watched_to_end": watched,
    }


def _check_names(names: Sequence[str], parameter: str) -> tuple[str, ...]:
    if isinstance(names, str):
        raise ValueError(f"{parameter} must be a sequence of names, not one string")
    names = tuple(str(n) for n in names)
    if len(names) < 2 or len(set(names)) != len(names):
        raise ValueError(f"{parameter} must hold at least two distinct names, got {names!r}")
    return names


def _check_effect(effect, labels, groups) -> dict[str, dict[tuple[str, str], float]]:
    if effect is None:
        return {}
    out = {}
    for key, cells in effect.items():
        if key not in _EFFECT_KEYS:
            raise ValueError(f"effect: unknown key {key!r} (use {', '.join(_EFFECT_KEYS)})")
        for cell in cells:
            if not (isinstance(cell, tuple) and len(cell) == 2 and cell[0] in groups and cell[1] in labels):
                raise ValueError(f"effect[{key!r}]: {cell!r} is not a (group, emotion) pair")
        out[key] = {cell: float(v) for cell, v in cells.items()}
    return out
