"""``python -m analysis anova DATA.csv --dv DV [--within W] [--between B] --subject S``.

Prints the ANOVA of :func:`analysis.anova.mixed_anova` as JSON::

    {"design": "mixed" | "within" | "between", "ss_type": 3 | 2,
     "effects": [{"source", "df1", "df2", "F", "p_unc", "eps", "df1_gg", "df2_gg", "p_gg",
                  "n2", "np2", "ges", "ss", "ss_error"}, ...],
     "sphericity": {"W", "chi2", "df", "p"},
     "n": {"analysed": N, "per_group": {group: n}},
     "dropped": [{"subject", "reason"}, ...]}

DATA is long format, one row per subject x within level (one row per subject without
``--within``). Factor columns are read as text, so a level named ``None``, ``NA`` or
``n/a`` is a level, not a missing value; only the DV column reads the usual missing-value
markers (empty, NA, NaN, ...). Undefined numbers (epsilon of the between factor) are ``null``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from analysis.anova import mixed_anova
from analysis.io import read_csv_text_factors

HELP = "mixed, repeated-measures or between-subjects ANOVA of a long-format CSV, printed as JSON"

_CORRECTIONS = {"auto": "auto", "always": True, "never": False}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "data",
        type=Path,
        metavar="DATA.csv",
        help="long format, one row per subject x within level",
    )
    parser.add_argument("--dv", required=True, help="dependent variable column (numeric)")
    parser.add_argument("--within", default=None, help="within-subject factor column (optional)")
    parser.add_argument("--between", default=None, help="between-subject factor column (optional)")
    parser.add_argument("--subject", required=True, help="subject identifier column")
    parser.add_argument(
        "--ss-type",
        type=int,
        choices=(3, 2),
        default=3,
        help="sums of squares: 3 (SPSS/JASP/jamovi/afex, default) or 2 (weighted means)",
    )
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
    if args.within is None and args.between is None:
        raise ValueError("give --within, --between or both")
    factors = [c for c in (args.within, args.between, args.subject) if c is not None]
    # Factor columns stay text (a subject id "007" is not the number 7, a level "None" is a
    # level); the DV reads the usual missing-value markers.
    data = read_csv_text_factors(args.data, text=[c for c in factors if c != args.dv], what="anova")
    result = mixed_anova(
        data,
        dv=args.dv,
        within=args.within,
        between=args.between,
        subject=args.subject,
        correction=_CORRECTIONS[args.correction],
        alpha=args.alpha,
        nan_policy=args.nan_policy,
        ss_type=args.ss_type,
    )
    print(json.dumps(result.as_dict(), allow_nan=False))
    return 0
