import numpy as np
import pytest

from coach_core.errors import InvalidInputError
from coach_core.postprocess import (
    enforce_limb_lengths,
    fill_gaps,
    limb_length_bounds,
    refine_trajectories,
)
from coach_core.skeleton import LIMBS, N_JOINTS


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
    assert filled[12, 4] and filled[20, 6]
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
