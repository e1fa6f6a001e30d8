"""Django forms: validation of everything a participant or an experimenter submits."""

from __future__ import annotations

from django import forms
from django.core.validators import MaxValueValidator, MinValueValidator

from studies.models import Study

GENDER_CHOICES = [
    ("female", "Female"),
    ("male", "Male"),
    ("non-binary", "Non-binary"),
    ("other", "Other"),
    ("prefer-not-to-say", "Prefer not to say"),
]


class ResponseForm(forms.Form):
    """One answer, validated against the study's labels and scales."""

    emotion = forms.ChoiceField()
    valence = forms.IntegerField()
    arousal = forms.IntegerField()
    response_ms = forms.IntegerField(min_value=0, max_value=24 * 3600 * 1000)
    watched_to_end = forms.BooleanField(required=False)

    def __init__(self, *args, study: Study, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.fields["emotion"].choices = [(e, e) for e in study.emotion_labels]
        for name, low, high in (
            ("valence", study.valence_min, study.valence_max),
            ("arousal", study.arousal_min, study.arousal_max),
        ):
            field = self.fields[name]
            field.min_value, field.max_value = low, high
            field.validators.extend([MinValueValidator(low), MaxValueValidator(high)])
            field.widget.attrs.update(min=low, max=high)


class EnrolForm(forms.Form):
    """Consent and demographics on the participant pages."""

    consent = forms.BooleanField(
        required=True, label="I have read the information above and agree to take part."
    )
    age = forms.IntegerField(min_value=18, max_value=120)
    gender = forms.ChoiceField(choices=GENDER_CHOICES)


class MTurkResultsForm(forms.Form):
    results_csv = forms.FileField(label="MTurk batch results CSV")


class MotionImportForm(forms.Form):
    name = forms.CharField(max_length=100, label="Database name")
    archive = forms.FileField(
        label="Zip of BVH files with labels.csv (file, actor, emotion, action, repetition)"
    )
