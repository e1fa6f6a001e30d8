"""``python -m analysis anova DATA.csv --dv DV --within W --between B --subject S``.

Prints the mixed ANOVA of :func:`analysis.anova.mixed_anova` as JSON::

    {"effects": [{"source", "df1", "df2", "F", "p_unc", "eps", "df1_gg", "df2_gg", "p_gg",
                  "n2", "np2", "ges"}, ...],
     "sphericity": {"W", "chi2", "df", "p"}}

DATA is long format, one row per subject x within level. Undefined numbers (epsilon of the
between factor) are ``null``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from analysis.anova import mixed_anova

HELP = "two-way mixed ANOVA (between x within) of a long-format CSV, printed as JSON"

_CORRECTIONS = {"auto": "auto", "always": True, "never": False}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "data",
        type=Path,
        metavar="DATA.csv",
        help="long format, one row per subject x within level",
    )
    parser.add_argument("--dv", required=True, help="dependent variable column (numeric)")
    parser.add_argument("--within", required=True, help="within-subject factor column")
    parser.add_argument("--between", required=True, help="between-subject factor column")
    parser.add_argument("--subject", required=True, help="subject identifier column")
    parser.add_argument(
        "--correction",
        choices=sorted(_CORRECTIONS),
        default="auto",
        help="Greenhouse-Geisser: if Mauchly rejects at --alpha (auto), always, or never (default: auto)",
    )
    parser.add_argument(
        "--alpha",
        type=float,
        default=0.05,
        help="level of Mauchly's test for --correction auto (default 0.05)",
    )
    parser.add_argument(
        "--nan-policy",
        choices=["listwise", "raise"],
        default="listwise",
        help="drop subjects with a missing cell (listwise) or fail (raise)",
    )


def run(args: argparse.Namespace) -> int:
    data = _read_csv(args.data, keep_text=[args.within, args.between, args.subject])
    result = mixed_anova(
        data,
        dv=args.dv,
        within=args.within,
        between=args.between,
        subject=args.subject,
        correction=_CORRECTIONS[args.correction],
        alpha=args.alpha,
        nan_policy=args.nan_policy,
    )
    print(json.dumps(result.as_dict(), allow_nan=False))
    return 0


def _read_csv(path: Path, *, keep_text: list[str]) -> pd.DataFrame:
    if not path.is_file():
        raise OSError(f"{path}: no such file")
    try:
        # Factor columns stay text (a subject id "007" is not the number 7).
        return pd.read_csv(path, dtype={column: "string" for column in keep_text})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable CSV ({exc})") from exc
