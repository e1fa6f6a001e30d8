"""Two-way mixed ANOVA (one between-subject factor, one within-subject factor).

Sums of squares, F and uncorrected p come from :func:`pingouin.mixed_anova` (type II sums
of squares for unbalanced groups, as JASP/R car). The sphericity part is computed here, by
hand, on purpose: pingouin before 0.7 took the mixed design's Greenhouse-Geisser epsilon
from the covariance of a within-only ANOVA that ignores the groups, which counts group
differences as departures from sphericity. :func:`pooled_within_covariance`,
:func:`gg_epsilon` and :func:`mauchly_test` are the small numpy functions that do it right
(the pooled within-group covariance, as SPSS, R ``car::Anova`` and ``afex``); the tests check
them against pingouin 0.7 and against R on published data.
"""

from __future__ import annotations

import warnings
from collections.abc import Hashable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import pingouin
from scipy import stats

__all__ = [
    "TABLE_COLUMNS",
    "MixedAnovaResult",
    "Sphericity",
    "gg_epsilon",
    "mauchly_test",
    "mixed_anova",
    "pooled_within_covariance",
]

#: Columns of :attr:`MixedAnovaResult.table`, in order.
TABLE_COLUMNS: tuple[str, ...] = (
    "source",
    "df1",
    "df2",
    "F",
    "p_unc",
    "eps",
    "df1_gg",
    "df2_gg",
    "p_gg",
    "n2",
    "np2",
    "ges",
)
INTERACTION = "interaction"
_NAN_POLICIES = ("listwise", "raise")


@dataclass(frozen=True)
class Sphericity:
    """Mauchly's test of sphericity and the Greenhouse-Geisser epsilon.

    Attributes
    ----------
    W : float
        Mauchly's W, in (0, 1]; 1 means spherical.
    chi2 : float
        The chi-square statistic ``-df_resid * rho * log(W)``.
    df : int
        Its degrees of freedom, ``d (d + 1) / 2 - 1`` for ``d = k - 1`` contrasts.
    p : float
        The p-value with the second-order correction (Anderson 2003, as R).
    eps : float
        Greenhouse-Geisser epsilon, in [1 / d, 1].
    """

    W: float
    chi2: float
    df: int
    p: float
    eps: float

    def as_dict(self) -> dict[str, float]:
        """Return ``{"W", "chi2", "df", "p"}`` (the JSON block of ``python -m analysis anova``)."""
        return {"W": self.W, "chi2": self.chi2, "df": self.df, "p": self.p}


@dataclass(frozen=True)
class MixedAnovaResult:
    """Result of :func:`mixed_anova`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per effect (the between factor's name, the within factor's name,
        ``"interaction"``), columns :data:`TABLE_COLUMNS`. ``eps``, ``df1_gg``, ``df2_gg`` and
        ``p_gg`` are always filled for the within factor and the interaction (whether or not
        the correction is applied) and NaN for the between factor.
    sphericity : dict
        ``{"W", "chi2", "df", "p"}`` of Mauchly's test on the within factor.
    corrected : bool
        Whether the Greenhouse-Geisser correction is applied to the within factor and the
        interaction.
    p : pandas.Series
        The p-value to report per source: ``p_gg`` where corrected, else ``p_unc``.
    eps : float
        Greenhouse-Geisser epsilon of the within factor.
    correction : str or bool
        The rule requested: ``"auto"`` (correct if Mauchly's test rejects at ``alpha``),
        ``True`` (always) or ``False`` (never).
    alpha : float
        Level of Mauchly's test under ``"auto"``.
    n_subjects : dict
        Number of subjects analysed per level of the between factor.
    dropped_subjects : tuple
        Subjects left out by listwise deletion (a missing cell), in their original order.
    """

    table: pd.DataFrame
    sphericity: dict[str, float]
    corrected: bool
    p: pd.Series
    eps: float
    correction: str | bool
    alpha: float
    n_subjects: dict[Hashable, int]
    dropped_subjects: tuple[Hashable, ...] = field(default=())

    def as_dict(self) -> dict[str, object]:
        """Return ``{"effects": [...], "sphericity": {...}}`` with plain floats (NaN -> None)."""
        effects = [
            {key: _plain(value) for key, value in row.items()} for row in self.table.to_dict(orient="records")
        ]
        return {
            "effects": effects,
            "sphericity": {key: _plain(value) for key, value in self.sphericity.items()},
        }


def pooled_within_covariance(wide: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Pooled within-group covariance of the repeated measures.

    Parameters
    ----------
    wide : array of shape (n_subjects, k)
        One row per subject, one column per level of the within factor, no missing values.
    groups : array of shape (n_subjects,)
        The between-subject group of each row.

    Returns
    -------
    array of shape (k, k)
        ``R.T @ R / (n_subjects - n_groups)`` where ``R`` is ``wide`` minus the mean of the
        subject's group: the error covariance of the multivariate linear model
        ``Y ~ group`` (R ``SSD(lm(Y ~ group)) / df``).
    """
    wide = np.asarray(wide, dtype=float)
    codes, _ = pd.factorize(np.asarray(groups))
    n_groups = codes.max() + 1
    means = np.stack([wide[codes == g].mean(axis=0) for g in range(n_groups)])
    residuals = wide - means[codes]
    return residuals.T @ residuals / (wide.shape[0] - n_groups)


def _orthonormal_contrasts(k: int) -> np.ndarray:
    """(k, k - 1) orthonormal basis orthogonal to the constant (W and epsilon do not depend
    on which basis)."""
    q, _ = np.linalg.qr(np.column_stack([np.ones(k), np.eye(k)[:, : k - 1]]))
    return q[:, 1:]


def gg_epsilon(covariance: np.ndarray) -> float:
    """Greenhouse-Geisser epsilon of a (k, k) covariance of repeated measures.

    Parameters
    ----------
    covariance : array of shape (k, k)
        For a mixed design, the pooled within-group covariance
        (:func:`pooled_within_covariance`), not the total covariance.

    Returns
    -------
    float
        ``tr(M)^2 / (d tr(M M))`` with ``M = C' S C`` the covariance of ``d = k - 1``
        orthonormal contrasts (Greenhouse & Geisser 1959; Box 1954); 1 when ``k = 2``.

    Examples
    --------
    >>> gg_epsilon(np.eye(3))
    1.0
    """
    k = np.shape(covariance)[0]
    if k <= 2:
        return 1.0
    contrasts = _orthonormal_contrasts(k)
    m = contrasts.T @ np.asarray(covariance, dtype=float) @ contrasts
    return float(min(np.trace(m) ** 2 / ((k - 1) * np.trace(m @ m)), 1.0))


def mauchly_test(covariance: np.ndarray, *, df_resid: int) -> Sphericity:
    """Mauchly's test of sphericity on a (k, k) covariance of repeated measures.

    Parameters
    ----------
    covariance : array of shape (k, k)
        For a mixed design, the pooled within-group covariance.
    df_resid : int
        Residual degrees of freedom of that covariance: ``n_subjects - n_groups``.

    Returns
    -------
    Sphericity
        W, chi2, df, p and the Greenhouse-Geisser epsilon.

    Notes
    -----
    ``W = det(M) / (tr(M) / d)^d`` on the contrast covariance ``M`` (d = k - 1), ``chi2 =
    -n rho log W`` with ``rho = 1 - (2d^2 + d + 2) / (6 d n)``, and ``p = P1 + w2 (P2 - P1)``
    with the second-order term ``w2`` of Anderson (2003, sec. 10.7) exactly as R
    ``car:::mauchly`` writes it (``3k`` rather than ``3d`` in its last factor), so p matches
    ``car::Anova``, ``afex`` and JASP. With two levels (d = 1) sphericity holds trivially:
    W = 1, chi2 = 0, df = 0, p = 1.
    """
    k = np.shape(covariance)[0]
    if df_resid < 1:
        raise ValueError(f"df_resid must be a positive integer, got {df_resid}")
    if k <= 2:
        return Sphericity(W=1.0, chi2=0.0, df=0, p=1.0, eps=1.0)
    d = k - 1
    contrasts = _orthonormal_contrasts(k)
    m = contrasts.T @ np.asarray(covariance, dtype=float) @ contrasts
    sign, logdet = np.linalg.slogdet(m)
    log_w = logdet - d * np.log(np.trace(m) / d) if sign > 0 else -np.inf
    n = float(df_resid)
    rho = 1 - (2 * d**2 + d + 2) / (6 * d * n)
    w2 = (d + 2) * (d - 1) * (d - 2) * (2 * d**3 + 6 * d**2 + 3 * k + 2) / (288 * (n * d * rho) ** 2)
    chi2 = -n * rho * log_w
    dof = d * (d + 1) // 2 - 1
    p1 = stats.chi2.sf(chi2, dof)
    p2 = stats.chi2.sf(chi2, dof + 4)
    p = float(np.clip(p1 + w2 * (p2 - p1), 0.0, 1.0))
    return Sphericity(W=float(np.exp(log_w)), chi2=float(chi2), df=int(dof), p=p, eps=gg_epsilon(covariance))


def mixed_anova(
    data: pd.DataFrame,
    *,
    dv: str,
    within: str,
    between: str,
    subject: str,
    correction: str | bool = "auto",
    alpha: float = 0.05,
    nan_policy: str = "listwise",
) -> MixedAnovaResult:
    """Two-way mixed ANOVA with Mauchly's test and the Greenhouse-Geisser correction.

    Parameters
    ----------
    data : pandas.DataFrame
        Long format, one row per subject x level of ``within``.
    dv, within, between, subject : str
        Column names: the dependent variable (numeric), the within-subject factor, the
        between-subject factor and the subject identifier.
    correction : {"auto", True, False}
        ``"auto"``: apply the Greenhouse-Geisser correction "if necessary", i.e. when
        Mauchly's test rejects sphericity at ``alpha``; ``True``: always; ``False``: never.
        With two within levels epsilon is 1 and nothing is corrected.
    alpha : float
        Level of Mauchly's test, in (0, 1).
    nan_policy : {"listwise", "raise"}
        A subject with a missing cell (a NaN ``dv`` or no row for a level) is dropped
        entirely (``"listwise"``, complete-case analysis as JASP/SPSS; the dropped subjects
        are returned) or raises ``ValueError`` (``"raise"``).

    Returns
    -------
    MixedAnovaResult

    Notes
    -----
    Effect sizes (Bakeman 2005; Olejnik & Algina 2003): eta-squared ``n2 = SS_effect /
    SS_total``; partial eta-squared ``np2 = SS_effect / (SS_effect + SS_error)`` with the
    effect's own error term; generalised eta-squared ``ges = SS_effect / (SS_effect +
    SS_subjects_within_groups + SS_within_error)``, every factor being manipulated. The same
    epsilon corrects the within factor and the interaction: ``df1_gg = eps df1``,
    ``df2_gg = eps df2``.

    Examples
    --------
    >>> df = pingouin.read_dataset("mixed_anova")
    >>> res = mixed_anova(df, dv="Scores", within="Time", between="Group", subject="Subject")
    >>> res.table[["source", "df1", "df2", "F"]].round(3)
            source  df1  df2      F
    0        Group    1   58  5.052
    1         Time    2  116  4.027
    2  interaction    2  116  2.728
    """
    _check_mixed_anova(data, dv, within, between, subject, correction, alpha, nan_policy)
    frame = data[[subject, between, within, dv]].copy()
    if isinstance(frame[within].dtype, pd.CategoricalDtype):
        frame[within] = frame[within].cat.remove_unused_categories()
    # One row per subject x level is checked above, so unstacking loses nothing; a subject
    # without a row for some level gets a NaN cell.
    wide = frame.set_index([subject, within])[dv].unstack(within).sort_index()
    complete = wide.notna().all(axis=1)
    dropped = tuple(wide.index[~complete])
    if dropped and nan_policy == "raise":
        raise ValueError(
            f"data: subject {dropped[0]!r} has a missing cell of {within} "
            f"({len(dropped)} such subjects); pass nan_policy='listwise' to drop them"
        )
    wide = wide[complete]
    groups_of = frame.drop_duplicates(subject).set_index(subject)[between]
    groups = groups_of.loc[wide.index].to_numpy()
    n_subjects = pd.Series(groups).value_counts(sort=False).to_dict()
    if len(n_subjects) < 2:
        raise ValueError(f"data: {between} needs at least two groups with complete subjects")
    if wide.shape[0] - len(n_subjects) < 1:
        raise ValueError("data: too few subjects (need more subjects than groups)")

    long = wide.melt(ignore_index=False, value_name=dv).reset_index()
    long[between] = groups_of.loc[long[subject]].to_numpy()
    with warnings.catch_warnings():
        # pingouin 0.7.0 calls dropna(inplace=True), deprecated in pandas 3.1: not our concern.
        warnings.filterwarnings("ignore", message=".*inplace keyword", category=DeprecationWarning)
        aov = pingouin.mixed_anova(
            data=long, dv=dv, within=within, between=between, subject=subject, correction=False
        )
    ss = aov["SS"].to_numpy(dtype=float)
    df1 = aov["DF1"].to_numpy(dtype=np.int64)
    df2 = aov["DF2"].to_numpy(dtype=np.int64)
    fval = aov["F"].to_numpy(dtype=float)
    values = long[dv].to_numpy(dtype=float)
    ss_total = float(((values - values.mean()) ** 2).sum())
    ss_error_all = ss_total - ss.sum()  # subjects within groups + within-subject error

    covariance = pooled_within_covariance(wide.to_numpy(), groups)
    spher = mauchly_test(covariance, df_resid=int(df2[0]))
    k = wide.shape[1]
    if correction == "auto":
        corrected = bool(k > 2 and spher.p <= alpha)
    else:
        corrected = bool(correction) and k > 2

    eps = np.array([np.nan, spher.eps, spher.eps])
    df1_gg, df2_gg = df1 * eps, df2 * eps
    p_gg = stats.f.sf(fval, df1_gg, df2_gg)
    table = pd.DataFrame(
        {
            "source": [between, within, INTERACTION],
            "df1": df1,
            "df2": df2,
            "F": fval,
            "p_unc": aov["p_unc"].to_numpy(dtype=float),
            "eps": eps,
            "df1_gg": df1_gg,
            "df2_gg": df2_gg,
            "p_gg": p_gg,
            "n2": ss / ss_total,
            "np2": aov["np2"].to_numpy(dtype=float),
            "ges": ss / (ss + ss_error_all),
        },
        columns=list(TABLE_COLUMNS),
    )
    reported = table["p_unc"].copy()
    if corrected:
        reported.iloc[1:] = table["p_gg"].iloc[1:]
    return MixedAnovaResult(
        table=table,
        sphericity=spher.as_dict(),
        corrected=corrected,
        p=pd.Series(reported.to_numpy(), index=table["source"], name="p"),
        eps=spher.eps,
        correction=correction,
        alpha=alpha,
        n_subjects=n_subjects,
        dropped_subjects=dropped,
    )


def _check_mixed_anova(data, dv, within, between, subject, correction, alpha, nan_policy) -> None:
    if not isinstance(data, pd.DataFrame):
        raise TypeError(f"data must be a pandas DataFrame, not {type(data).__name__}")
    names = {"dv": dv, "within": within, "between": between, "subject": subject}
    for parameter, column in names.items():
        if column not in data.columns:
            raise ValueError(f"{parameter}: no column {column!r} in data")
    if len(set(names.values())) < 4:
        raise ValueError("dv, within, between and subject must be four different columns")
    if INTERACTION in (within, between):
        raise ValueError(f"within/between: a factor cannot be named {INTERACTION!r}")
    if not pd.api.types.is_numeric_dtype(data[dv]) or pd.api.types.is_bool_dtype(data[dv]):
        raise ValueError(f"dv: column {dv!r} must be numeric, it is {data[dv].dtype}")
    if not (isinstance(correction, (bool, np.bool_)) or correction == "auto"):
        raise ValueError(f"correction must be 'auto', True or False, got {correction!r}")
    if not (isinstance(alpha, (int, float)) and 0 < alpha < 1):
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    if nan_policy not in _NAN_POLICIES:
        raise ValueError(f"nan_policy must be 'listwise' or 'raise', got {nan_policy!r}")
    for column in (within, between, subject):
        if data[column].isna().any():
            raise ValueError(f"data: column {column!r} has missing values")
    if data[within].nunique() < 2:
        raise ValueError(f"within: {within!r} needs at least two levels")
    if data[between].nunique() < 2:
        raise ValueError(
            f"between: {between!r} has only one group ({data[between].iloc[0]!r}); "
            "a mixed ANOVA needs at least two"
        )
    groups_per_subject = data.groupby(subject, observed=True)[between].nunique()
    if (groups_per_subject > 1).any():
        bad = groups_per_subject[groups_per_subject > 1].index[0]
        raise ValueError(f"subject: {bad!r} appears in more than one level of {between!r}")
    cells = data.groupby([subject, within], observed=True).size()
    if (cells > 1).any():
        (who, level) = cells[cells > 1].index[0]
        raise ValueError(
            f"data: {int(cells.max())} rows for subject {who!r} at {within}={level!r}; "
            "pass one row per subject x within level (aggregate first)"
        )


def _plain(value: object) -> object:
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return None if np.isnan(value) else float(value)
    return value
