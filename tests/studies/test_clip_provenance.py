"""A clip's provenance is typed: Study 2's invariants hold in the database, whoever writes.

The migration that introduced the fields (``0010_clip_provenance``) copies the old
``Clip.metadata`` keys into them and back.
"""

from __future__ import annotations

import pytest
from django.core.exceptions import ValidationError
from django.db import IntegrityError, connection, transaction
from django.db.migrations.executor import MigrationExecutor

from studies.models import Clip, Group, MotionDatabase, MotionRecord, ResampleRun, Study

BEFORE = [("studies", "0009_planning")]
AFTER = [("studies", "0010_clip_provenance")]


@pytest.fixture
def parts(db) -> dict:
    study = Study.objects.create(name="Study 2", slug="study2")
    group = Group.objects.create(study=study, name="re-sampled")
    database = MotionDatabase.objects.create(name="db", directory="motion/db")
    record = MotionRecord.objects.create(
        database=database,
        file="motion/db/a.bvh",
        actor="A",
        emotion="happiness",
        action="walk",
        fps=60,
        n_frames=120,
        checksum="0" * 64,
    )
    run = ResampleRun.objects.create(database=database, actor="A", emotion="happiness")
    return {"group": group, "record": record, "run": run}


def _clip(group: Group, **fields) -> Clip:
    fields.setdefault("name", "clip")
    fields.setdefault("intended_emotion", "happiness")
    with transaction.atomic():
        return Clip.objects.create(group=group, **fields)


def _resampled(parts: dict, **fields) -> Clip:
    fields = {
        "source": Clip.Source.RESAMPLED,
        "resample_run": parts["run"],
        "resample_slot": 0,
        "selection": Clip.Selection.AUTOMATIC,
        **fields,
    }
    return _clip(parts["group"], **fields)


def test_a_valid_resampled_and_mocap_clip_are_stored(parts):
    clip = _resampled(parts)
    assert clip.resample_run == parts["run"] and list(parts["run"].clips.all()) == [clip]
    mocap = _clip(parts["group"], source=Clip.Source.MOCAP, source_record=parts["record"])
    assert list(parts["record"].clips.all()) == [mocap]
    _clip(parts["group"], source=Clip.Source.UPLOAD)  # an upload names nothing


@pytest.mark.parametrize(
    "fields",
    [
        {"resample_run": None},  # a re-sampled clip names its run ...
        {"resample_slot": None},  # ... and its slot ...
        {"selection": ""},  # ... and how the candidates are selected
        {"resample_slot": Clip.RESAMPLE_SLOTS},  # a slot beyond the run's selected candidates
        {"source": Clip.Source.MOCAP},  # a non-resampled clip names no run
        {"source": Clip.Source.UPLOAD},
    ],
)
def test_resampling_provenance_is_all_or_nothing(parts, fields):
    with pytest.raises(IntegrityError):
        _resampled(parts, **fields)


def test_a_non_resampled_clip_has_no_selection_or_slot(parts):
    with pytest.raises(IntegrityError):
        _clip(parts["group"], source=Clip.Source.UPLOAD, selection=Clip.Selection.AUTOMATIC)
    with pytest.raises(IntegrityError):
        _clip(parts["group"], source=Clip.Source.IK, resample_slot=0)


@pytest.mark.parametrize("source", [Clip.Source.RESAMPLED, Clip.Source.UPLOAD, Clip.Source.GENERATED])
def test_only_mocap_and_ik_clips_name_a_recording(parts, source):
    extra = {"resample_slot": 1} if source == Clip.Source.RESAMPLED else {}
    with pytest.raises(IntegrityError):
        if source == Clip.Source.RESAMPLED:
            _resampled(parts, source_record=parts["record"], **extra)
        else:
            _clip(parts["group"], source=source, source_record=parts["record"])


def test_one_clip_per_run_and_slot_in_a_group(parts):
    _resampled(parts, resample_slot=0)
    _resampled(parts, resample_slot=1)
    with pytest.raises(IntegrityError):
        _resampled(parts, resample_slot=1)
    # Another study built from the same database shares the run: its group has its own slots.
    other = Group.objects.create(study=Study.objects.create(name="copy", slug="copy"), name="re-sampled")
    _clip(
        other,
        source=Clip.Source.RESAMPLED,
        resample_run=parts["run"],
        resample_slot=1,
        selection=Clip.Selection.ANNOTATORS,
    )


def test_the_admin_form_refuses_a_resampled_label_without_a_run(parts):
    clip = Clip(group=parts["group"], name="mine", intended_emotion="happiness", source=Clip.Source.RESAMPLED)
    with pytest.raises(ValidationError) as info:
        clip.full_clean()
    assert "source" in info.value.message_dict
    made = _resampled(parts)
    made.source = Clip.Source.UPLOAD
    with pytest.raises(ValidationError):
        made.full_clean()


@pytest.mark.django_db(transaction=True)
def test_the_migration_carries_the_metadata_keys_and_back():
    executor = MigrationExecutor(connection)
    leaf = executor.loader.graph.leaf_nodes("studies")
    try:
        executor.migrate(BEFORE)
        old = executor.loader.project_state(BEFORE).apps
        study = old.get_model("studies", "Study").objects.create(name="s", slug="s")
        group = old.get_model("studies", "Group").objects.create(study=study, name="g")
        database = old.get_model("studies", "MotionDatabase").objects.create(name="db", directory="d")
        record = old.get_model("studies", "MotionRecord").objects.create(
            database=database,
            file="a.bvh",
            actor="A",
            emotion="e",
            action="w",
            fps=60,
            n_frames=1,
            checksum="x",
        )
        run = old.get_model("studies", "ResampleRun").objects.create(
            database=database, actor="A", emotion="e"
        )
        OldClip = old.get_model("studies", "Clip")

        def make(name: str, source: str, metadata: dict):
            return OldClip.objects.create(
                group=group, name=name, intended_emotion="e", source=source, metadata=metadata
            ).pk

        made = {
            "auto": make(
                "auto", "resampled", {"run": run.pk, "slot": 1, "selection": "automatic", "size": [1, 2]}
            ),
            "picked": make("picked", "resampled", {"run": run.pk, "slot": 0, "selection": "annotators"}),
            "mocap": make("mocap", "mocap", {"record": record.pk}),
            "study1": make("study1", "mocap", {}),
            "orphan": make("orphan", "resampled", {}),  # labelled so by hand: no run made it
            "upload": make("upload", "upload", {"note": "kept"}),
        }
        old.get_model("studies", "StimulusJob").objects.create(clip_id=made["study1"], record=record)

        executor = MigrationExecutor(connection)
        executor.migrate(AFTER)
        new = executor.loader.project_state(AFTER).apps.get_model("studies", "Clip")
        clips = {name: new.objects.get(pk=pk) for name, pk in made.items()}
        auto = clips["auto"]
        assert (auto.resample_run_id, auto.resample_slot, auto.selection) == (run.pk, 1, "automatic")
        assert auto.metadata == {"size": [1, 2]}
        assert (clips["picked"].resample_slot, clips["picked"].selection) == (0, "annotators")
        assert clips["mocap"].source_record_id == record.pk and clips["mocap"].metadata == {}
        assert clips["study1"].source_record_id == record.pk  # from its generation job
        orphan = clips["orphan"]
        assert orphan.source == "upload" and orphan.resample_run_id is None
        assert clips["upload"].metadata == {"note": "kept"} and clips["upload"].source_record_id is None

        executor = MigrationExecutor(connection)
        executor.migrate(BEFORE)
        back = executor.loader.project_state(BEFORE).apps.get_model("studies", "Clip")
        restored = {name: back.objects.get(pk=pk) for name, pk in made.items()}
        assert restored["auto"].metadata == {
            "run": run.pk,
            "slot": 1,
            "selection": "automatic",
            "size": [1, 2],
        }
        assert restored["picked"].metadata == {"run": run.pk, "slot": 0, "selection": "annotators"}
        assert restored["mocap"].metadata == {"record": record.pk}
        assert (restored["orphan"].source, restored["orphan"].metadata) == ("resampled", {})
        assert restored["upload"].metadata == {"note": "kept"}
    finally:
        executor = MigrationExecutor(connection)
        executor.migrate(leaf)


def test_the_report_says_how_re_sampled_stimuli_were_made(parts):
    """The methods paragraph names the LGB's departures from the paper when (and only when)
    the study shows re-sampled clips."""
    from studies.services.reports import stimuli_sentences

    study = parts["group"].study
    _clip(parts["group"], source=Clip.Source.MOCAP, source_record=parts["record"])
    assert stimuli_sentences(study=study) == []
    _resampled(parts)
    (sentence,) = stimuli_sentences(study=study)
    # the walk's departures from the paper's section 5.2.1, named (synthesis.lgb_walk)
    assert "Local Grid Bootstrap" in sentence and "Metropolis-Hastings" in sentence
    assert "recordings are kept whole" in sentence and "instead of the paper's cross-faded" in sentence
