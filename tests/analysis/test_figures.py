"""Figures of the report (analysis/figures.py): what is drawn, checked on the artists."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure
from scipy import stats

from analysis.figures import (
    accuracy_figure,
    bar_summary,
    confusion_figure,
    figure_bytes,
    grouped_bars,
    ratings_figure,
    report_figures,
    significant_pairs,
)
from analysis.pipeline import run_analysis
from analysis.simulate import simulate_responses

LABELS = ("anger", "joy", "sadness")
GROUPS = ("original", "synthesized")


@pytest.fixture(scope="module")
def result():
    sim = simulate_responses(
        n_per_group=25,
        groups=GROUPS,
        labels=LABELS,
        clips_per_emotion=3,
        effect={"accuracy": {("synthesized", "joy"): -2.5}},
        rng=np.random.default_rng(11),
    )
    return run_analysis(sim.responses, labels=list(LABELS))


def _long():
    return pd.DataFrame(
        {
            "intended_emotion": ["a"] * 4 + ["b"] * 4,
            "group": ["x", "x", "y", "y"] * 2,
            "accuracy": [0.2, 0.4, 0.5, 0.9, 1.0, 0.6, 0.3, 0.3],
        }
    )


def test_bar_summary_is_mean_and_standard_error_or_t_interval():
    se = bar_summary(_long(), dv="accuracy", error="se").set_index(["intended_emotion", "group"])
    assert se.loc[("a", "y"), "mean"] == pytest.approx(0.7)
    assert se.loc[("a", "y"), "err"] == pytest.approx(stats.sem([0.5, 0.9]))
    assert se.loc[("b", "x"), "n"] == 2
    ci = bar_summary(_long(), dv="accuracy", error="ci95").set_index(["intended_emotion", "group"])
    half = stats.t.ppf(0.975, 1) * stats.sem([0.2, 0.4])
    assert ci.loc[("a", "x"), "err"] == pytest.approx(half)
    with pytest.raises(ValueError, match="`error` must be one of"):
        bar_summary(_long(), dv="accuracy", error="sd")
    with pytest.raises(ValueError, match="column 'valence'"):
        bar_summary(_long(), dv="valence")


def test_brackets_and_chance_line_are_drawn_from_the_tables():
    fig = Figure()
    ax = fig.subplots()
    pairs = pd.DataFrame({"level": ["a"], "A": ["x"], "B": ["y"], "p_adj": [0.003], "stars": ["**"]})
    grouped_bars(
        ax,
        bar_summary(_long(), dv="accuracy"),
        labels=["a", "b"],
        groups=["x", "y"],
        pairs=pairs,
        chance=0.5,
        ylim=(0.0, 1.0),
    )
    assert len(ax.patches) == 4  # 2 emotions x 2 groups
    heights = sorted(round(p.get_height(), 6) for p in ax.patches)
    assert heights == [0.3, 0.3, 0.7, 0.8]
    assert [t.get_text() for t in ax.texts] == ["**"]
    chance = [line for line in ax.lines if np.allclose(line.get_ydata(), 0.5)]
    assert len(chance) == 1
    # the bracket spans the two bars of emotion "a" (x = 0 -/+ a quarter bar width)
    bracket = [line for line in ax.lines if len(line.get_xdata()) == 4]
    assert np.allclose(bracket[0].get_xdata(), [-0.2, -0.2, 0.2, 0.2])


def test_significant_pairs_keep_between_group_t_tests_within_emotions(result):
    pairs = significant_pairs(result.posthoc, dv="accuracy", between="group", labels=result.labels)
    rows = result.posthoc[
        (result.posthoc["dv"] == "accuracy")
        & (result.posthoc["factor"] == "group")
        & (result.posthoc["test"] == "t-test")
        & (result.posthoc["level"] != "all")
    ]
    assert sorted(pairs["level"]) == sorted(rows.loc[rows["p_adj"] < 0.05, "level"])
    assert "joy" in set(pairs["level"])  # the planted drop


def test_accuracy_figure_reads_like_figure_6(result):
    fig = accuracy_figure(result)
    (ax,) = fig.axes
    assert len(ax.patches) == len(LABELS) * len(GROUPS)
    assert [t.get_text() for t in ax.get_xticklabels()] == list(LABELS)
    assert any(np.allclose(line.get_ydata(), 1 / len(LABELS)) for line in ax.lines)
    n_sig = len(significant_pairs(result.posthoc, dv="accuracy", between="group", labels=result.labels))
    assert len(ax.texts) == n_sig >= 1
    assert [t.get_text() for t in ax.get_legend().get_texts()][-2:] == list(GROUPS)


def test_ratings_figure_has_valence_and_arousal_panels(result):
    fig = ratings_figure(result, error="ci95")
    assert [ax.get_ylabel() for ax in fig.axes] == ["Mean valence (1-7)", "Mean arousal (1-7)"]
    for ax in fig.axes:
        assert ax.get_ylim()[0] == 0.0 and ax.get_ylim()[1] >= 7.0


def test_confusion_figure_annotates_every_cell():
    matrix = pd.DataFrame([[0.7, 0.3], [0.25, 0.75]], index=["a$1", "b"], columns=["a$1", "b"])
    fig = confusion_figure(matrix, title="g")
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert texts == ["70", "30", "25", "75"]
    assert fig.axes[0].get_yticklabels()[0].get_text() == r"a\$1"  # literal, not mathtext
    assert figure_bytes(fig, fmt="png").startswith(b"\x89PNG")


def test_report_figures_render_to_png_and_svg(result):
    figures = report_figures(result)
    assert list(figures) == ["accuracy", "ratings", "confusion_1", "confusion_2"]
    svg = figure_bytes(figures["accuracy"], fmt="svg")
    assert svg.lstrip().startswith(b"<?xml") and b"<dc:date>" not in svg
