"""How far a study's stimulus generation is, and when it should end: a pure function.

A study's generation is a set of work items (clip renders, and for a study with re-sampled
clips its re-sampling runs, plus the clips still waiting for them). :func:`generation_progress`
counts them and estimates the time left from the rate so far. It takes ``now`` as an
argument and reads nothing else, so the admin, the command line and the tests share it and
the tests do not depend on the clock.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime

__all__ = ["WorkItem", "GenerationProgress", "generation_progress", "eta_text"]

_FINISHED = ("done", "failed")


@dataclass(frozen=True)
class WorkItem:
    """One piece of a study's generation.

    ``status`` is one of ``queued``, ``running``, ``done``, ``failed`` (``waiting`` for a clip
    whose render cannot be queued yet); ``queued_at`` is when it was last queued (None while
    waiting) and ``finished_at`` when it last finished (None before).
    """

    status: str
    queued_at: datetime | None = None
    finished_at: datetime | None = None


@dataclass(frozen=True)
class GenerationProgress:
    """Done, failed and total items, and the estimate of the seconds left (None: unknown)."""

    done: int
    failed: int
    running: int
    total: int
    rate_per_min: float | None
    eta_s: float | None

    @property
    def finished(self) -> bool:
        """Nothing left to do (done or failed)."""
        return self.done + self.failed >= self.total

    @property
    def percent(self) -> int:
        return 100 if self.total == 0 else int(100 * self.done / self.total)

    def as_dict(self) -> dict:
        """JSON-ready, with the ETA as text (for the desk's progress view)."""
        return {
            "done": self.done,
            "failed": self.failed,
            "running": self.running,
            "total": self.total,
            "percent": self.percent,
            "finished": self.finished,
            "rate_per_min": None if self.rate_per_min is None else round(self.rate_per_min, 2),
            "eta_s": None if self.eta_s is None else round(self.eta_s),
            "eta": eta_text(self),
        }


def generation_progress(items: Iterable[WorkItem], *, now: datetime) -> GenerationProgress:
    """Count ``items`` and estimate the time left from the rate of the current session.

    The session starts at the earliest ``queued_at`` of the items not yet finished (a build,
    or a resume after an interruption). Its rate is the items finished since then per second
    since then, so items finished in an earlier session (before an interruption) do not
    inflate it; the time left is the unfinished items over that rate. Nothing finished yet
    in the session (or only items still waiting to be queued): no rate and no estimate;
    nothing left: an estimate of 0.
    """
    items = list(items)
    done = sum(i.status == "done" for i in items)
    failed = sum(i.status == "failed" for i in items)
    running = sum(i.status == "running" for i in items)
    left = [i for i in items if i.status not in _FINISHED]
    if not left:
        return GenerationProgress(done, failed, running, len(items), None, 0.0)
    starts = [i.queued_at for i in left if i.queued_at is not None]
    if not starts:
        return GenerationProgress(done, failed, running, len(items), None, None)
    start = min(starts)
    elapsed = (now - start).total_seconds()
    finished = sum(
        1 for i in items if i.status in _FINISHED and i.finished_at is not None and i.finished_at >= start
    )
    if finished == 0 or elapsed <= 0:
        return GenerationProgress(done, failed, running, len(items), None, None)
    rate = finished / elapsed
    return GenerationProgress(done, failed, running, len(items), 60.0 * rate, len(left) / rate)


def eta_text(progress: GenerationProgress) -> str:
    """The estimate as text: ``'about 4 min left'``, ``'finished'``, or that it is not known yet."""
    if progress.finished:
        return "finished"
    if progress.eta_s is None:
        return "estimating the time left…"
    seconds = round(progress.eta_s)
    if seconds < 60:
        return f"about {seconds} s left"
    minutes = round(seconds / 60)
    if minutes < 60:
        return f"about {minutes} min left"
    hours, minutes = divmod(minutes, 60)
    return f"about {hours} h {minutes:02d} min left"
