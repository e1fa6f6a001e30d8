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

from studies.codes import verify_code
from studies.models import Participant, Study

__all__ = ["MTurkVerdict", "mturk_verify_results"]

CODE_COLUMNS = ("Answer.surveycode", "Answer.surveyCode", "Answer.completion_code", "Answer.code")


@dataclass(frozen=True)
class MTurkVerdict:
    worker_id: str
    assignment_id: str
    approve: bool
    reason: str


def _verdict(
    study: Study, row: dict, code_column: str | None, participants: dict[str, Participant]
) -> MTurkVerdict:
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
    return MTurkVerdict(worker, assignment, True, "")


def mturk_verify_results(*, study: Study, csv_text: str) -> tuple[str, list[MTurkVerdict]]:
    """Return MTurk's bulk approve/reject CSV for a batch results CSV, and the verdicts."""
    reader = csv.DictReader(io.StringIO(csv_text.lstrip("\ufeff")))
    fields = list(reader.fieldnames or [])
    missing = [c for c in ("WorkerId", "AssignmentId") if c not in fields]
    if missing:
        raise ValueError(f"The CSV lacks the column(s) {', '.join(missing)}.")
    code_column = next((c for c in CODE_COLUMNS if c in fields), None)
    rows = list(reader)
    workers = {r.get("WorkerId", "").strip() for r in rows}
    participants = {p.worker_id: p for p in Participant.objects.filter(study=study, worker_id__in=workers)}
    out = io.StringIO()
    out_fields = [f for f in fields if f not in ("Approve", "Reject")] + ["Approve", "Reject"]
    writer = csv.DictWriter(out, fieldnames=out_fields, extrasaction="ignore")
    writer.writeheader()
    verdicts = []
    for row in rows:
        verdict = _verdict(study, row, code_column, participants)
        verdicts.append(verdict)
        writer.writerow({**row, "Approve": "x" if verdict.approve else "", "Reject": verdict.reason})
    return out.getvalue(), verdicts
