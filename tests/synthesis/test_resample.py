"""Tests for synthesis/resample.py and the ``resample`` command, on the real Bandai data."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from synthesis.bvh import read_bvh
from synthesis.resample import (
    PROCESSES,
    emotion_trajectories,
    feature_columns,
    integrate_root_motion,
    resample_motions,
    resample_trajectories,
    root_motion_features,
    trajectory_features,
)
from synthesis.skeleton import Motion

ROOT = Path(__file__).resolve().parents[2]
ACTIONS = ("bow", "bye", "guide", "walk")


def _style_files(bandai_dir: Path, style: str) -> list[Path]:
    return [bandai_dir / f"dataset-1_{action}_{style}_001.bvh" for action in ACTIONS]


@pytest.fixture(scope="module")
def happy(bandai_dir: Path) -> list:
    """Trajectories of the four 'happy' Bandai files (one emotion)."""
    return emotion_trajectories([read_bvh(p) for p in _style_files(bandai_dir, "happy")])


def test_root_motion_round_trips_a_real_walk(bandai_dir: Path) -> None:
    (walk,) = emotion_trajectories([read_bvh(bandai_dir / "dataset-1_walk_sad_001.bvh")])
    positions, rotations, headings = integrate_root_motion(root_motion_features(walk))
    # the same path, up to where it starts and which way it faces
    start = walk.frame_rotations[0]
    moved = positions @ start.T
    moved[:, [0, 2]] += walk.root_positions[0, [0, 2]]
    moved[:, 1] = positions[:, 1]
    np.testing.assert_allclose(moved, walk.root_positions, atol=1e-9)
    np.testing.assert_allclose(start @ rotations, walk.root_rotations, atol=1e-9)
    np.testing.assert_allclose(start @ headings, walk.frame_rotations, atol=1e-9)
    # the walk really walks: the path is metres long, not a pose held in place
    assert np.linalg.norm(positions[-1] - positions[0]) > 100.0


def test_new_trajectories_have_any_length_and_the_inputs_frame(happy: list) -> None:
    for n_frames in (5, 3000):
        new = resample_trajectories(happy, n_frames, rng=1).trajectories
        assert new.n_frames == n_frames and new.frame_time == happy[0].frame_time
        assert new.heading_invariant and set(new.targets) == set(happy[0].targets)
        assert all(np.all(np.isfinite(a)) for a in new.targets.values())
    assert 3000 > sum(t.n_frames for t in happy)  # longer than all the input together


def test_same_seed_same_trajectories(happy: list) -> None:
    a = resample_trajectories(happy, 400, rng=5).trajectories
    b = resample_trajectories(happy, 400, rng=np.random.default_rng(5)).trajectories
    c = resample_trajectories(happy, 400, rng=6).trajectories
    for name in a.targets:
        np.testing.assert_array_equal(a.targets[name], b.targets[name])
    np.testing.assert_array_equal(a.root_positions, b.root_positions)
    assert not np.array_equal(a.targets["hand_r"], c.targets["hand_r"])


def test_the_four_processes_are_those_of_the_paper(happy: list) -> None:
    spec = {p.name: (p.blocks, p.order, len(p.columns)) for p in PROCESSES}
    assert spec == {
        "head": (("head",), 3, 3),
        "arm_r": (("elbow_r", "hand_r"), 1, 6),
        "arm_l": (("elbow_l", "hand_l"), 1, 6),
        "lower_body": (("foot_l", "foot_r", "root"), 1, 9),
    }
    result = resample_trajectories(happy, 600, rng=2, method="paper")
    lower = result.results["lower_body"]
    root = feature_columns(("root",))
    drawn = result.closed.frames[lower.source]
    # the paper's LGB: the root comes from the observed sample drawn, the feet from cell
    # barycentres (the dynamic LGB's root: tests/synthesis/test_lgb_dynamics.py)
    np.testing.assert_array_equal(lower.frames[:, 6:9], drawn[:, root])
    assert np.mean(lower.cell_sizes[1:] > 1) > 0.5
    # and the generated pelvis height is the drawn observation's height
    np.testing.assert_allclose(result.trajectories.root_positions[:, 1], drawn[:, root[1]])
    # targets are the processes' outputs, block by block
    np.testing.assert_array_equal(
        result.trajectories.targets["hand_l"], result.results["arm_l"].frames[:, 3:6]
    )


def test_features_are_heading_invariant(bandai_dir: Path) -> None:
    motion = read_bvh(bandai_dir / "dataset-1_walk_happy_001.bvh")
    turned = motion.values.copy()
    # turn the whole recording by 90 degrees about the vertical: rotate the root position
    # (x, z) and add 90 degrees to the root's Y rotation channel (order ZXY: Y is applied
    # first in the parent frame, so it composes on the left)
    sk = motion.skeleton
    x, z = sk.channel_column(0, "Xposition"), sk.channel_column(0, "Zposition")
    turned[:, x], turned[:, z] = motion.values[:, z], -motion.values[:, x]
    turned[:, sk.channel_column(0, "Yrotation")] += 90.0
    a = trajectory_features(emotion_trajectories([motion])[0])
    b = trajectory_features(emotion_trajectories([Motion(sk, motion.frame_time, turned)])[0])
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_mixed_frame_rates_are_refused(bandai_dir: Path) -> None:
    a = read_bvh(bandai_dir / "dataset-1_bow_sad_001.bvh")
    b = Motion(a.skeleton, a.frame_time / 2, a.values)
    with pytest.raises(ValueError, match="mix frame rates"):
        resample_motions([a, b], 10)


@pytest.mark.parametrize("n_frames", [0, -3, 2.5])
def test_bad_frame_count_is_refused(happy: list, n_frames) -> None:
    with pytest.raises(ValueError, match="`n_frames`"):
        resample_trajectories(happy, n_frames)


def test_full_body_motion_through_ik(bandai_dir: Path) -> None:
    motions = [read_bvh(p) for p in _style_files(bandai_dir, "sad")]
    result = resample_motions(motions, 40, rng=4)
    assert result.motion.n_frames == 40
    assert result.motion.skeleton is motions[0].skeleton
    assert result.motion.frame_time == motions[0].frame_time
    # IK reaches the generated feet (the legs can always reach a recorded-like stance)
    assert max(float(np.median(result.ik.errors[f])) for f in ("foot_l", "foot_r")) < 0.5


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "synthesis", "resample", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_cli_writes_motion_report_and_trajectories(bandai_dir: Path, tmp_path: Path) -> None:
    files = [str(p) for p in _style_files(bandai_dir, "tired")]
    out, report, npz = tmp_path / "out.bvh", tmp_path / "r.json", tmp_path / "t.npz"
    done = _cli(
        *files,
        "--frames",
        "30",
        "--seed",
        "7",
        str(out),
        "--report",
        str(report),
        "--trajectories-out",
        str(npz),
    )
    assert done.returncode == 0, done.stderr
    motion = read_bvh(out)
    assert motion.n_frames == 30 and motion.fps == pytest.approx(30.0, rel=1e-4)
    data = json.loads(report.read_text())
    assert data["frames"] == 30 and data["seed"] == 7 and data["neighbours"] == [10, 10]
    assert set(data["processes"]) == {"head", "arm_r", "arm_l", "lower_body"}
    assert set(data["processes"]["head"]) >= {"ks", "novel_share", "longest_copied_run"}
    from synthesis.trajectories import Trajectories

    assert Trajectories.load_npz(npz).n_frames == 30


def _assert_one_line_error(done: subprocess.CompletedProcess, match: str) -> None:
    assert done.returncode != 0
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and match in lines[0], done.stderr


def test_cli_refuses_bad_input_in_one_line(bandai_dir: Path, tmp_path: Path) -> None:
    good = str(bandai_dir / "dataset-1_bow_sad_001.bvh")
    out = str(tmp_path / "out.bvh")
    _assert_one_line_error(_cli(good, "--frames", "0", "--seed", "1", out), "--frames")
    _assert_one_line_error(_cli(good, "--frames", "-5", "--seed", "1", out), "--frames")
    missing = str(tmp_path / "missing.bvh")
    _assert_one_line_error(_cli(missing, "--frames", "10", "--seed", "1", out), "missing.bvh")
    garbage = tmp_path / "garbage.bvh"
    garbage.write_text("HIERARCHY\nROOT x\n{\n\tOFFSET 0 0\n")
    _assert_one_line_error(_cli(str(garbage), "--frames", "10", "--seed", "1", out), "error")
    text = Path(good).read_text()
    unmappable = tmp_path / "unmappable.bvh"
    unmappable.write_text(text.replace("Head", "Kopf"))
    _assert_one_line_error(_cli(str(unmappable), "--frames", "10", "--seed", "1", out), "error")
    faster = tmp_path / "faster.bvh"
    faster.write_text(text.replace("Frame Time:\t0.0333333", "Frame Time:\t0.0166667"))
    assert faster.read_text() != text
    _assert_one_line_error(_cli(good, str(faster), "--frames", "10", "--seed", "1", out), "frame rates")
    assert not Path(out).exists()


def test_lowpass_keeps_the_observed_root_and_checks_its_cutoff(happy: list) -> None:
    result = resample_trajectories(happy, 300, rng=2, lowpass_hz=6.0, method="paper")
    lower = result.results["lower_body"]
    drawn = result.closed.frames[lower.source][:, feature_columns(("root",))]
    np.testing.assert_array_equal(lower.frames[:, 6:9], drawn)
    plain = resample_trajectories(happy, 300, rng=2, method="paper")
    jitter = [np.abs(np.diff(r.trajectories.targets["hand_r"], n=2, axis=0)).mean() for r in (plain, result)]
    assert jitter[1] < 0.5 * jitter[0]
    for bad in (0.0, 16.0, -1.0):  # the Nyquist frequency is 15 Hz
        with pytest.raises(ValueError, match="`lowpass_hz`"):
            resample_trajectories(happy, 10, lowpass_hz=bad)
