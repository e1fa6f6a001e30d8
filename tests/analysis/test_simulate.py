"""The crowd simulator, and the whole analysis chain validated on data with known truth.

Chain: agreement (leave-one-out kappa) -> Tukey fences within group (k = 1.5) -> measures
per participant x emotion -> mixed ANOVA (Greenhouse-Geisser "if necessary").
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.agreement import participant_agreement
from analysis.anova import mixed_anova
from analysis.io import REQUIRED_COLUMNS, load_responses
from analysis.measures import participant_measures
from analysis.outliers import tukey_filter
from analysis.simulate import Rater, Trial, answer, crowd_model, simulate_responses

LABELS = ["anger", "joy", "sadness", "fear", "neutral"]
GROUPS = ["captured", "synthesized"]
# Planted: joy is much harder and anger easier in the synthesized group (accuracy, logits),
# and synthesized joy looks less pleasant (valence, scale points).
PLANTED = {
    "accuracy": {("synthesized", "joy"): -1.5, ("synthesized", "anger"): 1.0},
    "valence": {("synthesized", "joy"): -1.0},
}


@pytest.fixture()
def seed() -> int:
    return 20260105


def pipeline(responses: pd.DataFrame, labels=LABELS, dvs=("accuracy",)):
    """The chain of the module docstring; returns the participant flags and the ANOVAs."""
    flags = tukey_filter(participant_agreement(responses, labels=labels))
    kept = responses[responses["participant"].isin(flags.loc[~flags["excluded"], "participant"])]
    measures = participant_measures(kept, labels=labels)
    anovas = {
        dv: mixed_anova(measures, dv=dv, within="intended_emotion", between="group", subject="participant")
        for dv in dvs
    }
    return flags, anovas


def test_export_format(seed):
    sim = simulate_responses(
        n_per_group=4, groups=GROUPS, labels=LABELS, clips_per_emotion=3, rng=np.random.default_rng(seed)
    )
    r = sim.responses
    assert r.columns.tolist() == list(REQUIRED_COLUMNS)
    loaded = load_responses(r)
    assert len(loaded) == 2 * 4 * 5 * 3 * 2
    per = r.groupby(["participant", "clip"]).size()
    assert (per == 2).all()  # every clip twice
    for _, rows in r.groupby("participant"):
        assert sorted(rows["position"]) == list(range(1, 31))
        assert rows["group"].nunique() == 1
    assert (r["correct"] == (r["chosen_emotion"] == r["intended_emotion"])).all()
    assert r["valence"].between(1, 7).all() and r["arousal"].between(1, 7).all()
    assert sim.random_clickers <= set(r["participant"])


def test_seeded_and_reproducible(seed):
    kw = dict(n_per_group=3, groups=GROUPS, labels=LABELS)
    a = simulate_responses(**kw, rng=np.random.default_rng(seed))
    b = simulate_responses(**kw, rng=np.random.default_rng(seed))
    c = simulate_responses(**kw, rng=np.random.default_rng(seed + 1))
    pd.testing.assert_frame_equal(a.responses, b.responses)
    assert a.random_clickers == b.random_clickers
    assert not a.responses["chosen_emotion"].equals(c.responses["chosen_emotion"])


def test_answer_per_response(seed):
    rng = np.random.default_rng(seed)
    model = crowd_model(labels=LABELS, groups=GROUPS, rng=rng)
    trial = model.trial("joy-1", group="captured")
    assert isinstance(trial, Trial) and trial.intended_emotion == "joy"
    clicker = Rater("p1", "captured", random_clicker=True)
    diligent = Rater("p2", "captured", random_clicker=False, diligence=3.0)
    clicks = [answer(trial, clicker, rng) for _ in range(2000)]
    reads = [answer(trial, diligent, rng) for _ in range(500)]
    assert set(clicks[0]) == {"emotion", "valence", "arousal", "response_ms", "watched_to_end"}
    assert {c["emotion"] for c in clicks} == set(LABELS)
    share = np.mean([c["emotion"] == "joy" for c in clicks])
    assert stats.binomtest(int(share * 2000), 2000, 1 / 5).pvalue > 0.001  # chance
    assert np.mean([c["emotion"] == "joy" for c in reads]) > 0.9
    assert np.mean([c["valence"] for c in reads]) > 5  # joy is pleasant
    assert all(1 <= c["valence"] <= 7 and 1 <= c["arousal"] <= 7 for c in clicks)


def test_bad_parameters(seed):
    rng = np.random.default_rng(seed)
    with pytest.raises(ValueError, match="n_per_group"):
        simulate_responses(n_per_group=0, groups=GROUPS, labels=LABELS, rng=rng)
    with pytest.raises(ValueError, match="not a \\(group, emotion\\) pair"):
        simulate_responses(
            n_per_group=2,
            groups=GROUPS,
            labels=LABELS,
            rng=rng,
            effect={"accuracy": {("nobody", "joy"): 1.0}},
        )
    with pytest.raises(ValueError, match="random_clicker_share"):
        simulate_responses(n_per_group=2, groups=GROUPS, labels=LABELS, rng=rng, random_clicker_share=1.0)


def test_pipeline_recovers_planted_interaction_and_flags_clickers(seed):
    """The paper's first study: 5 emotions x 5 clips x 2 presentations = 50 responses each."""
    rng = np.random.default_rng(seed)
    n_sims, found = 10, {"accuracy": 0, "valence": 0}
    clickers = flagged_clickers = diligent = flagged_diligent = 0
    for _ in range(n_sims):
        sim = simulate_responses(
            n_per_group=25, groups=GROUPS, labels=LABELS, clips_per_emotion=5, effect=PLANTED, rng=rng
        )
        flags, anovas = pipeline(sim.responses, dvs=("accuracy", "valence"))
        for dv, res in anovas.items():
            found[dv] += bool(res.p["interaction"] < 0.05)
        is_clicker = flags["participant"].isin(sim.random_clickers)
        clickers += is_clicker.sum()
        flagged_clickers += (is_clicker & flags["excluded"]).sum()
        diligent += (~is_clicker).sum()
        flagged_diligent += (~is_clicker & flags["excluded"]).sum()
    print(
        f"planted interaction found in {found} of {n_sims} studies; random clickers "
        f"flagged {flagged_clickers}/{clickers}, diligent raters flagged "
        f"{flagged_diligent}/{diligent}"
    )
    assert found == {"accuracy": n_sims, "valence": n_sims}
    assert clickers >= 30  # enough planted clickers for the recall to mean something
    assert flagged_clickers / clickers >= 0.9
    assert flagged_diligent / diligent <= 0.05


def test_pipeline_false_positive_rate_under_the_null(seed):
    """200 studies with no group difference: the interaction is significant at 0.05 about 5 %
    of the time (two-sided binomial test at 0.001), and its p-values are uniform.

    The group effect is only nominal with one Tukey fence over everyone: fences within each
    group (the paper's rule) make it liberal (9 to 13 % in larger runs; Bakker & Wicherts
    2014): printed here, and documented in ``analysis/outliers.py``.
    """
    rng = np.random.default_rng(seed)
    n_sims, labels = 200, LABELS[:4]
    p = np.empty((n_sims, 3))
    for i in range(n_sims):
        sim = simulate_responses(n_per_group=8, groups=GROUPS, labels=labels, rng=rng)
        scores = participant_agreement(sim.responses, labels=labels)
        within = _anova_after(sim.responses, tukey_filter(scores), labels)
        pooled = _anova_after(sim.responses, tukey_filter(scores, group_col=None), labels)
        p[i] = [within.p["interaction"], within.p["group"], pooled.p["group"]]
    hits = (p < 0.05).sum(axis=0)
    print(
        f"null false-positive rate at 0.05 over {n_sims} studies: interaction "
        f"{hits[0] / n_sims:.3f}; group {hits[1] / n_sims:.3f} (fences within groups), "
        f"{hits[2] / n_sims:.3f} (one fence)"
    )
    assert stats.binomtest(int(hits[0]), n_sims, 0.05).pvalue > 0.001, hits
    assert stats.binomtest(int(hits[2]), n_sims, 0.05).pvalue > 0.001, hits
    assert stats.kstest(p[:, 0], "uniform").pvalue > 0.001


def _anova_after(responses, flags, labels):
    kept = responses[responses["participant"].isin(flags.loc[~flags["excluded"], "participant"])]
    measures = participant_measures(kept, labels=labels)
    return mixed_anova(
        measures, dv="accuracy", within="intended_emotion", between="group", subject="participant"
    )
