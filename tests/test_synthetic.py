"""The synthetic renderer's ground truth moves like a body: no joint jumps between frames."""

import numpy as np
import pytest

from coach_core.synthetic import SwingParams, render_clip


@pytest.mark.parametrize("top_angle", [140.0, 165.0])
def test_no_joint_of_the_swing_jumps_between_frames(top_angle):
    # At 1200 fps every joint of a smooth motion moves a little each frame; a joint that
    # flips from one side of a limb to the other would still jump by a tenth of the body. (The
    # fastest joint, an elbow straightening through impact, covers about a hundredth of it.)
    clip, _ = render_clip("golf", swing=SwingParams(top_angle=top_angle), fps=1200.0)
    step = np.linalg.norm(np.diff(clip.joints, axis=0), axis=2)
    body = float(np.ptp(clip.joints[0, :, 1]))
    assert step.max() < 0.03 * body
