import numpy as np
import pytest

from studies.assignment import choose_group


def test_picks_the_emptiest_group():
    assert choose_group({1: 5, 2: 2, 3: 4}, rng=np.random.default_rng(0)) == 2


def test_ties_are_broken_at_random_and_fairly():
    rng = np.random.default_rng(42)
    picks = [choose_group({7: 3, 8: 3, 9: 3}, rng=rng) for _ in range(3000)]
    counts = np.bincount(picks, minlength=10)[7:]
    # Each of three tied groups should get about a third (binomial sd ~ 26 here).
    assert all(abs(c - 1000) < 120 for c in counts), counts


def test_sequential_assignment_stays_balanced():
    rng = np.random.default_rng(1)
    occupancy = {1: 0, 2: 0, 3: 0}
    for _ in range(31):
        occupancy[choose_group(occupancy, rng=rng)] += 1
    assert max(occupancy.values()) - min(occupancy.values()) <= 1


def test_reproducible_for_a_seed():
    a = [choose_group({1: 0, 2: 0}, rng=np.random.default_rng(5)) for _ in range(5)]
    b = [choose_group({1: 0, 2: 0}, rng=np.random.default_rng(5)) for _ in range(5)]
    assert a == b


@pytest.mark.parametrize("bad", [{}, {1: -1}])
def test_rejects_bad_occupancy(bad):
    with pytest.raises(ValueError, match="occupancy"):
        choose_group(bad, rng=np.random.default_rng(0))
