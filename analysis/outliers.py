"""Tukey's fences for the quality control of participants (paper, section 7.1.2).

A participant whose agreement score lies outside ``I = [Q1 - k (Q3 - Q1), Q3 + k (Q3 - Q1)]``
of their own group (Tukey 1977, k = 1.5 by default) is flagged as excluded. Nothing is
deleted: the functions return flags, and the analysis leaves the flagged participants out.
Quartiles are :func:`numpy.quantile` with its default ``method="linear"``, which is R's
``quantile(type = 7)``.

A caution, measured on simulated studies (``tests/analysis/test_simulate.py``): fences
computed *within each group* (the paper's rule, the default) make the later between-group
test liberal, because each group is trimmed by its own data-dependent rule and the test then
underestimates the spread of the trimmed group means (Bakker & Wicherts 2014, Psychological
Methods 19(3), 409-427). With no true group difference (16 responses per participant, 10 %
random clickers, agreement ``loo-kappa``) the group effect came out significant at 0.05 in
8.8 % of 1000 simulated studies with 8 participants per group and in 13 % of 400 with 20 per
group, against 4.6 % and 3.5 % without any exclusion; the interaction, a within-subject
contrast, stayed near 5 %. One fence over all participants (``group_col=None``) kept the
group effect at 4.5 % in both settings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["QUANTILE_METHOD", "Fence", "exclusion_log", "tukey_fences", "tukey_filter"]

#: How the quartiles are computed, in words for the report.
QUANTILE_METHOD = "linear (numpy default = R type 7)"
_SIDES = ("both", "lower", "upper")


@dataclass(frozen=True)
class Fence:
    """Tukey's fences of one sample.

    Attributes
    ----------
    low, high : float
        ``q1 - k (q3 - q1)`` and ``q3 + k (q3 - q1)``.
    q1, q3 : float
        First and third quartiles.
    k : float
        The multiplier of the interquartile range.
    method : str
        The quantile definition (:data:`QUANTILE_METHOD`).
    """

    low: float
    high: float
    q1: float
    q3: float
    k: float
    method: str = QUANTILE_METHOD


def tukey_fences(scores: pd.Series | np.ndarray | Sequence[float], *, k: float = 1.5) -> Fence:
    """Tukey's fences of a sample of scores.

    Parameters
    ----------
    scores : array-like of shape (n,)
        Scores; NaN values are ignored.
    k : float
        Multiplier of the interquartile range, positive (1.5: "outliers", 3: "far out").

    Returns
    -------
    Fence

    Examples
    --------
    >>> f = tukey_fences([1, 2, 3, 4, 5, 6, 7, 8, 9, 10])
    >>> float(f.q1), float(f.q3), float(f.low), float(f.high)
    (3.25, 7.75, -3.5, 14.5)
    """
    if not (isinstance(k, (int, float)) and np.isfinite(k) and k > 0):
        raise ValueError(f"k must be a positive number, got {k!r}")
    values = np.asarray(scores, dtype=float).ravel()
    values = values[~np.isnan(values)]
    if values.size == 0:
        raise ValueError("scores: no finite score to compute the fences from")
    q1, q3 = np.quantile(values, [0.25, 0.75], method="linear")
    iqr = q3 - q1
    return Fence(low=float(q1 - k * iqr), high=float(q3 + k * iqr), q1=float(q1), q3=float(q3), k=k)


def tukey_filter(
    scores_df: pd.DataFrame,
    *,
    score_col: str = "score",
    group_col: str | None = "group",
    k: float = 1.5,
    side: str = "both",
) -> pd.DataFrame:
    """Flag, within each group, the scores outside Tukey's fences.

    Parameters
    ----------
    scores_df : pandas.DataFrame
        One row per participant, e.g. from :func:`analysis.agreement.participant_agreement`.
    score_col : str
        Column of the score.
    group_col : str or None
        Column of the group the fences are computed in; None: one fence over everyone
        (see the module docstring for why one may prefer it).
    k : float
        Multiplier of the interquartile range.
    side : {"both", "lower", "upper"}
        Which fence excludes: both (the interval ``I`` of the paper), only the lower one (for
        an agreement score, where unusually high agreement is no defect), or only the upper.

    Returns
    -------
    pandas.DataFrame
        A copy of ``scores_df`` with the columns ``fence_low``, ``fence_high`` (the group's
        fences) and ``excluded`` (bool). A NaN score is excluded: it cannot be checked.
    """
    _check_frame(scores_df, score_col, group_col)
    if side not in _SIDES:
        raise ValueError(f"side must be one of {', '.join(_SIDES)}, got {side!r}")
    out = scores_df.copy()
    if group_col is None:
        fence = tukey_fences(out[score_col], k=k)
        out["fence_low"], out["fence_high"] = fence.low, fence.high
    else:
        fences = {
            group: tukey_fences(values, k=k)
            for group, values in out.groupby(group_col, sort=False, observed=True)[score_col]
        }
        out["fence_low"] = out[group_col].map({g: f.low for g, f in fences.items()})
        out["fence_high"] = out[group_col].map({g: f.high for g, f in fences.items()})
    out["fence_low"] = out["fence_low"].astype(float)
    out["fence_high"] = out["fence_high"].astype(float)
    score = out[score_col].astype(float)
    below = score < out["fence_low"]
    above = score > out["fence_high"]
    outside = {"both": below | above, "lower": below, "upper": above}[side]
    out["excluded"] = (outside | score.isna()).astype(bool)
    return out


def exclusion_log(
    filtered: pd.DataFrame,
    *,
    participant_col: str = "participant",
    score_col: str = "score",
    group_col: str = "group",
) -> pd.DataFrame:
    """Who was excluded, with their score and their group's fence.

    Parameters
    ----------
    filtered : pandas.DataFrame
        The output of :func:`tukey_filter`.
    participant_col, score_col, group_col : str
        Column names.

    Returns
    -------
    pandas.DataFrame
        One row per excluded participant: ``participant, group, score, fence_low, fence_high,
        reason`` (``"below the lower fence"``, ``"above the upper fence"`` or ``"no score"``),
        sorted by group and score.
    """
    needed = [participant_col, group_col, score_col, "fence_low", "fence_high", "excluded"]
    missing = [c for c in needed if c not in filtered.columns]
    if missing:
        raise ValueError(f"filtered: missing columns {', '.join(missing)} (use tukey_filter)")
    rows = filtered[filtered["excluded"]]
    score = rows[score_col].astype(float)
    reason = np.select(
        [score.isna(), score < rows["fence_low"], score > rows["fence_high"]],
        ["no score", "below the lower fence", "above the upper fence"],
        default="",
    )
    log = pd.DataFrame(
        {
            "participant": rows[participant_col].to_numpy(),
            "group": rows[group_col].to_numpy(),
            "score": score.to_numpy(),
            "fence_low": rows["fence_low"].to_numpy(),
            "fence_high": rows["fence_high"].to_numpy(),
            "reason": reason,
        }
    )
    return log.sort_values(["group", "score"], kind="stable").reset_index(drop=True)


def _check_frame(frame: pd.DataFrame, score_col: str, group_col: str | None) -> None:
    if not isinstance(frame, pd.DataFrame):
        raise TypeError(f"scores_df must be a pandas DataFrame, not {type(frame).__name__}")
    for parameter, column in (("score_col", score_col), ("group_col", group_col)):
        if column is not None and column not in frame.columns:
            raise ValueError(f"{parameter}: no column {column!r} in scores_df")
    if not pd.api.types.is_numeric_dtype(frame[score_col]):
        raise ValueError(f"score_col: column {score_col!r} must be numeric")
