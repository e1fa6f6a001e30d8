"""The participants a study needs: power of its planned design, simulated on a worker.

The experimenter states the expected recognition per group (``Study.planned_recognition``)
and the share of careless raters; the design itself (groups, emotions with clips, clips per
emotion, repetitions) is the study's. :func:`analysis.power.participants_for_power` then
simulates the whole analysis (the platform's exclusion rule included) for growing samples
until 80 % of simulated studies find the planned effect (:func:`planned_effect`): the group
effect when one rate is planned per group, the group x emotion interaction when rates differ
per emotion, the emotion effect for a single group. It takes minutes, so a Celery task
runs it and the study page shows the stored result.
"""

from __future__ import annotations

import logging
from collections import Counter
from typing import TYPE_CHECKING

import numpy as np
from django.conf import settings
from django.db import transaction
from django.utils import timezone

from studies.dispatch import COMPUTE_POWER, deliver
from studies.models import Clip, Study

if TYPE_CHECKING:
    # heavy (pandas, scipy, statsmodels): imported where the simulation runs, on a worker
    from analysis.power import PlannedDesign  # heavy (pandas, scipy): only when a power study is planned

__all__ = [
    "study_planned_design",
    "planned_effect",
    "study_power_compute",
    "study_power_request",
    "study_power_fail",
    "TARGET_POWER",
]

logger = logging.getLogger(__name__)
TARGET_POWER = 0.8


def study_planned_design(*, study: Study) -> PlannedDesign:
    """The study's design as ``analysis.power`` simulates it (catch trials left out)."""
    from analysis.power import PlannedDesign  # heavy (pandas, scipy): only when a power study is planned

    clips = list(
        Clip.objects.filter(group__study=study, is_gold=False).values_list("group__name", "intended_emotion")
    )
    groups = tuple(study.groups.order_by("order", "id").values_list("name", flat=True))
    present = {emotion for _group, emotion in clips}
    labels = tuple(label for label in study.emotion_labels if label in present)
    per_cell = Counter(clips)
    clips_per_emotion = max(1, round(float(np.median(list(per_cell.values()))))) if per_cell else 1
    if len(groups) < 1 or len(labels) < 2:
        raise ValueError("the study needs clips of at least two emotions before its power can be computed")
    return PlannedDesign(
        groups=groups,
        labels=labels,
        recognition=dict(study.planned_recognition),
        clips_per_emotion=clips_per_emotion,
        repetitions=study.repetitions,
        bad_share=study.planned_bad_share,
    )


def planned_effect(design: PlannedDesign) -> str:
    """The effect the plan predicts: a per-emotion difference between groups is an interaction,
    one rate per group a group effect, a single group the emotion effect."""
    if len(design.groups) < 2:
        return "emotion"
    if any(isinstance(rates, dict) for rates in design.recognition.values()):
        return "interaction"
    return "group"


def study_power_compute(*, study: Study, n_sims: int | None = None, n_max: int = 200) -> dict:
    """Simulate the planned design and store (and return) the participants needed per group.

    ``n_sims`` simulated studies per sample size probed (default ``KINOPSIS_POWER_SIMULATIONS``).
    """
    from analysis.power import participants_for_power  # heavy (pandas, scipy): on the worker

    n_sims = n_sims or settings.KINOPSIS_POWER_SIMULATIONS
    try:
        design = study_planned_design(study=study)
        effect = planned_effect(design)
        n = participants_for_power(
            design,
            effect=effect,
            target=TARGET_POWER,
            n_sims=n_sims,
            n_max=n_max,
            rng=np.random.default_rng(study.pk),
        )
        result = {
            "status": "done",
            "per_group": int(n),
            "effect": effect,
            "target": TARGET_POWER,
            "n_sims": n_sims,
            "computed_at": timezone.now().isoformat(),
        }
    except (ValueError, ArithmeticError) as exc:
        result = {"status": "failed", "error": str(exc), "computed_at": timezone.now().isoformat()}
    Study.objects.filter(pk=study.pk).update(power_result=result)
    return result


def study_power_fail(*, study_id: int, error: str) -> None:
    """Record that the power computation failed, with the reason (the study page shows it)."""
    Study.objects.filter(pk=study_id).update(
        power_result={"status": "failed", "error": error[:2000], "computed_at": timezone.now().isoformat()}
    )


def study_power_request(*, study: Study) -> None:
    """Queue the power computation of ``study`` (its page shows 'computing' until done)."""
    Study.objects.filter(pk=study.pk).update(power_result={"status": "queued"})

    def send() -> None:
        if not deliver(COMPUTE_POWER, study.pk):
            Study.objects.filter(pk=study.pk).update(
                power_result={"status": "failed", "error": "the task queue was unavailable; try again"}
            )

    transaction.on_commit(send)
