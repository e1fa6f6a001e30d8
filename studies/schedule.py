"""The trial plan of one participant: every clip ``repetitions`` times, in random order.

Rules (the paper's protocol): each clip is shown once before any clip is shown a second
time (one block per repetition, each a fresh permutation), and no clip appears twice in a
row across a block boundary. The plan is a pure function of the clip ids and a seed, so a
stored seed reproduces it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

__all__ = ["PlannedTrial", "trial_plan"]


class PlannedTrial(NamedTuple):
    position: int  # 1-based
    clip_id: int
    repetition: int  # 1-based block index


def trial_plan(clip_ids: Sequence[int], *, repetitions: int, rng: np.random.Generator) -> list[PlannedTrial]:
    """Return the ordered trials for one participant.

    Parameters
    ----------
    clip_ids : sequence of distinct ints
    repetitions : int >= 1
    rng : numpy.random.Generator

    Examples
    --------
    >>> plan = trial_plan([10, 20, 30], repetitions=2, rng=np.random.default_rng(1))
    >>> sorted(t.clip_id for t in plan[:3]) == [10, 20, 30] and len(plan) == 6
    True
    """
    ids = [int(c) for c in clip_ids]
    if not ids:
        raise ValueError("`clip_ids` is empty: the group has no clip")
    if len(set(ids)) != len(ids):
        raise ValueError("`clip_ids` must be distinct")
    if int(repetitions) < 1:
        raise ValueError(f"`repetitions` must be a positive integer, got {repetitions!r}")
    order: list[tuple[int, int]] = []
    previous_last: int | None = None
    for block in range(1, int(repetitions) + 1):
        perm = [ids[i] for i in rng.permutation(len(ids))]
        if previous_last is not None and len(ids) > 1 and perm[0] == previous_last:
            # Swap the repeated clip with a random later one: the block stays a uniform
            # permutation conditioned on not starting with the previous block's last clip.
            j = int(rng.integers(1, len(perm)))
            perm[0], perm[j] = perm[j], perm[0]
        order.extend((clip, block) for clip in perm)
        previous_last = perm[-1]
    return [PlannedTrial(i + 1, clip, rep) for i, (clip, rep) in enumerate(order)]
