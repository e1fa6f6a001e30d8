"""Data and invariants of a between-subject perceptual study.

Rules that must hold whoever writes (admin, services, a shell) are database constraints
or ``clean()``; the decisions themselves (assignment, schedule, codes) are pure functions
in their own modules, called by ``studies.services``.

One module per concern, every name importable from here (``from studies.models import Study``):
:mod:`~studies.models.common` (shared defaults and ``WorkStatus``), :mod:`~studies.models.design`
(studies, conditions, clips), :mod:`~studies.models.participation` (participants, consent versions,
trials, responses), :mod:`~studies.models.work` (reports, motion databases, re-sampling runs,
candidates, stimulus jobs) and :mod:`~studies.models.recruitment` (submissions, bonuses, landing
visits).
"""

from __future__ import annotations

# In the order the models were defined in one module: the order Django registers them (and
# lists them, e.g. in a backup's dump).
# isort: off
from studies.models.common import DEFAULT_EMOTIONS, WorkStatus, default_emotions, new_secret, new_token
from studies.models.design import RESAMPLE_SLOTS, Clip, Group, Study
from studies.models.participation import ConsentVersion, Participant, Response, Trial
from studies.models.work import (
    Candidate,
    MotionDatabase,
    MotionRecord,
    PeriodicLease,
    Report,
    ResampleRun,
    StimulusJob,
)
from studies.models.recruitment import BonusPayment, LandingVisit, PlatformSubmission
# isort: on

__all__ = [
    "DEFAULT_EMOTIONS",
    "default_emotions",
    "new_secret",
    "new_token",
    "WorkStatus",
    "Study",
    "Group",
    "RESAMPLE_SLOTS",
    "Clip",
    "Participant",
    "Trial",
    "Response",
    "ConsentVersion",
    "Report",
    "MotionDatabase",
    "MotionRecord",
    "ResampleRun",
    "Candidate",
    "StimulusJob",
    "PeriodicLease",
    "PlatformSubmission",
    "BonusPayment",
    "LandingVisit",
]
