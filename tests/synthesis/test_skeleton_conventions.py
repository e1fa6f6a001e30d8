"""Skeleton conventions beyond the shared set: CMU, Xia, Biovision, no neck, translations.

Data: ``tests/data/bvh`` (sources, licences and derivations in its README): two CMU
captures in the cgspeed conversion, a Biovision-named capture, pybvh's synthetic file with
animated non-root position channels, and two files derived from the CMU ones (no neck
joint; the Xia files' hierarchy). The figures pinned here are those
``bench/bench_skeletons.py`` prints: joint position error of the IK body model against
the capture, in percent of the body height.

Every joint with children lies within 3 % of the body height of the capture (mean), all
joints within 1.5 %, on each of these files.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from synthesis.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from synthesis.chains import body_model, chain_roles
from synthesis.ik import reconstruct
from synthesis.kinematics import (
    body_height,
    forward_kinematics,
    global_transforms,
    local_transforms,
    motion_from_local_rotations,
)
from synthesis.mapping import detect_chain_map
from synthesis.skeleton import POSITION_CHANNELS, Motion, Skeleton

DATA = Path(__file__).resolve().parents[1] / "data" / "bvh"
CMU_FILES = ("cmu_16_15_walk.bvh", "cmu_13_17_boxing.bvh")


@pytest.fixture(scope="module")
def motions() -> dict[str, Motion]:
    return {path.name: read_bvh(path) for path in sorted(DATA.glob("*.bvh"))}


def _names(skeleton: Skeleton, joints) -> list[str]:
    return [skeleton.names[j] for j in joints]


def _figures(motion: Motion) -> dict[str, float]:
    """The bench's figures: worst mean over the joints with children, mean over all, in %."""
    rebuilt, _ = reconstruct(motion)
    error = np.linalg.norm(forward_kinematics(motion) - forward_kinematics(rebuilt), axis=-1)
    error = 100.0 * error / body_height(motion)
    sk = motion.skeleton
    parents = [j for j in range(sk.n_joints) if sk.children(j)]
    return {"children": float(error.mean(axis=0)[parents].max()), "all": float(error.mean())}


# --------------------------------------------------------------------------- data
def test_data_files_and_readme_agree(motions):
    readme = (DATA / "README.md").read_text(encoding="utf-8")
    assert set(motions) == {
        "cmu_16_15_walk.bvh",
        "cmu_13_17_boxing.bvh",
        "biovision_louise.bvh",
        "pybvh_synthetic_stretch.bvh",
        "cmu_16_15_noneck.bvh",
        "xia_style_synthetic.bvh",
    }
    for name in motions:
        assert f"`{name}`" in readme, name
    assert all(m.n_frames >= 5 for m in motions.values())
    assert all(path.stat().st_size < 30_000 for path in DATA.glob("*.bvh"))


def test_derived_files_are_reproducible(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("derive", DATA / "derive.py")
    derive = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(derive)
    walk, boxing = read_bvh(DATA / "cmu_16_15_walk.bvh"), read_bvh(DATA / "cmu_13_17_boxing.bvh")
    write_bvh(derive.drop_joints(walk, ("Neck", "Neck1")), tmp_path / "a.bvh")
    write_bvh(derive.xia_style(walk, boxing.skeleton), tmp_path / "b.bvh")
    assert (tmp_path / "a.bvh").read_bytes() == (DATA / "cmu_16_15_noneck.bvh").read_bytes()
    assert (tmp_path / "b.bvh").read_bytes() == (DATA / "xia_style_synthetic.bvh").read_bytes()


# --------------------------------------------------------------------------- mapping
@pytest.mark.parametrize("name", CMU_FILES + ("xia_style_synthetic.bvh",))
def test_cmu_and_xia_files_map(motions, name):
    sk = motions[name].skeleton
    chain_map = detect_chain_map(sk)
    assert chain_map.convention == "cmu" and chain_map.has_neck
    chains = {k: _names(sk, v) for k, v in chain_map.chains().items()}
    assert chains["torso"] == ["Hips", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head"]
    assert chains["arm_l"] == ["LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand"]
    assert chains["leg_r"] == ["RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"]


def test_biovision_file_maps(motions):
    sk = motions["biovision_louise.bvh"].skeleton
    chain_map = detect_chain_map(sk)
    assert chain_map.convention == "biovision" and chain_map.has_neck
    chains = {k: _names(sk, v) for k, v in chain_map.chains().items()}
    assert chains == {
        "leg_l": ["LeftHip", "LeftKnee", "LeftAnkle"],
        "leg_r": ["RightHip", "RightKnee", "RightAnkle"],
        "arm_l": ["LeftCollar", "LeftShoulder", "LeftElbow", "LeftWrist"],
        "arm_r": ["RightCollar", "RightShoulder", "RightElbow", "RightWrist"],
        "torso": ["Hips", "Chest", "Neck", "Head"],
    }
    assert "toe_l" not in chain_map  # an End Site, no toe joint


def _biped(edges: list[tuple[str, str | None]]) -> Skeleton:
    names = tuple(n for n, _ in edges)
    parents = np.array([-1 if p is None else names.index(p) for _, p in edges])
    return Skeleton(
        names=names,
        parents=parents,
        offsets=np.ones((len(names), 3)),
        channels=(("Zrotation", "Xrotation", "Yrotation"),) * len(names),
        end_sites=(None,) * len(names),
    )


def _limbs(parent_arms: str, arm: tuple[str, ...], leg: tuple[str, ...], pelvis: str) -> list:
    edges = []
    for side in ("Left", "Right"):
        prev = parent_arms
        for part in arm:
            edges.append((side + part, prev))
            prev = side + part
        prev = pelvis
        for part in leg:
            edges.append((side + part, prev))
            prev = side + part
    return edges


def test_biovision_variant_names():
    sk = _biped(
        [("Hips", None), ("Chest", "Hips"), ("Neck", "Chest"), ("Head", "Neck")]
        + _limbs("Chest", ("Collar", "UpArm", "LowArm", "Hand"), ("UpLeg", "LowLeg", "Foot"), "Hips")
    )
    chain_map = detect_chain_map(sk)
    assert chain_map.convention == "biovision"
    assert _names(sk, chain_map.chains()["arm_r"]) == [
        "RightCollar",
        "RightUpArm",
        "RightLowArm",
        "RightHand",
    ]
    assert _names(sk, chain_map.chains()["leg_l"]) == ["LeftUpLeg", "LeftLowLeg", "LeftFoot"]


def test_left_shoulder_is_a_clavicle_in_cmu_and_an_upper_arm_in_biovision(motions):
    cmu = detect_chain_map(motions["cmu_16_15_walk.bvh"].skeleton)
    bio = detect_chain_map(motions["biovision_louise.bvh"].skeleton)
    assert cmu.name("clavicle_l") == "LeftShoulder" and cmu.name("shoulder_l") == "LeftArm"
    assert bio.name("clavicle_l") == "LeftCollar" and bio.name("shoulder_l") == "LeftShoulder"


def test_skeleton_without_neck_maps_with_the_head_on_the_upper_spine(motions):
    sk = motions["cmu_16_15_noneck.bvh"].skeleton
    chain_map = detect_chain_map(sk)
    assert chain_map.convention == "cmu" and not chain_map.has_neck
    assert chain_map["neck"] == chain_map["head"] == sk.index("Head")
    assert _names(sk, chain_map.roles["spine"]) == ["LowerBack", "Spine", "Spine1"]
    assert _names(sk, chain_map.chains()["torso"]) == ["Hips", "LowerBack", "Spine", "Spine1", "Head"]
    roles, _ = chain_roles(chain_map)
    assert {r: sk.names[j] for r, j in roles.items() if r.startswith(("spine", "neck"))} == {
        "neck": "Head",
        "spine0": "LowerBack",
        "spine1": "Spine",
        "spine2": "Spine1",
    }


def test_biovision_without_neck():
    sk = _biped(
        [("Hips", None), ("Chest", "Hips"), ("Head", "Chest")]
        + _limbs("Chest", ("Collar", "Shoulder", "Elbow", "Wrist"), ("Hip", "Knee", "Ankle"), "Hips")
    )
    chain_map = detect_chain_map(sk)
    assert (chain_map.convention, chain_map.has_neck) == ("biovision", False)
    assert _names(sk, chain_map.chains()["torso"]) == ["Hips", "Chest", "Head"]


def test_unknown_skeleton_error_names_what_is_missing():
    sk = _biped(
        [("root", None), ("torso", "root"), ("skull", "torso")]
        + _limbs("torso", ("Clav", "Humerus", "Radius", "Palm"), ("Femur", "Tibia", "Talus"), "root")
    )
    with pytest.raises(ValueError) as info:
        detect_chain_map(sk)
    message = str(info.value)
    assert message.startswith("skeleton cannot be mapped onto the five chains; closest convention")
    # with no head there is nothing to stand in for the missing neck: both are named
    assert "neck (no joint named" in message and "no head to stand in for it" in message
    assert "head (no joint named" in message
    assert "hand_l (no joint named" in message and "knee_r (no joint named" in message


def test_missing_head_of_a_neckless_cmu_skeleton_is_named(motions):
    sk = motions["cmu_16_15_noneck.bvh"].skeleton
    renamed = Skeleton(
        names=tuple("Skull" if n == "Head" else n for n in sk.names),
        parents=sk.parents,
        offsets=sk.offsets,
        channels=sk.channels,
        end_sites=sk.end_sites,
    )
    with pytest.raises(ValueError) as info:
        detect_chain_map(renamed, "cmu")
    message = str(info.value)
    assert "convention 'cmu' matched 17 of 19 roles" in message
    assert "neck (no joint named 'Neck' or 'lowerneck', and no head to stand in for it)" in message
    assert "head (no joint named 'Head' or 'head')" in message


# --------------------------------------------------------------------------- body height
def test_body_height(motions):
    heights = {name: body_height(m) for name, m in motions.items()}
    assert heights["cmu_16_15_walk.bvh"] == pytest.approx(26.02, abs=0.01)  # CMU unit
    assert heights["cmu_13_17_boxing.bvh"] == pytest.approx(25.52, abs=0.01)
    assert heights["biovision_louise.bvh"] == pytest.approx(171.97, abs=0.01)  # cm
    with pytest.raises(ValueError, match="up_axis"):
        body_height(motions["cmu_16_15_walk.bvh"], up_axis=3)


# --------------------------------------------------------------------------- IK figures
# Pinned as measured (bench/bench_skeletons.py), percent of body height: the mean over all
# joints, and the worst per-joint mean over joints with children. Before chains.body_model
# took the clavicle's neutral from the rig's rest pose and the lateral axis from the
# shoulders where the clavicles coincide, CMU's shoulders sat 7.7-11.3 % away and Biovision /
# neckless files gave NaN. With the spine's prior towards the performer's median curve
# (synthesis.ik.habitual) the Xia-style file went 3.02 -> 2.58 %, the CMU walk 2.78 -> 2.36 %.
@pytest.mark.parametrize(
    ("name", "all_now", "children_now"),
    [
        ("cmu_16_15_walk.bvh", 0.48, 2.36),
        ("cmu_13_17_boxing.bvh", 0.66, 2.84),
        ("xia_style_synthetic.bvh", 0.61, 2.58),
        ("cmu_16_15_noneck.bvh", 0.39, 2.12),
        ("biovision_louise.bvh", 0.54, 2.93),
    ],
)
def test_conventions_figures_now(motions, name, all_now, children_now):
    figures = _figures(motions[name])
    assert figures["all"] == pytest.approx(all_now, abs=0.05)
    assert figures["all"] <= 1.5
    assert figures["children"] == pytest.approx(children_now, abs=0.3)


@pytest.mark.parametrize("name", [*CMU_FILES, "biovision_louise.bvh", "cmu_16_15_noneck.bvh"])
def test_joints_with_children_within_3_percent(motions, name):
    assert _figures(motions[name])["children"] <= 3.0


# The worst joint was LeftArm at 3.02 %: the recorded spine is an S-curve nearly constant
# over the walk (LowerBack/Spine bent forward 3-5 deg), which the head and shoulder-sphere
# targets do not fix; a prior towards a straight spine spread the bend evenly. The prior
# now pulls towards the performer's median spine bend (synthesis.ik.habitual): 2.58 %.
def test_xia_style_joints_with_children_within_3_percent(motions):
    assert _figures(motions["xia_style_synthetic.bvh"])["children"] <= 3.0


# --------------------------------------------------------------------------- translations
def _translation_columns(motion: Motion) -> list[int]:
    sk = motion.skeleton
    return [
        sk.channel_column(j, c)
        for j in range(1, sk.n_joints)
        for c in sk.channels[j]
        if c in POSITION_CHANNELS
    ]


def test_translation_channels_survive_read_and_write(motions, tmp_path):
    motion = motions["pybvh_synthetic_stretch.bvh"]
    columns = _translation_columns(motion)
    assert len(columns) == 9  # LeftShoulder, LeftArm, RightShoulder
    left = motion.skeleton.channel_column("LeftShoulder", "Xposition")
    assert motion.values[:, left : left + 3].tolist()[:3] == [[8, 12, 0], [11, 10.5, 2], [0, 0, 0]]
    write_bvh(motion, tmp_path / "out.bvh", precision=12)  # 12 digits: exact for these
    again = read_bvh(tmp_path / "out.bvh")
    np.testing.assert_array_equal(again.values, motion.values)
    np.testing.assert_allclose(parse_bvh(format_bvh(motion)).values, motion.values, atol=1e-4)  # 6 digits


def test_translation_channels_move_the_joints(motions):
    motion = motions["pybvh_synthetic_stretch.bvh"]
    sk = motion.skeleton
    rotations, positions = global_transforms(motion)
    chest, shoulder = sk.index("Chest"), sk.index("LeftShoulder")
    local = np.einsum("fji,fj->fi", rotations[:, chest], positions[:, shoulder] - positions[:, chest])
    left = sk.channel_column("LeftShoulder", "Xposition")
    np.testing.assert_allclose(local, motion.values[:, left : left + 3], atol=1e-9)
    # and the rebuilt motion keeps them when they are handed over
    rot, trans = local_transforms(motion)
    rebuilt = motion_from_local_rotations(sk, rot, trans[:, 0], motion.frame_time, translations=trans)
    np.testing.assert_allclose(rebuilt.values, motion.values, atol=1e-9)


def test_reconstruction_keeps_translation_channels(motions):
    motion = motions["pybvh_synthetic_stretch.bvh"]
    rebuilt, _ = reconstruct(motion)
    columns = _translation_columns(motion)
    np.testing.assert_allclose(rebuilt.values[:, columns], motion.values[:, columns], atol=1e-6)


def test_reconstruction_solves_with_the_per_frame_bones(motions):
    """The IK's kinematics use each frame's translations, not only its output: the
    stretched shoulder's joints land where the capture has them (they were 4.6 % of the
    body height away, the worst joint, when the chains were built from rest offsets)."""
    figures = _figures(motions["pybvh_synthetic_stretch.bvh"])
    assert figures["children"] <= 1.0 and figures["all"] <= 0.6


# --------------------------------------------------------------------------- files
def test_written_files_get_ordinary_permissions(motions, tmp_path):
    mask = os.umask(0o022)
    os.umask(mask)
    write_bvh(motions["pybvh_synthetic_stretch.bvh"], tmp_path / "out.bvh")
    assert (tmp_path / "out.bvh").stat().st_mode & 0o777 == 0o666 & ~mask


def test_body_model_of_the_cmu_files(motions):
    for name in CMU_FILES:
        sk = motions[name].skeleton
        model = body_model(sk, detect_chain_map(sk))  # the rest pose is a standing T-pose
        assert np.all(np.isfinite(model.neutral)) and np.all(np.isfinite(model.axes))
