"""Tests for synthesis/chains.py and synthesis/postures.py: anatomical frames, joint-limit data."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis.bvh import read_bvh
from synthesis.chains import (
    CHAINS,
    body_model,
    deviations_from_local,
    load_joint_limits,
    local_from_deviations,
    rest_pose_is_standing,
    standing_frame,
)
from synthesis.demo.skeleton import demo_skeleton
from synthesis.kinematics import local_transforms
from synthesis.mapping import detect_chain_map
from synthesis.postures import limit_report
from synthesis.skeleton import Skeleton

BVH_DATA = Path(__file__).resolve().parents[1] / "data" / "bvh"


def test_limits_file_is_valid_and_mirrored_for_the_right_side():
    data = load_joint_limits()
    assert {"spine", "neck", "clavicle", "shoulder", "elbow", "hip", "knee"} <= set(data["joints"])
    skeleton = demo_skeleton()
    model = body_model(skeleton, detect_chain_map(skeleton))
    assert set(model.chains) == set(CHAINS)
    by_role = {spec.role: spec for chain in model.chains.values() for spec in chain}
    assert by_role["knee_l"].dofs == ("x",) and by_role["elbow_r"].dofs == ("x",)
    for part in ("clavicle", "shoulder", "hip"):
        left, right = by_role[f"{part}_l"], by_role[f"{part}_r"]
        for k, dof in enumerate(left.dofs):
            if dof == "x":
                assert (right.lower[k], right.upper[k]) == (left.lower[k], left.upper[k])
            else:
                assert (right.lower[k], right.upper[k]) == (-left.upper[k], -left.lower[k])
    # human-plausible: the knee and the elbow bend one way only, about 150 degrees
    knee, elbow = np.degrees(by_role["knee_l"].upper[0]), np.degrees(by_role["elbow_l"].lower[0])
    assert knee <= 10 and elbow >= -10
    assert 140 <= -np.degrees(by_role["knee_l"].lower[0]) <= 160
    assert 140 <= np.degrees(by_role["elbow_l"].upper[0]) <= 160


def test_bad_limit_files_are_rejected_with_the_joint_named(tmp_path):
    data = load_joint_limits()
    data["joints"]["knee"]["dofs"]["x"] = [10, -10]
    path = tmp_path / "limits.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="knee"):
        load_joint_limits(path)


def test_demo_actor_neutral_posture_is_anatomical():
    """On a T-pose rest skeleton the neutral posture is the T-pose itself, legs down."""
    skeleton = demo_skeleton()
    chain_map = detect_chain_map(skeleton)
    model = body_model(skeleton, chain_map)
    # neutral local rotations of the demo's T-pose rest are (nearly) the identity; the
    # trunk bones of the rest pose lean a few degrees (offsets (0, 9, -1), (0, 10, 1.5))
    for role, most in (
        ("hip_l", 1),
        ("knee_r", 1),
        ("shoulder_l", 1),
        ("elbow_r", 1),
        ("spine0", 10),
        ("neck", 10),
    ):
        angle = Rotation.from_matrix(model.neutral[model.roles[role]]).magnitude()
        assert np.degrees(angle) < most, role
    rest = np.zeros((1, skeleton.n_joints, 3, 3)) + np.eye(3)
    np.testing.assert_allclose(
        local_from_deviations(model, deviations_from_local(model, rest)), rest, atol=1e-12
    )


def test_bandai_rest_pose_needs_a_reference_and_the_error_says_so(bandai_motion):
    skeleton = bandai_motion.skeleton
    chain_map = detect_chain_map(skeleton)
    with pytest.raises(ValueError, match="not a standing posture"):
        body_model(skeleton, chain_map)
    rotations = local_transforms(bandai_motion)[0]
    frame = standing_frame(skeleton, chain_map, rotations)
    model = body_model(skeleton, chain_map, reference=rotations[frame])
    np.testing.assert_allclose(
        local_from_deviations(model, deviations_from_local(model, rotations)), rotations, atol=1e-12
    )


def _builds(skeleton: Skeleton) -> bool:
    try:
        body_model(skeleton, detect_chain_map(skeleton))
    except ValueError as error:
        assert "not a standing posture" in str(error)
        return False
    return True


def _bent(skeleton: Skeleton, role: str, offset: tuple[float, float, float]) -> Skeleton:
    """``skeleton`` with the rest offset of ``role``'s joint replaced (a bent rest pose)."""
    offsets = skeleton.offsets.copy()
    offsets[detect_chain_map(skeleton)[role]] = offset
    return dataclasses.replace(skeleton, offsets=offsets)


def test_rest_pose_check_says_whether_the_build_takes_the_rest_pose(bandai_motion):
    """The check runs the build's standing test alone: the same answer on every rig we
    have (T-poses, Bandai's bones along X) and on rest poses bent at a knee or the neck
    (standing or not by the test's 60 degrees)."""
    skeletons = {"bandai": bandai_motion.skeleton, "demo": demo_skeleton()}
    skeletons.update({p.name: read_bvh(p).skeleton for p in sorted(BVH_DATA.glob("*.bvh"))})
    demo = demo_skeleton()
    demo_map = detect_chain_map(demo)
    shin = float(np.linalg.norm(demo.offsets[demo_map["ankle_l"]]))
    neck = float(np.linalg.norm(demo.offsets[demo_map["head"]]))
    # the shin forward by 80 deg (not standing), by 30 deg (standing), the head 70 deg back
    for label, role, vector in (
        ("knee 80", "ankle_l", (0.0, -shin * np.cos(np.radians(80)), shin * np.sin(np.radians(80)))),
        ("knee 30", "ankle_l", (0.0, -shin * np.cos(np.radians(30)), shin * np.sin(np.radians(30)))),
        ("neck 70", "head", (0.0, neck * np.cos(np.radians(70)), -neck * np.sin(np.radians(70)))),
    ):
        skeletons[label] = _bent(demo, role, vector)
    answers = {}
    for name, skeleton in skeletons.items():
        answers[name] = rest_pose_is_standing(skeleton, detect_chain_map(skeleton))
        assert answers[name] == _builds(skeleton), name
    assert not answers["bandai"] and not answers["knee 80"] and not answers["neck 70"]
    assert answers["demo"] and answers["knee 30"] and answers["cmu_16_15_walk.bvh"]


def test_every_bandai_recording_stays_inside_the_joint_limits(bandai_motions):
    """The limits are wide enough for real actors: no frame of the 20 files is clamped.

    A hinge (knee, elbow) bends in one plane; a recording's bend out of that plane is
    rewritten exactly with the parent's twist, except for an almost straight joint
    (bend under 3 degrees), whose small off-plane bend is reported and stays below 2.
    """
    for name, motion in bandai_motions.items():
        skeleton = motion.skeleton
        chain_map = detect_chain_map(skeleton)
        rotations = local_transforms(motion)[0]
        model = body_model(
            skeleton, chain_map, reference=rotations[standing_frame(skeleton, chain_map, rotations)]
        )
        for row in limit_report(model, rotations):
            if row["dof"] == "off_plane":
                assert max(abs(row["min_deg"]), abs(row["max_deg"])) < 2.0, (name, row)
            else:
                assert row["outside"] == 0.0, (name, row)


def test_demo_actor_recordings_stay_inside_the_joint_limits():
    from synthesis.demo_actor import generate_clip

    skeleton = demo_skeleton()
    model = body_model(skeleton, detect_chain_map(skeleton))
    for action in ("walk", "wave", "bow", "pick"):
        for emotion in ("happiness", "sadness", "stress"):
            motion = generate_clip(action, emotion, rng=1, fps=50.0)
            for row in limit_report(model, local_transforms(motion)[0]):
                if row["dof"] != "off_plane":
                    assert row["outside"] == 0.0, (action, emotion, row)


def test_standing_frame_from_the_callers_global_rotations_is_the_same_frame(bandai_motions):
    """reconstruct passes the capture's world rotations it already has: the products are
    the same to the bit, so the frame is too; a wrong array is refused or changes it."""
    from synthesis.chains import _global_rotations
    from synthesis.kinematics import global_from_local

    for motion in list(bandai_motions.values())[:6]:
        skeleton, chain_map = motion.skeleton, detect_chain_map(motion.skeleton)
        rotations, translations = local_transforms(motion)
        world = global_from_local(skeleton, rotations, translations)[0]
        assert np.array_equal(world, _global_rotations(skeleton, rotations))
        frame = standing_frame(skeleton, chain_map, rotations)
        assert standing_frame(skeleton, chain_map, rotations, global_rotations=world) == frame
        # the frame is read from the given products: the recording reversed moves it
        reversed_frame = standing_frame(skeleton, chain_map, rotations, global_rotations=world[::-1])
        assert reversed_frame == len(rotations) - 1 - frame
    with pytest.raises(ValueError, match="global_rotations"):
        standing_frame(skeleton, chain_map, rotations, global_rotations=world[:-1])
