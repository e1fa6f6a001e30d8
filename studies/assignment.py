"""Balanced assignment of a new participant to a between-subject group.

A pure decision: the service counts the participants that hold a slot in each open group
(completed plus in progress; abandoned and excluded ones free theirs) and this picks the
group with the fewest, breaking ties at random so no group is favoured by its order.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["choose_group"]


def choose_group(occupancy: Mapping[int, int], *, rng: np.random.Generator) -> int:
    """Return the id of the group with the fewest occupied slots, ties broken by ``rng``.

    Parameters
    ----------
    occupancy : mapping of group id -> number of completed plus in-progress participants
    rng : numpy.random.Generator

    Examples
    --------
    >>> choose_group({1: 3, 2: 1, 3: 2}, rng=np.random.default_rng(0))
    2
    """
    if not occupancy:
        raise ValueError("`occupancy` is empty: the study has no open group")
    if any(int(n) < 0 for n in occupancy.values()):
        raise ValueError("`occupancy` counts must be non-negative")
    fewest = min(occupancy.values())
    candidates = sorted(g for g, n in occupancy.items() if n == fewest)
    return int(candidates[int(rng.integers(len(candidates)))])
