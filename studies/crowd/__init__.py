"""The simulated crowd: ``python -m studies.crowd`` (see :mod:`studies.crowd.simulate`).

The HTTP crowd itself imports no Django; this package's ``answer_key`` is the Django-side
read of what the experimenter knows about a study's clips (their intended emotions).
"""

from __future__ import annotations

from urllib.parse import urlsplit

from studies.crowd.simulate import AnswerKey, CrowdConfig, CrowdSummary, crowd_run, planted_effect

__all__ = ["AnswerKey", "CrowdConfig", "CrowdSummary", "answer_key", "crowd_run", "planted_effect"]


def answer_key(*, slug: str) -> AnswerKey:
    """Return the answer key of study ``slug`` from the database (clip URL path -> emotion)."""
    from studies.models import Clip, Study

    study = Study.objects.filter(slug=slug).first()
    if study is None:
        raise ValueError(f"study: no study with slug {slug!r}")
    clips = Clip.objects.filter(group__study=study).exclude(video="")
    return AnswerKey(
        labels=tuple(study.emotion_labels),
        groups=tuple(study.groups.order_by("order", "pk").values_list("name", flat=True)),
        clip_emotions={urlsplit(c.video.url).path: c.intended_emotion for c in clips},
    )
