import numpy as np
import pytest

from coach_core.errors import InvalidInputError
from coach_core.postprocess import (
    enforce_limb_lengths,
    fill_gaps,
    fill_gaps_kinematic,
    limb_length_bounds,
    refine_trajectories,
)
from coach_core.skeleton import JOINT_INDEX, LIMBS, N_JOINTS


def test_fill_gaps_is_exact_on_linear_motion_and_keeps_known_points():
    t = np.arange(20, dtype=float)
    joints = np.zeros((20, N_JOINTS, 2))
    joints[:, :, 0] = 3.0 * t[:, None] + np.arange(N_JOINTS)
    joints[:, :, 1] = -2.0 * t[:, None]
    holed = joints.copy()
    holed[[3, 4, 5, 11], 2] = np.nan
    holed[0, 7] = np.nan
    filled = fill_gaps(holed)
    np.testing.assert_allclose(filled[1:], joints[1:], atol=1e-9)
    np.testing.assert_allclose(filled[0, 7], joints[1, 7])  # a leading gap holds its first value
    np.testing.assert_array_equal(filled[~np.isnan(holed)], joints[~np.isnan(holed)])


def swinging_arm(n: int, turn_per_frame: float) -> np.ndarray:
    """A still body whose right arm turns about its shoulder at a steady angular speed, with
    the elbow bent a steady 30 degrees: exact for interpolation in limb angles."""
    joints = np.tile(np.arange(N_JOINTS, dtype=float)[None, :, None] * 10.0, (n, 1, 2))
    shoulder = joints[0, JOINT_INDEX["right_shoulder"]]
    upper = turn_per_frame * np.arange(n)
    fore = upper + np.radians(30.0)
    elbow = shoulder + 80.0 * np.column_stack([np.cos(upper), np.sin(upper)])
    joints[:, JOINT_INDEX["right_elbow"]] = elbow
    joints[:, JOINT_INDEX["right_wrist"]] = elbow + 70.0 * np.column_stack(
        [np.cos(fore), np.sin(fore)]
    )
    return joints


def test_kinematic_fill_follows_a_turning_arm_where_positions_cut_the_chord():
    truth = swinging_arm(16, 0.5)  # a golfer's hands through impact at 30 fps
    holed = truth.copy()
    arm = [JOINT_INDEX["right_elbow"], JOINT_INDEX["right_wrist"]]
    for j in arm:
        holed[6:9, j] = np.nan
    kinematic = fill_gaps_kinematic(holed)
    positional = fill_gaps(holed)
    np.testing.assert_allclose(kinematic, truth, atol=1e-6)
    assert np.hypot(*(positional - truth)[6:9, arm].T).max() > 10.0


def test_kinematic_fill_keeps_turning_across_a_gap_of_more_than_half_a_turn():
    truth = swinging_arm(20, 1.1)  # 4.4 rad between the samples around the gap
    holed = truth.copy()
    for j in (JOINT_INDEX["right_elbow"], JOINT_INDEX["right_wrist"]):
        holed[8:11, j] = np.nan
    np.testing.assert_allclose(fill_gaps_kinematic(holed), truth, atol=1e-6)


def test_a_hip_measured_a_little_off_moves_the_filled_leg_no_farther_than_itself():
    # A still leg, hidden for three frames, beside a hip measured 6 px off in the middle one.
    # Its short piece from the pelvis then points 20-odd degrees away; a thigh filled at its
    # angle to that piece would swing the knee and ankle out with it.
    truth = swinging_arm(12, 0.0)
    holed = truth.copy()
    hip, knee, ankle = (JOINT_INDEX[f"right_{j}"] for j in ("hip", "knee", "ankle"))
    holed[4:7, [knee, ankle]] = np.nan
    off = np.array([6.0, -6.0]) / np.sqrt(2.0)  # across the piece from the pelvis
    holed[5, hip] += off
    filled = fill_gaps_kinematic(holed)
    for j in (knee, ankle):
        assert np.hypot(*(filled[4:7, j] - truth[4:7, j]).T).max() <= 6.0 + 1e-6


def test_kinematic_fill_keeps_known_joints_and_fills_a_limb_never_seen_in_position():
    truth = swinging_arm(12, 0.2)
    holed = truth.copy()
    holed[:, JOINT_INDEX["left_elbow"]] = np.nan
    holed[5, JOINT_INDEX["left_elbow"]] = truth[5, JOINT_INDEX["left_elbow"]]
    holed[2, JOINT_INDEX["pelvis"]] = np.nan
    filled = fill_gaps_kinematic(holed)
    known = np.all(np.isfinite(holed), axis=2)
    np.testing.assert_array_equal(filled[known], truth[known])
    assert np.isfinite(filled).all()
    np.testing.assert_allclose(
        filled[:, JOINT_INDEX["left_elbow"]],
        truth[5, JOINT_INDEX["left_elbow"]][None].repeat(12, 0),
    )
    with pytest.raises(InvalidInputError, match="joints"):
        fill_gaps_kinematic(np.zeros((4, 14, 2)))


def test_fill_gaps_respects_max_gap():
    joints = np.tile(np.arange(10.0)[:, None, None], (1, N_JOINTS, 2))
    joints[2:7, 0] = np.nan
    joints[8, 1] = np.nan
    filled = fill_gaps(joints, max_gap=3)
    assert np.isnan(filled[2:7, 0]).all()
    assert filled[8, 1, 0] == pytest.approx(8.0)


def test_fill_gaps_rejects_wrong_shape():
    with pytest.raises(InvalidInputError, match="joints"):
        fill_gaps(np.zeros((4, 15)))


def test_overlong_limbs_are_pulled_back_along_the_limb():
    joints = np.zeros((10, N_JOINTS, 2))
    for i, (parent, child) in enumerate(LIMBS):
        joints[:, child] = joints[:, parent] + [0.0, 10.0 + i]
    bounds = limb_length_bounds(joints, np.ones((10, N_JOINTS)))
    stretched = joints.copy()
    wrist, elbow = 4, 3
    stretched[5, wrist] = stretched[5, elbow] + [0.0, 40.0]
    fixed = enforce_limb_lengths(stretched, bounds, slack=1.0)
    limb = LIMBS.index((elbow, wrist))
    assert np.linalg.norm(fixed[5, wrist] - fixed[5, elbow]) == pytest.approx(bounds[limb])
    assert fixed[5, wrist, 0] == pytest.approx(fixed[5, elbow, 0])  # same direction
    np.testing.assert_array_equal(np.delete(fixed, 5, axis=0), np.delete(joints, 5, axis=0))


def test_refine_fills_undecidable_and_rejects_a_jump():
    t = np.linspace(0.0, 1.0, 30)
    joints = np.zeros((30, N_JOINTS, 2))
    for j in range(N_JOINTS):
        joints[:, j, 0] = 100 + 20 * j + 30 * np.sin(2 * np.pi * t)
        joints[:, j, 1] = 200 - 10 * j
    confidence = np.ones((30, N_JOINTS))
    noisy = joints.copy()
    noisy[12, 4] += [60.0, -50.0]  # a tracking error
    noisy[20, 6] = np.nan  # undecidable
    confidence[20, 6] = 0.0
    refined, filled = refine_trajectories(noisy, confidence, scale=300.0, smooth_window=1)
    assert filled[12, 4]
    assert filled[20, 6]
    assert filled.sum() == 2
    assert np.linalg.norm(refined[12, 4] - joints[12, 4]) < 3.0
    assert np.linalg.norm(refined[20, 6] - joints[20, 6]) < 3.0


def test_outliers_are_single_jumps_not_a_fast_downswing():
    from coach_core.postprocess import temporal_outliers
    from coach_core.synthetic import SwingParams, render_clip

    clip, _ = render_clip("golf", swing=SwingParams(downswing_s=0.2), fps=30.0, seed=0)
    joints = clip.joints.copy()
    scale = float(np.ptp(joints[:, :, 1]))
    assert not temporal_outliers(joints, scale).any()  # hands cover ~0.2 body a frame here
    top, impact = round(clip.events["top"] * 30), round(clip.events["impact"] * 30)
    # At address, in the backswing, early in the downswing and at the fastest point.
    jumps = {(3, 4): 0.12, (top - 8, 7): 0.12, (top + 2, 4): 0.2, (impact - 1, 3): 0.5}
    for (frame, joint), size in jumps.items():
        joints[frame, joint] += size * scale * np.array([0.6, 0.8])
    found = temporal_outliers(joints, scale)
    assert {tuple(int(v) for v in ij) for ij in np.argwhere(found)} == set(jumps)


def two_hands_on_a_grip(n: int) -> np.ndarray:
    """The right arm swinging, the left wrist a steady hand's width beside the right wrist."""
    joints = swinging_arm(n, 0.08)
    joints[:, JOINT_INDEX["left_wrist"]] = joints[:, JOINT_INDEX["right_wrist"]] + [12.0, -5.0]
    return joints


def test_a_hand_hidden_for_long_stays_beside_the_hand_it_moved_with():
    truth = two_hands_on_a_grip(60)
    holed = truth.copy()
    left = JOINT_INDEX["left_wrist"]
    holed[:30, left] = np.nan  # hidden behind the trail hand from the start
    holed[40:52, left] = np.nan  # and again, for longer than a turn is interpolated
    filled = fill_gaps_kinematic(holed)
    np.testing.assert_allclose(filled[:, left], truth[:, left], atol=1e-6)
    # Held where it was first seen, it would be left behind by the swinging arm.
    held = fill_gaps(holed)
    assert np.hypot(*(held[:30, left] - truth[:30, left]).T).max() > 50.0


def test_a_hidden_joint_that_moved_apart_from_its_counterpart_is_held_as_before():
    truth = swinging_arm(60, 0.08)  # the left wrist still while the right one swings
    holed = truth.copy()
    left = JOINT_INDEX["left_wrist"]
    holed[:30, left] = np.nan
    filled = fill_gaps_kinematic(holed)
    np.testing.assert_allclose(filled[:30, left], truth[30, left][None].repeat(30, 0))


def test_frames_with_nothing_measured_leave_the_counterpart_fill_quiet():
    truth = two_hands_on_a_grip(40)
    holed = truth.copy()
    holed[:5] = np.nan  # the clip opens on frames where no joint was found
    holed[5:25, JOINT_INDEX["left_wrist"]] = np.nan
    filled = fill_gaps_kinematic(holed)  # warnings are errors in the tests
    left = JOINT_INDEX["left_wrist"]
    np.testing.assert_allclose(filled[5:, left], truth[5:, left], atol=1e-6)
