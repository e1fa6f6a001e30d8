"""Post-hoc tests against scipy / statsmodels computed independently in the test."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin
import pytest
from scipy import stats
from statsmodels.stats.multicomp import pairwise_tukeyhsd

from analysis.posthoc import POSTHOC_COLUMNS, posthoc_tests, significance_stars

KW = dict(dv="Scores", within="Time", between="Group", subject="Subject")


def test_stars_convention():
    assert significance_stars(0.00009) == "****"
    assert significance_stars(0.0001) == "***"
    assert significance_stars(0.0009) == "***"
    assert significance_stars(0.001) == "**"
    assert significance_stars(0.0099) == "**"
    assert significance_stars(0.01) == "*"
    assert significance_stars(0.049) == "*"
    assert significance_stars(0.05) == "ns"
    assert significance_stars(float("nan")) == "ns"


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    return posthoc_tests(pingouin.read_dataset("mixed_anova_unbalanced"), **KW)


def test_columns_and_families(table):
    assert table.columns.tolist() == list(POSTHOC_COLUMNS)
    within = table[table["factor"] == "Time"]
    # 4 time points -> 6 pairs, per group (3) and pooled
    assert within.groupby("level").size().to_dict() == {
        "Control": 6,
        "Meditation": 6,
        "Therapy": 6,
        "all": 6,
    }
    between = table[table["factor"] == "Group"]
    # 3 groups -> 3 pairs, Tukey and t-test, per time point (4) and on subject means
    assert len(between) == 3 * 2 * 5
    assert set(table["test"]) == {"paired t-test", "t-test", "Tukey HSD"}


def test_paired_t_tests_with_bonferroni(table):
    df = pingouin.read_dataset("mixed_anova_unbalanced")
    control = df[df["Group"] == "Control"].pivot(index="Subject", columns="Time", values="Scores")
    expected = stats.ttest_rel(control["T0"], control["T1"])
    row = table[(table["level"] == "Control") & (table["A"] == "T0") & (table["B"] == "T1")]
    row = row.iloc[0]
    assert row["statistic"] == pytest.approx(expected.statistic)
    assert row["df"] == len(control) - 1
    assert row["p_unc"] == pytest.approx(expected.pvalue)
    assert row["p_adj"] == pytest.approx(min(1.0, 6 * expected.pvalue))
    assert row["mean_A"] == pytest.approx(control["T0"].mean())
    assert row["stars"] == significance_stars(row["p_adj"])


def test_tukey_matches_statsmodels(table):
    df = pingouin.read_dataset("mixed_anova_unbalanced")
    cell = df[df["Time"] == "T2"]
    sm = pairwise_tukeyhsd(cell["Scores"], cell["Group"])
    first, second = sm._multicomp.pairindices
    pairs = zip(sm.groupsunique[first], sm.groupsunique[second], strict=True)
    expected = dict(zip(pairs, sm.pvalues, strict=True))
    rows = table[(table["test"] == "Tukey HSD") & (table["level"] == "T2")]
    assert len(rows) == 3
    for row in rows.itertuples():
        assert row.p_adj == pytest.approx(expected[(row.A, row.B)], abs=1e-4)
        assert np.isnan(row.p_unc) and row.padjust == "tukey"


def test_group_comparison_on_subject_means(table):
    df = pingouin.read_dataset("mixed_anova_unbalanced")
    means = df.groupby(["Subject", "Group"])["Scores"].mean().reset_index()
    x = means.loc[means["Group"] == "Control", "Scores"]
    y = means.loc[means["Group"] == "Therapy", "Scores"]
    expected = stats.ttest_ind(x, y)
    row = table[
        (table["test"] == "t-test")
        & (table["level"] == "all")
        & (table["A"] == "Control")
        & (table["B"] == "Therapy")
    ].iloc[0]
    assert row["statistic"] == pytest.approx(expected.statistic)
    assert row["p_adj"] == pytest.approx(min(1.0, 3 * expected.pvalue))


def test_options_are_checked():
    df = pingouin.read_dataset("mixed_anova")
    with pytest.raises(ValueError, match="padjust must be one of"):
        posthoc_tests(df, **KW, padjust="sidak")
    with pytest.raises(ValueError, match="only one group"):
        posthoc_tests(df[df["Group"] == "Control"], **KW)
    none = posthoc_tests(df, **KW, padjust="none")
    t = none[none["test"] != "Tukey HSD"]
    np.testing.assert_allclose(t["p_adj"], t["p_unc"])
