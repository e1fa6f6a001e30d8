"""The columns of the platform's response export and the rating scale.

Constants only, with no import of pandas: the web application names the export's columns at
start-up (``studies.selectors``) and should not pay pandas' second of import for that.
:mod:`analysis.io` re-exports them.
"""

from __future__ import annotations

__all__ = ["RATING_RANGE", "REQUIRED_COLUMNS"]

#: Columns of the export, in the platform's order (``too_fast`` is optional).
REQUIRED_COLUMNS: tuple[str, ...] = (
    "study",
    "group",
    "participant",
    "age",
    "gender",
    "clip",
    "intended_emotion",
    "source",
    "representation",
    "repetition",
    "position",
    "chosen_emotion",
    "correct",
    "valence",
    "arousal",
    "response_ms",
    "watched_to_end",
    "served_at",
    "answered_at",
)

#: Valence and arousal are answered on 1..7 scales.
RATING_RANGE: tuple[int, int] = (1, 7)
