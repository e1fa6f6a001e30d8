"""Measures on a hand-made export whose answers are worked out by hand below."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis import measures
from analysis.io import load_responses

LABELS = ["anger", "joy", "sadness"]
# participant p1 (group g1): clips anger-1, joy-1, sadness-1, each shown twice.
#   anger-1: anger, anger      joy-1: joy, anger      sadness-1: sadness, sadness
# participant p2 (group g2): says "anger" to everything.
ANSWERS = {
    ("p1", "anger-1"): ["anger", "anger"],
    ("p1", "joy-1"): ["joy", "anger"],
    ("p1", "sadness-1"): ["sadness", "sadness"],
    ("p2", "anger-1"): ["anger", "anger"],
    ("p2", "joy-1"): ["anger", "anger"],
    ("p2", "sadness-1"): ["anger", "anger"],
}
RATINGS = {"anger": (2, 6), "joy": (6, 5), "sadness": (2, 2)}


def _export() -> pd.DataFrame:
    rows = []
    for (participant, clip), choices in ANSWERS.items():
        intended = clip.split("-")[0]
        for rep, chosen in enumerate(choices, start=1):
            valence, arousal = RATINGS[chosen]
            rows.append(
                {
                    "study": "s",
                    "group": {"p1": "g1", "p2": "g2"}[participant],
                    "participant": participant,
                    "age": 30,
                    "gender": "female",
                    "clip": clip,
                    "intended_emotion": intended,
                    "source": "mocap",
                    "representation": "stick-figure",
                    "repetition": rep,
                    "position": len(rows) + 1,
                    "chosen_emotion": chosen,
                    "correct": chosen == intended,
                    "valence": valence + rep - 1,
                    "arousal": arousal,
                    "response_ms": 2000,
                    "watched_to_end": True,
                    "served_at": "2026-01-01T10:00:00Z",
                    "answered_at": "2026-01-01T10:00:05Z",
                }
            )
    return load_responses(pd.DataFrame(rows))


@pytest.fixture()
def export() -> pd.DataFrame:
    return _export()


def test_participant_measures(export):
    m = measures.participant_measures(export, labels=LABELS).set_index(["participant", "intended_emotion"])
    assert m.columns.tolist() == ["group", "accuracy", "valence", "arousal", "n"]
    assert m.loc[("p1", "joy"), "accuracy"] == 0.5  # one of two presentations right
    assert m.loc[("p1", "anger"), "accuracy"] == 1.0
    assert m.loc[("p2", "sadness"), "accuracy"] == 0.0
    assert m.loc[("p1", "joy"), "n"] == 2
    # valence of p1 on joy: joy (6) then anger (2 + 1 for the second repetition) -> 4.5
    assert m.loc[("p1", "joy"), "valence"] == 4.5
    assert m.loc[("p1", "joy"), "arousal"] == 5.5


def test_missing_cell_is_an_explicit_row(export):
    partial = export[~((export["participant"] == "p2") & (export["intended_emotion"] == "joy"))]
    m = measures.participant_measures(partial, labels=LABELS)
    row = m[(m["participant"] == "p2") & (m["intended_emotion"] == "joy")].iloc[0]
    assert row["n"] == 0 and np.isnan(row["accuracy"])


def test_confusion_matrix(export):
    cm = measures.confusion_matrix(export, labels=LABELS)
    assert set(cm) == {"g1", "g2"}
    np.testing.assert_array_equal(cm["g1"].to_numpy(), [[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    counts = measures.confusion_matrix(export, labels=LABELS, normalize=False)
    assert counts["g2"].loc["joy", "anger"] == 2
    assert cm["g1"].index.name == "intended_emotion"
    assert cm["g1"].columns.name == "chosen_emotion"


def test_clip_accuracy(export):
    clips = measures.clip_accuracy(export).set_index(["group", "clip"])
    assert clips.loc[("g1", "joy-1"), "accuracy"] == 0.5
    assert clips.loc[("g2", "joy-1"), "modal_choice"] == "anger"
    assert clips.loc[("g1", "joy-1"), "modal_choice"] == "anger"  # tie -> alphabetical first
    assert clips.loc[("g1", "joy-1"), "n"] == 2


def test_test_retest(export):
    tr = measures.test_retest(export).set_index("participant")
    assert tr.loc["p1", "n_pairs"] == 3
    assert tr.loc["p1", "identical"] == pytest.approx(2 / 3)
    # first answers (anger, joy, sadness) vs second (anger, anger, sadness):
    # po = 2/3, pe = (1/3 * 2/3) + (1/3 * 0) + (1/3 * 1/3) = 1/3 -> kappa = 0.5
    assert tr.loc["p1", "kappa"] == pytest.approx(0.5)
    assert tr.loc["p2", "identical"] == 1.0
    assert np.isnan(tr.loc["p2", "kappa"])  # a single category: undefined
    # valence: first (2, 6, 2), second (3, 3, 3): constant, so no correlation
    assert np.isnan(tr.loc["p1", "valence_r"])
    # arousal: first (6, 5, 2), second (6, 6, 2)
    expected = stats.pearsonr([6, 5, 2], [6, 6, 2]).statistic
    assert tr.loc["p1", "arousal_r"] == pytest.approx(expected)


def test_accuracy_vs_chance(export):
    t = measures.accuracy_vs_chance(export, labels=LABELS)
    assert set(t["method"]) == {"ttest"} and (t["chance"] == 1 / 3).all()
    b = measures.accuracy_vs_chance(export, labels=LABELS, method="binomial").set_index(
        ["group", "intended_emotion"]
    )
    assert b.loc[("g1", "joy"), "statistic"] == 1 and b.loc[("g1", "joy"), "n"] == 2
    expected = stats.binomtest(2, 2, 1 / 3, alternative="greater").pvalue  # (1/3)^2
    assert b.loc[("g1", "anger"), "p"] == pytest.approx(expected) == pytest.approx(1 / 9)
    with pytest.raises(ValueError, match="method must be"):
        measures.accuracy_vs_chance(export, labels=LABELS, method="z")


def test_accuracy_vs_chance_ttest_on_participants():
    rng = np.random.default_rng(3)
    from analysis.simulate import simulate_responses

    sim = simulate_responses(n_per_group=6, groups=["a", "b"], labels=LABELS, rng=rng)
    t = measures.accuracy_vs_chance(sim.responses, labels=LABELS).set_index(["group", "intended_emotion"])
    m = measures.participant_measures(sim.responses, labels=LABELS)
    acc = m[(m["group"] == "a") & (m["intended_emotion"] == "joy")]["accuracy"]
    expected = stats.ttest_1samp(acc, 1 / 3, alternative="greater")
    assert t.loc[("a", "joy"), "p"] == pytest.approx(expected.pvalue)
    assert t.loc[("a", "joy"), "df"] == 5


def test_unbiased_hit_rate(export):
    hu = measures.unbiased_hit_rate(export, labels=LABELS).set_index(["participant", "intended_emotion"])
    # p1: anger shown 2, answered 3 times (2 right): Hu = 2^2 / (2 * 3) = 2/3
    assert hu.loc[("p1", "anger"), "hu"] == pytest.approx(2 / 3)
    # joy: 1 hit, shown 2, answered 1: Hu = 1 / 2
    assert hu.loc[("p1", "joy"), "hu"] == pytest.approx(0.5)
    # p2 answers anger to all 6: raw hit rate on anger is 1, Hu = 2^2 / (2 * 6) = 1/3
    assert hu.loc[("p2", "anger"), "hu"] == pytest.approx(1 / 3)
    assert hu.loc[("p2", "joy"), "hu"] == 0.0
    # chance proportion of p2 for anger: (2/6) * (6/6)
    assert hu.loc[("p2", "anger"), "chance"] == pytest.approx(1 / 3)
    assert hu.loc[("p2", "anger"), "hu_minus_chance"] == pytest.approx(0.0)


def test_labels_are_checked(export):
    with pytest.raises(ValueError, match="not in labels: sadness"):
        measures.participant_measures(export, labels=["anger", "joy"])
