"""A bow the spine never made is taken at the hips: the pelvis leans, the head stays up."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from synthesis.chains import body_model
from synthesis.demo_actor import ACTIONS, generate_clip
from synthesis.ik import solve_ik
from synthesis.ik.pelvis_lean import MARGIN, head_range, head_rise, lean_pelvis
from synthesis.kinematics import forward_kinematics, local_transforms
from synthesis.mapping import detect_chain_map
from synthesis.rotations import rotation_exp
from synthesis.trajectories import extract_trajectories


@pytest.fixture(scope="module")
def demo():
    motions = [generate_clip(action, "neutral", rng=0, fps=50.0) for action in ACTIONS]
    skeleton = motions[0].skeleton
    chain_map = detect_chain_map(skeleton)
    model = body_model(skeleton, chain_map)
    rotations = np.concatenate([local_transforms(m)[0] for m in motions])
    return motions, chain_map, model, rotations


def _head_rise(motion, roles):
    return head_rise(forward_kinematics(motion), roles)


def test_head_range_covers_the_recordings_and_its_axes_are_orthonormal(demo):
    _, _, model, rotations = demo
    span = head_range(model, rotations, margin=0.0)
    axes = np.stack([span.lateral, span.up, span.forward])
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)
    # the demo's bow and pick bend the spine forward some 15-30 degrees, never back much
    assert np.radians(10) < span.pitch[1] < np.radians(45)
    assert -np.radians(10) < span.pitch[0] < np.radians(5)
    assert -np.radians(20) < span.roll[0] < 0 < span.roll[1] < np.radians(20)
    wider = head_range(model, rotations)
    assert wider.pitch[1] == pytest.approx(span.pitch[1] + MARGIN)
    assert wider.roll[0] == pytest.approx(span.roll[0] - MARGIN)
    with pytest.raises(ValueError, match="margin"):
        head_range(model, rotations, margin=-1.0)
    with pytest.raises(ValueError, match="rotations"):
        head_range(model, rotations[:, :-1])


@pytest.mark.parametrize("heading", [0.0, 0.7])
def test_lean_turns_the_pelvis_by_the_excess_and_not_inside_the_range(demo, heading):
    _, _, model, rotations = demo
    span = head_range(model, rotations)
    (p0, p1), (r0, r1) = span.pitch, span.roll
    pitch = np.array([p0 - 0.3, p0 + 0.01, 0.5 * (p0 + p1), p1 + 0.4, p1 + 0.2, 0.0])
    roll = np.array([0.0, 0.0, r1 - 0.01, 0.0, r0 - 0.3, r1 + 0.5])
    head = 50.0 * span.direction(pitch, roll)
    root = np.broadcast_to(rotation_exp(np.array([0.0, heading, 0.0])), (6, 3, 3)).copy()
    frame = root.copy()  # the head given in the (unturned) pelvis's own axes
    leaned = lean_pelvis(root, head, frame, span)
    np.testing.assert_allclose(leaned[1:3], root[1:3], atol=1e-15)  # inside: untouched
    seen = np.einsum("fij,fj->fi", np.swapaxes(leaned, -1, -2) @ frame, head)
    pitch_seen, roll_seen = span.angles(seen)
    np.testing.assert_allclose(pitch_seen, np.clip(pitch, p0, p1), atol=1e-12)
    np.testing.assert_allclose(roll_seen, np.clip(roll, r0, r1), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(seen, axis=-1), 50.0)  # a turn, not a squash
    # the turn is the smallest one: about the lateral axis alone for a pure bow
    turn = np.swapaxes(root[3], -1, -2) @ leaned[3]
    np.testing.assert_allclose(turn @ span.lateral, span.lateral, atol=1e-12)


def test_an_upright_pelvis_under_a_pick_leans_instead_of_folding_the_spine(demo):
    """The pick's head trajectory (down to the floor) with the pelvis held upright, what
    independent LGB processes can hand the IK: without the lean the spine folds to its
    limits (60 and 52 deg), the head sinks towards the shoulders and misses by 16 cm;
    with it the head keeps its height above them and is met within 1.6 cm, the pelvis
    and legs taking the rest of the bend at the hips."""
    motions, chain_map, model, rotations = demo
    pick = motions[ACTIONS.index("pick")]
    trajectories = extract_trajectories(pick, chain_map)
    # the world pelvis orientation of the first frame held for the whole clip
    upright = np.broadcast_to(trajectories.root_rotations[0], trajectories.root_rotations.shape).copy()
    held = replace(trajectories, root_rotations=upright)
    model = body_model(pick.skeleton, chain_map)
    options = dict(model=model, habitual=rotations)
    folded = solve_ik(held, pick.skeleton, chain_map, **options)
    leaned = solve_ik(held, pick.skeleton, chain_map, within_habit=True, **options)
    recorded = _head_rise(pick, model.roles).min()
    assert _head_rise(folded.motion, model.roles).min() < 0.8 * recorded
    assert np.percentile(folded.errors["head"], 99) > 8.0  # cm
    assert _head_rise(leaned.motion, model.roles).min() > 0.95 * recorded
    assert np.percentile(leaned.errors["head"], 99) < 2.5
    for target in ("foot_l", "foot_r", "hand_l", "hand_r"):
        assert np.percentile(leaned.errors[target], 99) < 1.0, target
