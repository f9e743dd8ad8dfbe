import numpy as np
import pytest

from coach_core.articulated import bind_points, edge_support, refine_pose
from coach_core.skeleton import JOINT_INDEX, LIMBS, N_JOINTS
from coach_core.synthetic import SwingParams, render_clip

J = JOINT_INDEX


def outline(joints: np.ndarray, width: float, per_limb: int = 14):
    """Edge points on both sides of every limb, with their gradient orientation."""
    points, orientation = [], []
    for a, c in LIMBS:
        axis = joints[c] - joints[a]
        normal = np.array([-axis[1], axis[0]]) / np.hypot(*axis)
        for u in np.linspace(0.1, 0.9, per_limb):
            for side in (-1.0, 1.0):
                points.append(joints[a] + u * axis + side * width * normal)
                orientation.append(np.mod(np.arctan2(normal[1], normal[0]), np.pi))
    return np.asarray(points), np.asarray(orientation)


def standing_pose(scale: float = 400.0) -> np.ndarray:
    frame = render_clip("golf", swing=SwingParams(), fps=30.0, noise=0.0, seed=0)[0]
    pose = frame.joints[int(0.9 * 30)]  # mid-backswing: arms away from the body
    return pose / (pose[:, 1].max() - pose[:, 1].min()) * scale


def turn_forearms(pose: np.ndarray, degrees: float) -> np.ndarray:
    turned = pose.copy()
    angle = np.radians(degrees)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    for side in ("left", "right"):
        elbow, wrist = J[f"{side}_elbow"], J[f"{side}_wrist"]
        turned[wrist] = pose[elbow] + rotation @ (pose[wrist] - pose[elbow])
    return turned


def test_a_frame_equal_to_its_key_frame_keeps_the_joints():
    key = standing_pose()
    points, orientation = outline(key, 8.0)
    binding = bind_points(key, points, orientation, 400.0)
    refined = refine_pose(key, key, binding, points, orientation, 400.0)
    assert np.abs(refined - key).max() < 1e-6


def test_refinement_recovers_turned_forearms_the_transfer_missed():
    key = standing_pose()
    target = turn_forearms(key, 12.0)
    key_points, key_orientation = outline(key, 8.0)
    frame_points, frame_orientation = outline(target, 8.0, per_limb=23)  # other samples
    binding = bind_points(key, key_points, key_orientation, 400.0)
    refined = refine_pose(key, key, binding, frame_points, frame_orientation, 400.0, iterations=8)
    wrists = [J["left_wrist"], J["right_wrist"]]
    before = np.hypot(*(key - target)[wrists].T)
    after = np.hypot(*(refined - target)[wrists].T)
    assert before.min() > 15.0
    assert after.max() < 0.25 * before.min()
    others = [i for i in range(N_JOINTS) if i not in wrists]
    assert np.hypot(*(refined - target)[others].T).max() < 4.0


def test_hidden_joints_stay_hidden_and_a_bare_frame_changes_nothing():
    key = standing_pose()
    points, orientation = outline(key, 8.0)
    labelled = key.copy()
    labelled[J["left_wrist"]] = np.nan
    binding = bind_points(labelled, points, orientation, 400.0)
    refined = refine_pose(labelled, labelled, binding, points, orientation, 400.0)
    assert np.isnan(refined[J["left_wrist"]]).all()
    assert np.isfinite(np.delete(refined, J["left_wrist"], axis=0)).all()
    untouched = refine_pose(key, key, binding, points[:5], orientation[:5], 400.0)
    assert untouched == pytest.approx(key)


def test_binding_reproduces_the_key_points():
    key = standing_pose()
    points, orientation = outline(key, 8.0)
    binding = bind_points(key, points, orientation, 400.0)
    a = key[binding.parent, 0] + 1j * key[binding.parent, 1]
    c = key[binding.child, 0] + 1j * key[binding.child, 1]
    rebuilt = a + binding.z * (c - a)
    assert np.column_stack([rebuilt.real, rebuilt.imag]) == pytest.approx(points)
    assert binding.weight.min() > 0.5  # every outline point lies next to its limb


def test_edge_support_is_full_for_the_right_pose_and_drops_for_a_limb_out_of_place():
    key = standing_pose()
    points, orientation = outline(key, 8.0)
    binding = bind_points(key, points, orientation, 400.0)
    frame_points, _ = outline(key, 8.0, per_limb=23)
    assert edge_support(key, binding, frame_points, 400.0) > 0.95
    wrong = turn_forearms(key, 40.0)
    forearm_share = 2 / len(LIMBS)  # two forearms out of the limbs, as many points each
    dropped = edge_support(key, binding, frame_points, 400.0) - edge_support(
        wrong, binding, frame_points, 400.0
    )
    assert dropped > 0.5 * forearm_share
    assert edge_support(key, binding, frame_points[:0], 400.0) == 0.0
