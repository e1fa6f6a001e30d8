import numpy as np
import pytest

from studies.designs import RecordInfo, study1_sets, study2_records

EMOTIONS = ["happiness", "neutral", "relaxedness", "sadness", "stress"]


def records(actors=("a", "b"), actions=("walk", "wave", "bow", "pick"), reps=2):
    out, i = [], 0
    for actor in actors:
        for action in actions:
            for emotion in EMOTIONS:
                for rep in range(1, reps + 1):
                    out.append(RecordInfo(i, actor, action, emotion, rep))
                    i += 1
    return out


@pytest.mark.parametrize("seed", range(20))
def test_study1_sets_follow_the_papers_rules(seed):
    recs = records()
    sets = study1_sets(recs, rng=np.random.default_rng(seed))
    assert len(sets) == 5
    used = [r for s in sets for r in s]
    assert len(used) == len({r.id for r in used}) == 2 * 4 * 5  # one repetition each
    assert all(r.repetition == 1 for r in used)
    for s in sets:
        assert {r.emotion for r in s} == set(EMOTIONS)
        assert len({r.actor for r in s}) >= 2 and len({r.action for r in s}) >= 2
        assert len(s) <= 25
    sizes = [len(s) for s in sets]
    assert max(sizes) - min(sizes) <= 1


def test_study1_refuses_a_database_too_small_with_the_reason():
    with pytest.raises(ValueError, match="fewer than 5"):
        study1_sets(records(actors=("a",), actions=("walk", "wave")), rng=np.random.default_rng(0))


def test_study1_single_actor_database_still_splits():
    sets = study1_sets(
        records(actors=("a",), actions=("w", "x", "y", "z", "v")), rng=np.random.default_rng(0)
    )
    assert all({r.emotion for r in s} == set(EMOTIONS) for s in sets)


def test_study2_picks_two_records_per_emotion_of_one_actor():
    picked = study2_records(records(), actor="a", emotions=EMOTIONS, rng=np.random.default_rng(3))
    assert set(picked) == set(EMOTIONS)
    for emotion, rs in picked.items():
        assert len(rs) == 2 and len({r.action for r in rs}) == 2
        assert all(r.actor == "a" and r.emotion == emotion for r in rs)
    with pytest.raises(ValueError, match="actor 'zz'"):
        study2_records(records(), actor="zz", emotions=EMOTIONS, rng=np.random.default_rng(0))
