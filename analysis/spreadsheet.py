"""Cells that are safe to open in a spreadsheet (CSV formula injection).

Excel, LibreOffice and Google Sheets evaluate a text cell that starts with ``=``, ``+``,
``-`` or ``@`` (and, in some versions, a tab or carriage return) as a formula, which can
fetch URLs or run commands on the analyst's machine. Every CSV the platform writes passes
its text cells through :func:`safe_cell`, which prefixes such a cell with an apostrophe (the
spreadsheet convention for "text", OWASP's recommendation). Numbers are left alone, so a
negative number stays a number; a text cell that merely looks like one (``-3``) is kept.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["safe_cell", "safe_row", "safe_frame", "FORMULA_STARTS"]

FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def safe_cell(value: Any) -> Any:
    """Return ``value`` with a leading apostrophe if a spreadsheet would run it as a formula.

    >>> safe_cell("=HYPERLINK(\\"http://x\\")"), safe_cell("@SUM(A1)"), safe_cell("-3"), safe_cell(-3)
    ('\\'=HYPERLINK("http://x")', "'@SUM(A1)", '-3', -3)
    >>> safe_cell("happiness")
    'happiness'
    """
    if isinstance(value, str) and value.startswith(FORMULA_STARTS) and not _is_number(value):
        return "'" + value
    return value


def safe_row(row: dict[str, Any]) -> dict[str, Any]:
    """A dict row with every text cell made safe."""
    return {key: safe_cell(value) for key, value in row.items()}


def safe_frame(frame: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``frame`` whose text cells (object columns) are made safe; numbers untouched."""
    from pandas.api.types import is_numeric_dtype  # loaded already: ``frame`` is a DataFrame

    out = frame.copy()
    for column in out.columns:
        if not is_numeric_dtype(out[column]):
            out[column] = out[column].map(safe_cell)
    return out
