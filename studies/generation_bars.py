"""Progress bars on the command line for studies' stimulus generation (tqdm).

``build_paper_studies`` and ``seed_demo`` show one bar per study: done / total clips and
re-sampling runs, and the estimate of the time left (:mod:`studies.progress`). With
workers the bars follow the database until every item is done or failed; in-process
(eager, no broker) the work runs inside the build itself, so the bars are refreshed after
each task from Celery's ``task_postrun`` signal, which eager tasks send too. Written to a
file or a pipe (``make demo``'s log) rather than a terminal, each change is one plain line
instead: tqdm's bars would redraw in place with cursor moves a log cannot show.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import IO

from celery.signals import task_postrun
from django.utils import timezone
from tqdm import tqdm

from studies.models import Study
from studies.progress import eta_text
from studies.selectors import study_generation_progress

__all__ = ["GenerationBars"]


class GenerationBars:
    """One bar per study named in ``slugs``, made when the study exists.

    ``refresh()`` reads every study's progress once; ``follow()`` refreshes until all are
    finished; ``in_process()`` refreshes after every task run in this process.
    """

    def __init__(self, slugs: Sequence[str], *, file: IO[str], mininterval: float = 0.5) -> None:
        self.slugs = list(slugs)
        self.file = file
        self.mininterval = mininterval
        self.bars: dict[str, tqdm] = {}
        self.lines: dict[str, str] = {}  # the last count written per study (plain output)
        self.finished: dict[str, bool] = {}
        isatty = getattr(file, "isatty", None)
        self.plain = not (isatty and isatty())

    def _bar(self, slug: str, total: int) -> tqdm:
        if slug not in self.bars:
            self.bars[slug] = tqdm(
                total=total,
                desc=slug,
                unit="item",
                file=self.file,
                mininterval=self.mininterval,
                # tqdm's own ETA assumes the rate of this process's updates; ours is the
                # study's (work finished on any worker), so the bar shows that instead.
                bar_format="{desc}: {n}/{total} {percentage:3.0f}%|{bar}| [{elapsed}]{postfix}",
            )
        return self.bars[slug]

    def refresh(self) -> bool:
        """Update the bars from the database; return True when every study's generation is finished."""
        now = timezone.now()
        studies = {s.slug: s for s in Study.objects.filter(slug__in=self.slugs)}
        for slug in self.slugs:
            study = studies.get(slug)
            if study is None:
                self.finished[slug] = False
                continue
            progress = study_generation_progress(study=study, now=now)
            failed = f", {progress.failed} failed" if progress.failed else ""
            status = f"{eta_text(progress)}{failed}"
            count = f"{progress.done + progress.failed}/{progress.total}"
            if self.plain:
                if count != self.lines.get(slug):  # a line per item finished, not per poll
                    self.lines[slug] = count
                    self.file.write(f"{slug}: {count} {status}\n")
                    self.file.flush()
            else:
                bar = self._bar(slug, progress.total)
                bar.total = progress.total
                bar.set_postfix_str(status, refresh=False)
                bar.update(progress.done + progress.failed - bar.n)
            self.finished[slug] = progress.finished
        return all(self.finished.get(slug, False) for slug in self.slugs)

    def follow(self, *, poll_s: float = 2.0, timeout_s: float | None = None) -> bool:
        """Refresh every ``poll_s`` until all are finished (True) or ``timeout_s`` passed (False)."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self.refresh():
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(poll_s)
        return True

    @contextmanager
    def in_process(self) -> Iterator[GenerationBars]:
        """Refresh after each Celery task this process runs (the eager, embedded mode)."""

        owner = os.getpid()

        def after_task(**_kwargs) -> None:
            # A forked render process (studies.services.local_render) inherits this receiver;
            # only the process that draws the bars redraws them.
            if os.getpid() == owner:
                self.refresh()

        task_postrun.connect(after_task, weak=False)
        try:
            yield self
        finally:
            task_postrun.disconnect(after_task)

    def close(self) -> None:
        """Refresh once more and close the bars (their last line stays on the output)."""
        self.refresh()
        for bar in self.bars.values():
            bar.refresh()
            bar.close()
