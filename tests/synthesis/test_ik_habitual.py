"""The spine's posture prior pulls towards the performer's median spine curve."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from synthesis.bvh import read_bvh
from synthesis.chains import body_model
from synthesis.ik import solve_ik
from synthesis.ik.chain_solver import chain_solvers
from synthesis.ik.habitual import habitual_torso, prior_postures
from synthesis.kinematics import forward_kinematics, local_transforms
from synthesis.mapping import detect_chain_map
from synthesis.postures import joint_angles
from synthesis.trajectories import extract_trajectories

XIA = Path(__file__).resolve().parents[1] / "data" / "bvh" / "xia_style_synthetic.bvh"


@pytest.fixture(scope="module")
def xia():
    motion = read_bvh(XIA)
    chain_map = detect_chain_map(motion.skeleton)
    return motion, chain_map, body_model(motion.skeleton, chain_map)


def test_habitual_torso_is_the_median_spine_bend_and_straight_otherwise(xia):
    motion, _, model = xia
    rotations = local_transforms(motion)[0]
    habit = habitual_torso(model, rotations)
    angles = joint_angles(model, rotations)
    expected = []
    for spec in model.chains["torso"]:
        median = np.median(angles[spec.role], axis=0)
        bend = spec.kind != "neck"
        expected += [median[0] if bend and d == "x" else 0.0 for d in spec.dofs]
    np.testing.assert_allclose(habit, expected, atol=1e-12)
    # the recorded lower back is bent forward a few degrees: not a straight spine
    spine0 = model.chains["torso"][0]
    assert spine0.kind == "spine"
    assert 2.0 < abs(np.degrees(habit[spine0.dofs.index("x")])) < 8.0
    assert [s.kind for s in model.chains["torso"]].count("neck") == 2
    assert np.all(habit[-6:] == 0.0)


def test_habitual_torso_refuses_rotations_of_another_skeleton(xia):
    _, _, model = xia
    with pytest.raises(ValueError, match="rotations"):
        habitual_torso(model, np.tile(np.eye(3), (4, model.skeleton.n_joints + 1, 1, 1)))
    with pytest.raises(ValueError, match="rotations"):
        habitual_torso(model, np.zeros((0, model.skeleton.n_joints, 3, 3)))


def test_prior_postures_clip_to_the_limits_and_leave_other_chains_standing(xia):
    _, _, model = xia
    torso, arms = chain_solvers(model)[:2]
    wild = np.full(torso.n, 10.0)  # radians, far outside every limit
    np.testing.assert_array_equal(prior_postures(torso, {"torso": wild})[0], torso.upper[0])
    np.testing.assert_array_equal(prior_postures(arms, {"torso": wild}), arms.standing)


def test_the_prior_moves_the_redundant_spine_not_the_targets(xia):
    """Same trajectories, with and without the habitual curve: the targets are met (the
    prior acts in their null space; 0.02 file units is 0.08 % of this body's height),
    no worse with the curve, and the upper spine lands nearer the capture with it."""
    motion, chain_map, model = xia
    rotations = local_transforms(motion)[0]
    trajectories = extract_trajectories(motion, chain_map)
    straight = solve_ik(trajectories, motion.skeleton, chain_map, model=model)
    curved = solve_ik(trajectories, motion.skeleton, chain_map, model=model, habitual=rotations)
    for name, errors in curved.errors.items():
        assert errors.mean() < 0.02 and errors.mean() <= straight.errors[name].mean() + 1e-3, name
    capture = forward_kinematics(motion)
    for joint in ("Spine1", "LeftArm"):  # 0.48 -> 0.40 and 0.76 -> 0.63 file units
        j = motion.skeleton.index(joint)
        off_straight = np.linalg.norm(
            forward_kinematics(straight.motion)[:, j] - capture[:, j], axis=-1
        ).mean()
        off_curved = np.linalg.norm(forward_kinematics(curved.motion)[:, j] - capture[:, j], axis=-1).mean()
        assert off_curved < 0.9 * off_straight, (joint, off_curved, off_straight)
