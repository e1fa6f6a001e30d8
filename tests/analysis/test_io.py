"""Validation of the tidy response export."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.io import REQUIRED_COLUMNS, load_responses
from analysis.simulate import simulate_responses

LABELS = ["anger", "joy", "sadness"]


@pytest.fixture()
def export() -> pd.DataFrame:
    sim = simulate_responses(n_per_group=3, groups=["a", "b"], labels=LABELS, rng=np.random.default_rng(7))
    return sim.responses


def test_round_trip_through_csv_keeps_types(export, tmp_path):
    path = tmp_path / "responses.csv"
    export.assign(too_fast=False).to_csv(path, index=False)
    loaded = load_responses(path)
    assert list(loaded.columns[: len(REQUIRED_COLUMNS)]) == list(REQUIRED_COLUMNS)
    assert len(loaded) == len(export)
    assert loaded["correct"].dtype == bool and loaded["too_fast"].dtype == bool
    assert loaded["valence"].dtype == float
    assert str(loaded["served_at"].dt.tz) == "UTC"
    assert (loaded["answered_at"] > loaded["served_at"]).all()
    pd.testing.assert_series_equal(loaded["correct"], export["correct"], check_names=False, check_dtype=False)


def test_frame_is_copied_not_modified(export):
    before = export.copy()
    load_responses(export)
    pd.testing.assert_frame_equal(export, before)


def test_missing_columns_are_named(export):
    with pytest.raises(ValueError, match="missing columns valence, answered_at"):
        load_responses(export.drop(columns=["valence", "answered_at"]))


def test_non_numeric_rating_is_named(export):
    bad = export.astype({"arousal": object})
    bad.loc[4, "arousal"] = "high"
    with pytest.raises(ValueError, match=r"column arousal must be numeric, found 'high' in row 5"):
        load_responses(bad)


def test_rating_out_of_scale(export):
    with pytest.raises(ValueError, match="valence must lie in 1..7"):
        load_responses(export.assign(valence=export["valence"] * 10))


def test_one_group_only(export):
    with pytest.raises(ValueError, match="only one group"):
        load_responses(export[export["group"] == "a"])


def test_participant_in_two_groups(export):
    bad = export.copy()
    bad.loc[0, "group"] = "b"
    with pytest.raises(ValueError, match="appears in 2 groups"):
        load_responses(bad)


def test_duplicate_presentation(export):
    with pytest.raises(ValueError, match="more than once"):
        load_responses(pd.concat([export, export.iloc[[0]]]))


def test_bad_boolean_and_missing_file(export, tmp_path):
    bad = export.astype({"correct": object})
    bad.loc[2, "correct"] = "maybe"
    with pytest.raises(ValueError, match="correct must be true/false"):
        load_responses(bad)
    with pytest.raises(OSError, match="no such file"):
        load_responses(tmp_path / "absent.csv")


def test_platform_encoding(export):
    """studies/selectors.py writes booleans as 0/1, may leave served_at empty, adds columns."""
    platform = export.assign(
        correct=export["correct"].astype(int),
        watched_to_end=export["watched_to_end"].astype(int),
        too_fast=0,
        participant_status="completed",
        served_at=[t.isoformat() for t in export["served_at"]],
        answered_at=[t.isoformat() for t in export["answered_at"]],
    )
    platform.loc[0, "served_at"] = ""
    loaded = load_responses(platform)
    assert loaded["correct"].dtype == bool and loaded["too_fast"].dtype == bool
    assert pd.isna(loaded.loc[0, "served_at"]) and loaded["answered_at"].notna().all()
    assert (loaded["participant_status"] == "completed").all()


def test_correct_must_match_the_emotions(export):
    bad = export.copy()
    bad.loc[3, "correct"] = not bad.loc[3, "correct"]
    with pytest.raises(ValueError, match="correct disagrees .* in row 4"):
        load_responses(bad)
