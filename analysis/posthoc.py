"""Post-hoc comparisons after a mixed ANOVA, as in the paper (section 7).

Four families of comparisons, each adjusted on its own (a *family* is one row of the table
below at one fixed level):

============================  =================  ===========  =================================
comparison                    test               factor       level (the other factor fixed)
============================  =================  ===========  =================================
emotions within each group    paired t-test      within       each level of ``between``
emotions, all groups pooled   paired t-test      within       ``"all"``
groups within each emotion    Tukey HSD; t-test  between      each level of ``within``
groups on subject means       Tukey HSD; t-test  between      ``"all"`` (mean over ``within``)
============================  =================  ===========  =================================

t-tests are :func:`scipy.stats.ttest_rel` (paired) and :func:`scipy.stats.ttest_ind`
(Student's, pooled variance, as Tukey's HSD), adjusted with
:func:`statsmodels.stats.multitest.multipletests` (``padjust="bonf"``: Bonferroni). Tukey's
HSD is :func:`pingouin.pairwise_tukey` (its p-value is already family-wise, so ``p_unc`` is
NaN and ``padjust`` is ``"tukey"``). Effect sizes are Hedges' g
(:func:`pingouin.compute_effsize`; paired: on the two conditions' values).
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pandas as pd
import pingouin
from scipy import stats
from statsmodels.stats.multitest import multipletests

__all__ = ["POSTHOC_COLUMNS", "posthoc_tests", "significance_stars"]

#: Columns of :func:`posthoc_tests`, in order.
POSTHOC_COLUMNS: tuple[str, ...] = (
    "dv",
    "test",
    "factor",
    "level",
    "A",
    "B",
    "statistic",
    "df",
    "p_unc",
    "p_adj",
    "padjust",
    "stars",
    "mean_A",
    "mean_B",
    "hedges_g",
)
ALL_LEVELS = "all"
_PADJUST = {"bonf": "bonferroni", "holm": "holm", "fdr_bh": "fdr_bh", "none": None}
_STARS = ((1e-4, "****"), (1e-3, "***"), (1e-2, "**"), (5e-2, "*"))


def significance_stars(p: float) -> str:
    """The paper's convention: '****' p < 0.0001, '***' < 0.001, '**' < 0.01, '*' < 0.05,
    'ns' otherwise (also for an undefined p).

    Examples
    --------
    >>> [significance_stars(p) for p in (0.00001, 0.0005, 0.005, 0.04, 0.05, float("nan"))]
    ['****', '***', '**', '*', 'ns', 'ns']
    """
    if p is None or not np.isfinite(p):
        return "ns"
    for threshold, stars in _STARS:
        if p < threshold:
            return stars
    return "ns"


def posthoc_tests(
    measures: pd.DataFrame,
    *,
    dv: str,
    within: str,
    between: str,
    subject: str,
    padjust: str = "bonf",
) -> pd.DataFrame:
    """All post-hoc comparisons of one dependent variable.

    Parameters
    ----------
    measures : pandas.DataFrame
        Long format, one row per subject x level of ``within`` (e.g.
        :func:`analysis.measures.participant_measures`), complete cases (rows with a NaN
        ``dv`` are ignored pairwise).
    dv, within, between, subject : str
        Column names.
    padjust : {"bonf", "holm", "fdr_bh", "none"}
        Adjustment of the t-tests within each family.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`POSTHOC_COLUMNS`; ``A`` and ``B`` are levels of ``factor``, ``level`` is
        the fixed level of the other factor (or ``"all"``), ``statistic`` is t (A - B), ``df``
        its degrees of freedom, ``stars`` from ``p_adj`` (:func:`significance_stars`).
    """
    _check_posthoc(measures, dv, within, between, subject, padjust)
    data = measures[[subject, between, within, dv]].dropna(subset=[dv])
    within_levels = list(pd.unique(data[within]))
    groups = list(pd.unique(data[between]))
    wide = data.pivot_table(index=subject, columns=within, values=dv, aggfunc="mean")
    group_of = data.drop_duplicates(subject).set_index(subject)[between]

    rows: list[dict] = []
    for group in groups:
        members = wide.loc[group_of.loc[wide.index] == group]
        rows += _paired_family(members, within_levels, within, group, padjust)
    rows += _paired_family(wide, within_levels, within, ALL_LEVELS, padjust)
    for level in within_levels:
        cell = data[data[within] == level]
        rows += _between_family(cell[[between, dv]], groups, between, level, dv, padjust)
    subject_means = data.groupby([subject, between], sort=False)[dv].mean().reset_index()
    rows += _between_family(subject_means[[between, dv]], groups, between, ALL_LEVELS, dv, padjust)

    out = pd.DataFrame(rows)
    out.insert(0, "dv", dv)
    out["stars"] = [significance_stars(p) for p in out["p_adj"]]
    return out[list(POSTHOC_COLUMNS)]


def _paired_family(wide: pd.DataFrame, levels, factor, fixed, padjust) -> list[dict]:
    rows = []
    for a, b in itertools.combinations(levels, 2):
        pair = wide[[a, b]].dropna()
        x, y = pair[a].to_numpy(dtype=float), pair[b].to_numpy(dtype=float)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # identical columns: t is NaN
            test = stats.ttest_rel(x, y)
        rows.append(
            _row(
                "paired t-test",
                factor,
                fixed,
                a,
                b,
                test.statistic,
                len(x) - 1,
                test.pvalue,
                x,
                y,
                paired=True,
            )
        )
    return _adjust(rows, padjust)


def _between_family(cell: pd.DataFrame, groups, factor, fixed, dv, padjust) -> list[dict]:
    values = {g: cell.loc[cell[factor] == g, dv].to_numpy(dtype=float) for g in groups}
    t_rows = []
    for a, b in itertools.combinations(groups, 2):
        x, y = values[a], values[b]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            test = stats.ttest_ind(x, y, equal_var=True)
        t_rows.append(
            _row(
                "t-test",
                factor,
                fixed,
                a,
                b,
                test.statistic,
                len(x) + len(y) - 2,
                test.pvalue,
                x,
                y,
                paired=False,
            )
        )
    tukey_rows = []
    if all(len(v) >= 2 for v in values.values()):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            tukey = pingouin.pairwise_tukey(data=cell, dv=dv, between=factor, effsize="hedges")
        n_total = sum(len(v) for v in values.values())
        for rec in tukey.to_dict(orient="records"):
            tukey_rows.append(
                {
                    "test": "Tukey HSD",
                    "factor": factor,
                    "level": fixed,
                    "A": rec["A"],
                    "B": rec["B"],
                    "statistic": float(rec["T"]),
                    "df": float(n_total - len(groups)),
                    "p_unc": np.nan,
                    "p_adj": float(rec["p_tukey"]),
                    "padjust": "tukey",
                    "mean_A": float(rec["mean_A"]),
                    "mean_B": float(rec["mean_B"]),
                    "hedges_g": float(rec["hedges"]),
                }
            )
    return tukey_rows + _adjust(t_rows, padjust)


def _row(test, factor, fixed, a, b, statistic, df, p, x, y, *, paired) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        g = pingouin.compute_effsize(x, y, paired=paired, eftype="hedges") if len(x) > 1 else np.nan
    return {
        "test": test,
        "factor": factor,
        "level": fixed,
        "A": a,
        "B": b,
        "statistic": float(statistic),
        "df": float(df),
        "p_unc": float(p),
        "mean_A": float(np.mean(x)) if len(x) else np.nan,
        "mean_B": float(np.mean(y)) if len(y) else np.nan,
        "hedges_g": float(g),
    }


def _adjust(rows: list[dict], padjust: str) -> list[dict]:
    if not rows:
        return rows
    p = np.array([r["p_unc"] for r in rows], dtype=float)
    adjusted = p.copy()
    method = _PADJUST[padjust]
    finite = np.isfinite(p)
    if method is not None and finite.any():
        adjusted[finite] = multipletests(p[finite], method=method)[1]
    for row, value in zip(rows, adjusted, strict=True):
        row["p_adj"] = float(value)
        row["padjust"] = padjust
    return rows


def _check_posthoc(measures, dv, within, between, subject, padjust) -> None:
    if not isinstance(measures, pd.DataFrame):
        raise TypeError(f"measures must be a pandas DataFrame, not {type(measures).__name__}")
    for parameter, column in (
        ("dv", dv),
        ("within", within),
        ("between", between),
        ("subject", subject),
    ):
        if column not in measures.columns:
            raise ValueError(f"{parameter}: no column {column!r} in measures")
    if not pd.api.types.is_numeric_dtype(measures[dv]) or pd.api.types.is_bool_dtype(measures[dv]):
        raise ValueError(f"dv: column {dv!r} must be numeric")
    if padjust not in _PADJUST:
        raise ValueError(f"padjust must be one of {', '.join(_PADJUST)}, got {padjust!r}")
    if measures[between].nunique() < 2:
        raise ValueError(f"between: {between!r} has only one group")
    if measures[within].nunique() < 2:
        raise ValueError(f"within: {within!r} needs at least two levels")
