"""The paper's two study designs as pure functions over motion records.

Study 1 (representation, Carreno-Medrano et al. 2018, section 7.1.1): one repetition per
action x emotion x actor, split into sets so that every set holds every emotion and at
least two different sequences (actions) and actors, and no participant rates more than 25
clips; each set is shown in both representations (5 sets x 2 = 10 groups).

Study 2 (generation source, section 7.2.1): one actor; two clips per emotion for each of
the three sources, MoCap, IK reconstruction and re-sampled (3 groups of 10 clips).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

__all__ = ["RecordInfo", "study1_sets", "study2_records"]


class RecordInfo(NamedTuple):
    id: int
    actor: str
    action: str
    emotion: str
    repetition: int


def _one_repetition_each(records: Sequence[RecordInfo]) -> list[RecordInfo]:
    """Keep the lowest repetition of every actor x action x emotion."""
    best: dict[tuple, RecordInfo] = {}
    for r in records:
        key = (r.actor, r.action, r.emotion)
        if key not in best or r.repetition < best[key].repetition:
            best[key] = r
    return sorted(best.values(), key=lambda r: (r.emotion, r.actor, r.action))


def _set_problems(
    chosen: list[RecordInfo], emotions: set[str], need_actors: int, need_actions: int, max_clips: int
) -> list[str]:
    problems = []
    if {r.emotion for r in chosen} != emotions:
        problems.append("misses an emotion")
    if len({r.actor for r in chosen}) < need_actors:
        problems.append(f"has fewer than {need_actors} actors")
    if len({r.action for r in chosen}) < need_actions:
        problems.append(f"has fewer than {need_actions} sequences")
    if len(chosen) > max_clips:
        problems.append(f"has more than {max_clips} clips")
    return problems


def study1_sets(
    records: Sequence[RecordInfo],
    *,
    n_sets: int = 5,
    max_clips: int = 25,
    rng: np.random.Generator,
    attempts: int = 500,
) -> list[list[RecordInfo]]:
    """Split one repetition of every actor x action x emotion into ``n_sets`` sets.

    Every set holds every emotion and at least two actions and two actors (one, when the
    database has a single actor), and at most ``max_clips`` clips. Records of each emotion
    are dealt round-robin to the sets from a random rotation; a split breaking a rule is
    redrawn (``attempts`` times at most).

    Raises
    ------
    ValueError
        When the records cannot satisfy the rules (naming which).
    """
    if n_sets < 1:
        raise ValueError(f"`n_sets` must be a positive integer, got {n_sets!r}")
    chosen = _one_repetition_each(records)
    if not chosen:
        raise ValueError("no motion records")
    by_emotion: dict[str, list[RecordInfo]] = defaultdict(list)
    for r in chosen:
        by_emotion[r.emotion].append(r)
    short = sorted(e for e, rs in by_emotion.items() if len(rs) < n_sets)
    if short:
        raise ValueError(
            f"every set must hold every emotion, but {', '.join(short)} has fewer than "
            f"{n_sets} actor x action records"
        )
    need_actors = min(2, len({r.actor for r in chosen}))
    need_actions = min(2, len({r.action for r in chosen}))
    emotions = set(by_emotion)
    problems: list[str] = []
    for _ in range(attempts):
        sets: list[list[RecordInfo]] = [[] for _ in range(n_sets)]
        start = int(rng.integers(n_sets))
        for emotion in sorted(by_emotion):
            pool = [by_emotion[emotion][i] for i in rng.permutation(len(by_emotion[emotion]))]
            for k, r in enumerate(pool):
                sets[(start + k) % n_sets].append(r)
            start = (start + len(pool)) % n_sets  # keeps the set sizes within one of each other
        problems = [
            f"set {i + 1} {p}"
            for i, s in enumerate(sets)
            for p in _set_problems(s, emotions, need_actors, need_actions, max_clips)
        ]
        if not problems:
            return [sorted(s, key=lambda r: r.id) for s in sets]
    raise ValueError("cannot split the records as study 1 requires: " + "; ".join(problems[:3]))


def study2_records(
    records: Sequence[RecordInfo],
    *,
    actor: str,
    emotions: Sequence[str],
    per_emotion: int = 2,
    rng: np.random.Generator,
) -> dict[str, list[RecordInfo]]:
    """Pick ``per_emotion`` records of ``actor`` per emotion, of different actions if possible."""
    mine = [r for r in _one_repetition_each(records) if r.actor == actor]
    if not mine:
        raise ValueError(f"no records of actor {actor!r}")
    picked: dict[str, list[RecordInfo]] = {}
    for emotion in emotions:
        pool = [r for r in mine if r.emotion == emotion]
        if len(pool) < per_emotion:
            raise ValueError(f"actor {actor!r} has fewer than {per_emotion} records of {emotion!r}")
        picked[emotion] = [pool[i] for i in sorted(rng.choice(len(pool), per_emotion, replace=False))]
    return picked
