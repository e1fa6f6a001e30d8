"""Tukey's fences: quartiles as R's quantile(type = 7), flags, the exclusion log."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.outliers import QUANTILE_METHOD, exclusion_log, tukey_fences, tukey_filter


def test_quartiles_are_r_type_7():
    # R: quantile(1:10, c(.25, .75)) -> 3.25 7.75 ; quantile(c(1,3,4,7,9,12), .75) -> 8.5
    fence = tukey_fences(pd.Series(range(1, 11)))
    assert (fence.q1, fence.q3) == (3.25, 7.75)
    assert (fence.low, fence.high) == (3.25 - 1.5 * 4.5, 7.75 + 1.5 * 4.5)
    assert tukey_fences([1, 3, 4, 7, 9, 12]).q3 == 8.5
    assert fence.method == QUANTILE_METHOD == "linear (numpy default = R type 7)"
    far = tukey_fences(np.arange(1, 11), k=3)
    assert far.low == 3.25 - 3 * 4.5 and far.k == 3


def test_nan_ignored_and_bad_k():
    assert tukey_fences([1.0, np.nan, 2.0, 3.0]).q1 == 1.5
    with pytest.raises(ValueError, match="k must be a positive number"):
        tukey_fences([1, 2, 3], k=0)
    with pytest.raises(ValueError, match="no finite score"):
        tukey_fences([np.nan])


@pytest.fixture()
def scores() -> pd.DataFrame:
    a = [0.60, 0.62, 0.65, 0.70, 0.71, 0.72, 0.05]  # 0.05: a random clicker
    b = [0.30, 0.31, 0.33, 0.35, 0.36, 0.99, np.nan]
    return pd.DataFrame(
        {
            "participant": [f"a{i}" for i in range(7)] + [f"b{i}" for i in range(7)],
            "group": ["A"] * 7 + ["B"] * 7,
            "score": a + b,
        }
    )


def test_filter_within_each_group(scores):
    out = tukey_filter(scores)
    assert len(out) == len(scores)  # flags, nothing deleted
    fa = tukey_fences(scores["score"][:7])
    assert out.loc[0, "fence_low"] == fa.low and out.loc[0, "fence_high"] == fa.high
    assert out.loc[out["excluded"], "participant"].tolist() == ["a6", "b5", "b6"]
    lower = tukey_filter(scores, side="lower")
    assert lower.loc[lower["excluded"], "participant"].tolist() == ["a6", "b6"]
    assert "excluded" not in scores.columns


def test_one_fence_over_everyone(scores):
    out = tukey_filter(scores, group_col=None)
    fence = tukey_fences(scores["score"])
    assert (out["fence_low"] == fence.low).all() and (out["fence_high"] == fence.high).all()
    # Q1 = 0.33, Q3 = 0.70 over both groups: the groups differ so much that nobody is outside
    assert (fence.q1, fence.q3) == (0.33, 0.7)
    assert out.loc[out["excluded"], "participant"].tolist() == ["b6"]  # only the NaN score


def test_exclusion_log(scores):
    log = exclusion_log(tukey_filter(scores))
    assert log.columns.tolist() == [
        "participant",
        "group",
        "score",
        "fence_low",
        "fence_high",
        "reason",
    ]
    assert log.set_index("participant")["reason"].to_dict() == {
        "a6": "below the lower fence",
        "b5": "above the upper fence",
        "b6": "no score",
    }
    with pytest.raises(ValueError, match="use tukey_filter"):
        exclusion_log(scores)
