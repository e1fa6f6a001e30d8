import numpy as np
import pytest

from studies.schedule import trial_plan


@pytest.mark.parametrize("n_clips,reps", [(2, 2), (3, 2), (10, 2), (25, 3), (5, 1)])
def test_every_clip_once_per_block_and_no_repeat_across_boundary(n_clips, reps):
    clips = list(range(100, 100 + n_clips))
    for seed in range(200):
        plan = trial_plan(clips, repetitions=reps, rng=np.random.default_rng(seed))
        assert [t.position for t in plan] == list(range(1, n_clips * reps + 1))
        for block in range(reps):
            chunk = plan[block * n_clips : (block + 1) * n_clips]
            assert sorted(t.clip_id for t in chunk) == clips
            assert {t.repetition for t in chunk} == {block + 1}
        for a, b in zip(plan, plan[1:], strict=False):
            assert a.clip_id != b.clip_id


def test_order_is_random_per_participant_and_reproducible():
    clips = list(range(10))
    plans = {
        tuple(t.clip_id for t in trial_plan(clips, repetitions=2, rng=np.random.default_rng(s)))
        for s in range(50)
    }
    assert len(plans) > 45
    a = trial_plan(clips, repetitions=2, rng=np.random.default_rng(3))
    b = trial_plan(clips, repetitions=2, rng=np.random.default_rng(3))
    assert a == b


def test_first_position_is_uniform_over_clips():
    counts = np.zeros(4)
    for s in range(4000):
        counts[trial_plan([0, 1, 2, 3], repetitions=2, rng=np.random.default_rng(s))[0].clip_id] += 1
    assert np.all(np.abs(counts - 1000) < 120), counts


def test_second_block_start_not_biased_beyond_the_constraint():
    # Given block 1 ends with clip x, block 2 starts uniformly among the other clips.
    starts = np.zeros(4)
    for s in range(6000):
        plan = trial_plan([0, 1, 2, 3], repetitions=2, rng=np.random.default_rng(s))
        if plan[3].clip_id == 0:
            starts[plan[4].clip_id] += 1
    assert starts[0] == 0
    share = starts[1:] / starts[1:].sum()
    assert np.all(np.abs(share - 1 / 3) < 0.05), share


@pytest.mark.parametrize(
    "clips,reps,match", [([], 2, "clip_ids"), ([1, 1], 2, "distinct"), ([1, 2], 0, "repetitions")]
)
def test_rejects_bad_input(clips, reps, match):
    with pytest.raises(ValueError, match=match):
        trial_plan(clips, repetitions=reps, rng=np.random.default_rng(0))
