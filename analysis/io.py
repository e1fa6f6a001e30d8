"""Load and validate the platform's tidy response export.

The export has one row per response (one presentation of one clip to one participant). Every
analysis function of this package takes the validated frame returned by
:func:`load_responses`, so the checks live here, once, at the edge: a bad file gives one
:class:`ValueError` that names the column and shows an offending value.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.schema import RATING_RANGE, REQUIRED_COLUMNS

__all__ = [
    "NA_VALUES",
    "RATING_RANGE",
    "REQUIRED_COLUMNS",
    "load_responses",
    "read_csv_text_factors",
]

_NUMERIC = ("valence", "arousal", "response_ms", "repetition", "position", "age")
_BOOLEAN = ("correct", "watched_to_end", "too_fast")
_TEXT = ("study", "group", "participant", "clip", "intended_emotion", "chosen_emotion")
#: pandas' default missing-value markers, read in every column but the text ones.
NA_VALUES = [
    "",
    "#N/A",
    "#N/A N/A",
    "#NA",
    "-1.#IND",
    "-1.#QNAN",
    "-NaN",
    "-nan",
    "1.#IND",
    "1.#QNAN",
    "<NA>",
    "N/A",
    "NA",
    "NULL",
    "NaN",
    "None",
    "n/a",
    "nan",
    "null",
]
_TRUE = {"true", "1", "yes", "t", "y", "1.0"}
_FALSE = {"false", "0", "no", "f", "n", "0.0"}


def load_responses(path_or_df: str | PathLike | pd.DataFrame) -> pd.DataFrame:
    """Read and validate a response export.

    Parameters
    ----------
    path_or_df : path-like or pandas.DataFrame
        A CSV file written by the platform (``studies/selectors.py: responses_frame``), or the
        frame itself. The frame is copied, never modified.

    Returns
    -------
    pandas.DataFrame
        One row per response with the columns of :data:`REQUIRED_COLUMNS` (plus any extra
        column, e.g. ``too_fast``): identifiers as strings, ``valence``/``arousal``/
        ``response_ms``/``age`` as floats, ``repetition``/``position`` as integers,
        ``correct``/``watched_to_end`` as booleans, ``served_at``/``answered_at`` as UTC
        timestamps.

    Raises
    ------
    ValueError
        If a column is missing, a rating is non-numeric or outside 1..7, a boolean column
        holds something else, ``correct`` contradicts the two emotion columns, a participant
        appears in two groups or answers the same clip presentation twice, or the study has
        fewer than two groups.

    Examples
    --------
    >>> import pandas as pd
    >>> load_responses(pd.DataFrame({"group": ["a"]}))
    Traceback (most recent call last):
    ...
    ValueError: responses: missing columns study, participant, age, gender, clip, \
intended_emotion, source, representation, repetition, position, chosen_emotion, correct, \
valence, arousal, response_ms, watched_to_end, served_at, answered_at
    """
    if isinstance(path_or_df, pd.DataFrame):
        frame = path_or_df.copy()
    elif isinstance(path_or_df, (str, PathLike)):
        path = Path(path_or_df)
        if not path.is_file():
            raise OSError(f"responses: no such file {path}")
        frame = read_csv_text_factors(path, text=_TEXT, what="responses")
    else:
        raise TypeError(f"path_or_df must be a path or a pandas DataFrame, not {type(path_or_df).__name__}")
    _check_columns(frame)
    if frame.empty:
        raise ValueError("responses: the export has no rows")
    for column in _TEXT:
        _check_no_missing(frame, column)
        frame[column] = frame[column].astype(str)
    for column in _NUMERIC:
        frame[column] = _to_number(frame[column], column)
    for column in ("valence", "arousal"):
        _check_rating_range(frame[column], column)
    for column in ("repetition", "position"):
        _check_no_missing(frame, column)
        frame[column] = frame[column].astype(np.int64)
    for column in _BOOLEAN:
        if column in frame.columns:
            frame[column] = _to_bool(frame[column], column)
    for column in ("served_at", "answered_at"):
        frame[column] = _to_time(frame[column], column)
    _check_design(frame)
    return frame.reset_index(drop=True)


def read_csv_text_factors(
    path: str | PathLike, *, text: list[str] | tuple[str, ...], what: str
) -> pd.DataFrame:
    """Read a CSV whose columns ``text`` stay text; every other column reads pandas' usual
    missing-value markers.

    A factor level or identifier named "None", "NA" or "null" is a level, not a missing value,
    and a subject id "007" is not the number 7; only an empty (or blank) cell is missing there.
    Raises ``OSError`` for a missing file and ``ValueError`` (starting with ``what``) for a file
    that is not a readable CSV.
    """
    path = Path(path)
    if not path.is_file():
        raise OSError(f"{path}: no such file")
    try:
        header = pd.read_csv(path, nrows=0).columns
        frame = pd.read_csv(
            path,
            dtype={c: "string" for c in text if c in header},
            keep_default_na=False,
            na_values={c: NA_VALUES for c in header if c not in text},
        )
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what}: {path} is not a readable CSV ({exc})") from exc
    for column in text:
        if column in frame.columns:
            frame.loc[frame[column].str.strip() == "", column] = pd.NA
    return frame


def _check_columns(frame: pd.DataFrame) -> None:
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"responses: missing columns {', '.join(missing)}")


def _check_no_missing(frame: pd.DataFrame, column: str) -> None:
    empty = frame[column].isna()
    if empty.any():
        row = int(np.flatnonzero(empty.to_numpy())[0])
        raise ValueError(f"responses: column {column} is empty in row {row + 1}")


def _to_number(values: pd.Series, column: str) -> pd.Series:
    numbers = pd.to_numeric(values, errors="coerce")
    bad = numbers.isna() & values.notna()
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise ValueError(
            f"responses: column {column} must be numeric, found {values.iloc[row]!r} in row {row + 1}"
        )
    return numbers.astype(float)


def _check_rating_range(values: pd.Series, column: str) -> None:
    low, high = RATING_RANGE
    bad = values.notna() & ((values < low) | (values > high))
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise ValueError(
            f"responses: column {column} must lie in {low}..{high}, found {values.iloc[row]!r} "
            f"in row {row + 1}"
        )


def _to_bool(values: pd.Series, column: str) -> pd.Series:
    if values.dtype == bool:
        return values
    text = values.astype("string").str.strip().str.lower()
    truth = text.isin(_TRUE)
    bad = ~(truth | text.isin(_FALSE))
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise ValueError(
            f"responses: column {column} must be true/false, found {values.iloc[row]!r} in row {row + 1}"
        )
    return truth.astype(bool)


def _to_time(values: pd.Series, column: str) -> pd.Series:
    try:
        return pd.to_datetime(values, utc=True, format="ISO8601")
    except (ValueError, TypeError) as exc:
        raise ValueError(f"responses: column {column} must hold ISO 8601 timestamps ({exc})") from exc


def _check_design(frame: pd.DataFrame) -> None:
    # Accuracy is computed from ``correct``: it must say what the two emotion columns say.
    inconsistent = frame["correct"] != (frame["chosen_emotion"] == frame["intended_emotion"])
    if inconsistent.any():
        row = int(np.flatnonzero(inconsistent.to_numpy())[0])
        raise ValueError(
            f"responses: column correct disagrees with chosen_emotion == intended_emotion in row {row + 1}"
        )
    groups_per_participant = frame.groupby("participant")["group"].nunique()
    mixed = groups_per_participant[groups_per_participant > 1]
    if len(mixed):
        raise ValueError(
            f"responses: participant {mixed.index[0]!r} appears in {int(mixed.iloc[0])} groups; "
            "each participant belongs to one between-subject group"
        )
    repeated = frame.duplicated(["participant", "clip", "repetition"])
    if repeated.any():
        row = frame[repeated].iloc[0]
        raise ValueError(
            f"responses: participant {row['participant']!r} answered clip {row['clip']!r} "
            f"repetition {row['repetition']} more than once"
        )
    groups = sorted(frame["group"].unique())
    if len(groups) < 2:
        raise ValueError(
            f"responses: only one group ({groups[0]!r}); the mixed ANOVA needs at least two "
            "between-subject groups"
        )
