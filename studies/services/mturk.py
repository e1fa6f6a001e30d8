"""Verifying MTurk completion codes from a batch results CSV.

MTurk's batch results CSV has one row per assignment (WorkerId, AssignmentId,
Answer.surveycode, ...). Its bulk approve/reject upload is the same CSV with an
``Approve`` column ('x' to approve) and a ``Reject`` column (the reason shown to the
worker); we return exactly that.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

from analysis.spreadsheet import safe_row
from studies.codes import verify_code
from studies.models import Participant, Study
from studies.services.participants import participant_gold_failures, participant_too_fast, with_answer_counts

__all__ = ["MTurkVerdict", "mturk_row_verdict", "mturk_verify_results", "read_csv_rows", "gold_review"]

CODE_COLUMNS = ("Answer.surveycode", "Answer.surveyCode", "Answer.completion_code", "Answer.code")


TOO_FAST_REVIEW = "Many answers came sooner than the clips last: decide by hand."
TOO_FAST_REJECT = "Answers came sooner than the clips could be watched."


def gold_review(failed: int, total: int) -> str:
    return f"Failed {failed} of {total} catch trials: decide by hand."


@dataclass(frozen=True)
class MTurkVerdict:
    """``approve``, or a rejection with its ``reason``, or ``review`` (neither: decide by hand)."""

    worker_id: str
    assignment_id: str
    approve: bool
    reason: str
    review: bool = False


def mturk_row_verdict(
    study: Study, row: dict, code_column: str | None, participants: dict[str, Participant]
) -> MTurkVerdict:
    """The decision on one MTurk assignment (a results-CSV row, or the API's answer as a row);
    ``participants`` are the study's, by worker id. Shared by the CSV review and the API."""
    worker, assignment = row.get("WorkerId", "").strip(), row.get("AssignmentId", "").strip()
    code = (row.get(code_column) or "").strip() if code_column else ""
    p = participants.get(worker)

    def reject(reason: str) -> MTurkVerdict:
        return MTurkVerdict(worker, assignment, False, reason)

    if not code:
        return reject("No completion code was submitted.")
    if p is None:
        return reject("We have no record of this worker taking the study.")
    if p.status == Participant.Status.EXCLUDED:
        return reject("The submission did not meet the study's quality criteria.")
    if p.status != Participant.Status.COMPLETED:
        return reject("The study was not completed.")
    if not verify_code(code, secret=study.code_secret, study_slug=study.slug, participant_token=p.token):
        return reject("The completion code is not valid for this worker.")
    if p.assignment_id and assignment and p.assignment_id != assignment:
        return reject("The completion code belongs to another assignment.")
    if participant_too_fast(p):
        if study.too_fast_policy == Study.TooFastPolicy.WITHHOLD:
            return reject(TOO_FAST_REJECT)
        return MTurkVerdict(worker, assignment, False, TOO_FAST_REVIEW, review=True)
    failed, total = participant_gold_failures(p)
    if failed:
        return MTurkVerdict(worker, assignment, False, gold_review(failed, total), review=True)
    return MTurkVerdict(worker, assignment, True, "")


def read_csv_rows(csv_text: str) -> tuple[list[str], list[dict[str, str]]]:
    """Parse an uploaded CSV into its header and rows; ValueError (never csv.Error) if malformed.

    Every row maps each header to a string: a short row's missing cells are '' and a long
    row's surplus cells (which DictReader files under the key None) are dropped.
    """
    reader = csv.DictReader(io.StringIO(csv_text.lstrip("\ufeff")))
    try:  # the csv module's own cell limit (128 kB) refuses a giant cell with csv.Error
        fields, rows = list(reader.fieldnames or []), list(reader)
    except csv.Error as exc:
        raise ValueError(f"the CSV cannot be read ({exc})") from None
    # No export holds a NUL byte; PostgreSQL refuses one in a query, so it goes here.
    return fields, [
        {k: v.replace("\x00", "") if isinstance(v, str) else "" for k, v in r.items() if k is not None}
        for r in rows
    ]


def mturk_verify_results(*, study: Study, csv_text: str) -> tuple[str, list[MTurkVerdict]]:
    """Return MTurk's bulk approve/reject CSV for a batch results CSV, and the verdicts."""
    fields, rows = read_csv_rows(csv_text)
    missing = [c for c in ("WorkerId", "AssignmentId") if c not in fields]
    if missing:
        raise ValueError(f"The CSV lacks the column(s) {', '.join(missing)}.")
    code_column = next((c for c in CODE_COLUMNS if c in fields), None)
    workers = {r.get("WorkerId", "").strip() for r in rows}
    participants = {
        p.worker_id: p
        for p in with_answer_counts(Participant.objects.filter(study=study, worker_id__in=workers))
    }
    out = io.StringIO()
    out_fields = [f for f in fields if f not in ("Approve", "Reject")] + ["Approve", "Reject"]
    writer = csv.DictWriter(out, fieldnames=out_fields, extrasaction="ignore")
    writer.writeheader()
    verdicts = []
    for row in rows:
        verdict = mturk_row_verdict(study, row, code_column, participants)
        verdicts.append(verdict)
        # Worker-controlled cells (Answer.*) go back to the experimenter's spreadsheet: made safe.
        # A row left for review has neither mark, so MTurk's bulk upload leaves it pending.
        reject = "" if verdict.approve or verdict.review else verdict.reason
        writer.writerow(safe_row({**row, "Approve": "x" if verdict.approve else "", "Reject": reject}))
    return out.getvalue(), verdicts
