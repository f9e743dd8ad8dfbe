import numpy as np

from coach_core.overlay import draw_skeleton, side_by_side
from coach_core.synthetic import render_clip


def test_side_by_side_scales_both_draws_both_skeletons_and_captions_them():
    clip, frames = render_clip("golf", fps=30.0, seed=0)
    trial = next(iter(frames))
    reference = trial[::2, ::2].copy()  # half the size: scaled up to the trial's height
    joints = clip.joints[0]
    plain = side_by_side(trial, reference, captions=None)
    assert plain.shape == (trial.shape[0], 2 * trial.shape[1], 3)
    both = side_by_side(trial, reference, joints, joints / 2, captions=None)
    width = trial.shape[1]
    # The reference's skeleton lands on the reference panel where the trial's does on its own.
    drawn = np.abs(both.astype(int) - plain.astype(int)).sum(axis=2) > 0
    assert drawn[:, :width].any() and drawn[:, width:].any()
    left, right = np.argwhere(drawn[:, :width]), np.argwhere(drawn[:, width:])
    np.testing.assert_allclose(left.mean(axis=0), right.mean(axis=0), atol=3.0)
    expected = draw_skeleton(trial, joints)
    np.testing.assert_array_equal(both[:, :width], expected)
    # Captions are written in each panel's top-left corner, and nowhere else.
    captioned = side_by_side(trial, reference, captions=("trial", "reference"))
    changed = np.abs(captioned.astype(int) - plain.astype(int)).sum(axis=2) > 0
    rows = np.nonzero(changed)[0]
    assert rows.max() < trial.shape[0] // 8
    assert changed[:, :width].any() and changed[:, width : width + width // 2].any()
    assert not changed[:, width // 2 : width].any()
