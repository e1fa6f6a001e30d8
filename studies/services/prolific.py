"""Verifying Prolific submissions against the server's record before approving them.

Prolific hands every participant the same study-wide completion code, so a code proves
nothing: anyone who learns it could submit. What proves the work is our record of that
``PROLIFIC_PID`` having completed the study here. The experimenter downloads the study's
submissions from Prolific (CSV with ``Participant id`` and ``Status``), uploads it, and gets
it back with a ``Kinopsis verdict`` (approve / review / reject) and a reason per row, plus
the ids to approve, to paste into Prolific's bulk approval.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

from analysis.spreadsheet import safe_row
from studies.models import Participant, Study
from studies.services.mturk import TOO_FAST_REJECT, TOO_FAST_REVIEW, gold_review, read_csv_rows
from studies.services.participants import participant_gold_failures, participant_too_fast, with_answer_counts

__all__ = ["ProlificVerdict", "prolific_row_verdict", "prolific_verify_results", "PID_COLUMNS"]

PID_COLUMNS = ("Participant id", "participant_id", "Participant ID", "PROLIFIC_PID")
# Submissions Prolific itself no longer counts: never approved, whatever our record says.
_ENDED = {"RETURNED", "TIMED-OUT", "TIMED_OUT", "REJECTED"}


@dataclass(frozen=True)
class ProlificVerdict:
    participant_id: str
    verdict: str  # "approve", "review" or "reject"
    reason: str


def prolific_row_verdict(study: Study, pid: str, status: str, p: Participant | None) -> ProlificVerdict:
    """The decision on one Prolific submission of ``pid`` in ``status`` against our record
    ``p`` (None: unknown to us). Shared by the CSV review and the API."""
    if not pid:
        return ProlificVerdict(pid, "reject", "The row has no participant id.")
    if status.upper() in _ENDED:
        return ProlificVerdict(pid, "reject", f"Prolific reports the submission as {status}.")
    if p is None:
        # Possibly our loss (a failed request): never an automatic rejection.
        return ProlificVerdict(pid, "review", "We have no record of this participant taking the study.")
    if p.status == Participant.Status.EXCLUDED:
        return ProlificVerdict(pid, "reject", "The submission did not meet the study's quality criteria.")
    if p.status != Participant.Status.COMPLETED:
        return ProlificVerdict(pid, "reject", "The study was not completed.")
    if participant_too_fast(p):
        if study.too_fast_policy == Study.TooFastPolicy.WITHHOLD:
            return ProlificVerdict(pid, "reject", TOO_FAST_REJECT)
        return ProlificVerdict(pid, "review", TOO_FAST_REVIEW)
    failed, total = participant_gold_failures(p)
    if failed:
        return ProlificVerdict(pid, "review", gold_review(failed, total))
    return ProlificVerdict(pid, "approve", "")


def prolific_verify_results(*, study: Study, csv_text: str) -> tuple[str, list[ProlificVerdict]]:
    """Return the submissions CSV with a verdict and reason per row, and the verdicts."""
    fields, rows = read_csv_rows(csv_text)
    pid_column = next((c for c in PID_COLUMNS if c in fields), None)
    if pid_column is None:
        raise ValueError(f"The CSV lacks a participant id column ({', '.join(PID_COLUMNS[:2])}).")
    pids = {(r.get(pid_column) or "").strip() for r in rows}
    participants = {
        p.prolific_pid: p
        for p in with_answer_counts(Participant.objects.filter(study=study, prolific_pid__in=pids))
    }
    out = io.StringIO()
    out_fields = [f for f in fields if f not in ("Kinopsis verdict", "Reason")] + [
        "Kinopsis verdict",
        "Reason",
    ]
    writer = csv.DictWriter(out, fieldnames=out_fields, extrasaction="ignore")
    writer.writeheader()
    verdicts = []
    for row in rows:
        pid = (row.get(pid_column) or "").strip()
        verdict = prolific_row_verdict(study, pid, (row.get("Status") or "").strip(), participants.get(pid))
        verdicts.append(verdict)
        writer.writerow(safe_row({**row, "Kinopsis verdict": verdict.verdict, "Reason": verdict.reason}))
    return out.getvalue(), verdicts
