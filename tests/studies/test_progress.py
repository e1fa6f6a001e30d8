"""The generation progress estimate (``studies.progress``): counts, rate and time left.

Pure: every case gives ``now`` and the items' times, so nothing depends on the clock.
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from studies.progress import WorkItem, eta_text, generation_progress

T0 = datetime(2026, 12, 17, 13, 0, tzinfo=UTC)


def _at(seconds: float) -> datetime:
    return T0 + timedelta(seconds=seconds)


def test_rate_and_time_left_from_the_work_finished_so_far():
    # 10 items queued together at T0; 4 finished within the first 120 s: 2 per minute,
    # so the 6 left need 3 more minutes.
    items = [WorkItem("done", T0, _at(30 * (k + 1))) for k in range(4)]
    items += [WorkItem("running", T0)] * 2 + [WorkItem("queued", T0)] * 4
    progress = generation_progress(items, now=_at(120))
    assert (progress.done, progress.failed, progress.running, progress.total) == (4, 0, 2, 10)
    assert progress.rate_per_min == 2.0
    assert progress.eta_s == 180.0
    assert not progress.finished and progress.percent == 40
    assert eta_text(progress) == "about 3 min left"


def test_failed_work_counts_as_finished_but_not_done():
    items = [WorkItem("done", T0, _at(10)), WorkItem("failed", T0, _at(20)), WorkItem("queued", T0)]
    progress = generation_progress(items, now=_at(60))
    assert (progress.done, progress.failed) == (1, 1)
    assert progress.eta_s == 30.0  # 2 finished in 60 s, 1 left
    assert progress.as_dict()["eta"] == "about 30 s left"


def test_work_finished_before_an_interruption_does_not_count_toward_the_rate():
    # 8 clips rendered yesterday; 2 were retried at T0 and one of them is done after 100 s.
    yesterday = T0 - timedelta(days=1)
    items = [WorkItem("done", yesterday, yesterday + timedelta(seconds=k)) for k in range(8)]
    items += [WorkItem("done", T0, _at(100)), WorkItem("running", T0)]
    progress = generation_progress(items, now=_at(100))
    assert progress.done == 9 and progress.total == 10
    assert progress.eta_s == 100.0


def test_no_estimate_before_anything_finished_nor_for_clips_still_waiting():
    waiting = [WorkItem("running", T0), WorkItem("waiting"), WorkItem("waiting")]
    progress = generation_progress(waiting, now=_at(300))
    assert progress.eta_s is None and progress.rate_per_min is None
    assert eta_text(progress) == "estimating the time left…"
    only_waiting = generation_progress([WorkItem("done", T0, _at(5)), WorkItem("waiting")], now=_at(9))
    assert only_waiting.eta_s is None and not only_waiting.finished


def test_finished_and_empty_generations():
    done = generation_progress([WorkItem("done", T0, _at(1))], now=_at(2))
    assert done.finished and done.eta_s == 0.0 and eta_text(done) == "finished"
    empty = generation_progress([], now=T0)
    assert empty.finished and empty.total == 0 and empty.percent == 100


def test_long_estimates_read_in_hours():
    items = [WorkItem("done", T0, _at(3600))] + [WorkItem("queued", T0)] * 3
    assert eta_text(generation_progress(items, now=_at(3600))) == "about 3 h 00 min left"


def test_items_queued_a_moment_apart_share_the_session():
    # Study 2's five runs are created one after the other: the first one queued finishes
    # first, while the other four, queued milliseconds later, are still running.
    items = [WorkItem("done", T0, _at(60))]
    items += [WorkItem("running", _at(0.001 * k)) for k in range(1, 5)]
    progress = generation_progress(items, now=_at(60))
    assert progress.rate_per_min is not None and round(progress.eta_s) == 240
