"""Django forms: validation of everything a participant or an experimenter submits."""

from __future__ import annotations

from pathlib import Path

from django import forms
from django.conf import settings
from django.core.files.uploadedfile import UploadedFile
from django.core.validators import MaxValueValidator, MinValueValidator

from studies.models import Clip, Study
from studies.uploads import CheckedVideo, poster_reencode, video_upload_check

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
    age = forms.IntegerField(
        min_value=18,
        max_value=120,
        error_messages={
            "min_value": "You must be 18 or older to take part in this study.",
            "max_value": "Please enter your age in years.",
            "invalid": "Please enter your age in years, as a whole number.",
        },
    )
    gender = forms.ChoiceField(choices=GENDER_CHOICES)


class MTurkResultsForm(forms.Form):
    results_csv = forms.FileField(label="Results CSV (MTurk batch results, or Prolific submissions)")


class MotionImportForm(forms.Form):
    name = forms.CharField(max_length=100, label="Database name")
    archive = forms.FileField(
        label="Zip of BVH files with labels.csv (file, actor, emotion, action, repetition)"
    )


def _emotion_choice(labels, *, label: str, required: bool = True) -> forms.ChoiceField:
    choices = [(e, e) for e in labels]
    if not required:
        choices = [("", "(the intended emotion)"), *choices]
    return forms.ChoiceField(choices=choices, label=label, required=required)


class ClipAdminForm(forms.ModelForm):
    """A clip as the experimenter edits it: an uploaded video is checked, hashed and timed.

    Its emotion is one of the study's labels (a choice, not free text) once the clip's study
    is known: ``study_labels`` on a subclass (the condition page's inline), or the clip's own.
    """

    class Meta:
        model = Clip
        fields = "__all__"

    study_labels: list[str] | None = None
    _checked: CheckedVideo | None = None  # set by clean_video() for a newly uploaded file

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        labels = self.study_labels
        if labels is None and self.instance.group_id:
            labels = self.instance.group.study.emotion_labels
        if labels:
            if "intended_emotion" in self.fields:
                self.fields["intended_emotion"] = _emotion_choice(labels, label="Intended emotion")
            if "gold_answer" in self.fields:
                self.fields["gold_answer"] = _emotion_choice(
                    labels, label="Gold answer (catch trials)", required=False
                )

    def clean_video(self):
        video = self.cleaned_data.get("video")
        if isinstance(video, UploadedFile):
            self._checked = video_upload_check(video, max_bytes=settings.KINOPSIS_MAX_VIDEO_UPLOAD)
        return video

    def clean_poster(self):
        poster = self.cleaned_data.get("poster")
        if isinstance(poster, UploadedFile):
            return poster_reencode(poster)
        return poster

    def clean(self) -> dict:
        cleaned = super().clean()
        if self._checked is not None and not cleaned.get("duration_s"):
            cleaned["duration_s"] = round(self._checked.info.duration_s, 3)
        return cleaned

    def save(self, commit: bool = True) -> Clip:
        if self._checked is not None:
            self.instance.checksum = self._checked.sha256
            self.instance.renditions = []  # an upload is its one file: no MP4 beside it
            # The duration is the file's (the field may be read-only in the admin).
            self.instance.duration_s = round(self._checked.info.duration_s, 3)
        return super().save(commit=commit)


class ClipQuickAddForm(forms.ModelForm):
    """The study page's compact form: a video into one of the study's conditions.

    The emotion is chosen among the study's labels; the duration, the checksum and the
    poster (a frame a third of the way in) are taken from the file, the name from the file
    name unless one is given.
    """

    class Meta:
        model = Clip
        fields = ["group", "intended_emotion", "video", "name", "is_gold"]
        labels = {"group": "Condition", "is_gold": "Catch trial", "name": "Name (optional)"}

    def __init__(self, *args, study: Study, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.study = study
        self.fields["group"].queryset = study.groups.all()
        self.fields["group"].empty_label = None
        self.fields["group"].label_from_instance = lambda group: group.name
        self.fields["intended_emotion"] = _emotion_choice(study.emotion_labels, label="Emotion")
        self.fields["video"].required = True
        self.fields["video"].label = "Video (WebM or MP4)"
        self.fields["video"].widget.attrs["accept"] = ".webm,.mp4,video/webm,video/mp4"
        self.fields["name"].required = False
        self.fields["name"].widget.attrs["placeholder"] = "from the file name"
        self._checked: CheckedVideo | None = None

    def clean_video(self):
        video = self.cleaned_data.get("video")
        if isinstance(video, UploadedFile):
            self._checked = video_upload_check(
                video, max_bytes=settings.KINOPSIS_MAX_VIDEO_UPLOAD, poster=True
            )
        return video

    def clean(self) -> dict:
        cleaned = super().clean()
        video = cleaned.get("video")
        if not cleaned.get("name") and isinstance(video, UploadedFile):
            cleaned["name"] = Path(video.name or "clip").stem[:200] or "clip"
        return cleaned

    def save(self, commit: bool = True) -> Clip:
        clip = super().save(commit=False)
        clip.source = Clip.Source.UPLOAD
        clip.representation = Clip.Representation.VIDEO
        if self._checked is not None:
            clip.checksum = self._checked.sha256
            clip.renditions = []
            clip.duration_s = round(self._checked.info.duration_s, 3)
            if self._checked.poster is not None:
                clip.poster = self._checked.poster
        if commit:
            clip.save()
        return clip
