import json

import numpy as np
import pytest

from coach_core.documents import motion_from_document, read_motion
from coach_core.errors import CoachError


def _document(n: int = 5) -> dict:
    return {"fps": 30.0, "joints": np.zeros((n, 15, 2)).tolist()}


def test_a_joints_document_is_read_with_its_per_frame_arrays(tmp_path):
    document = _document()
    document.update(confidence=np.full((5, 15), 0.5).tolist(), keyframe=[0, 0, 3, 3, 3],
                    repeated_frames=[2, 9], events={"top": 2}, reference_frames=4,
                    lagged_motion={"8": [0.0, 0.1, 0.2, 0.2, 0.0]})  # fmt: skip
    path = tmp_path / "joints.json"
    path.write_text(json.dumps(document))
    motion = read_motion(path)
    assert motion.joints.shape == (5, 15, 2)
    assert motion.fps == 30.0
    assert motion.confidence is not None
    assert motion.confidence.shape == (5, 15)
    assert motion.keyframe is not None
    assert motion.keyframe.dtype == np.intp
    assert motion.repeated is not None
    assert motion.repeated.tolist() == [0, 0, 1, 0, 0]
    assert motion.events == {"top": 2.0}
    assert motion.reference_frames == 4
    assert motion.lagged_motion is not None
    assert list(motion.lagged_motion) == [8]
    assert motion.lagged_motion[8].tolist() == [0.0, 0.1, 0.2, 0.2, 0.0]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"fps": None}, "is not a joints document"),
        ({"fps": 0}, "fps positive"),
        ({"joints": np.zeros((5, 14, 2)).tolist()}, "frames x 15 x 2"),
        ({"confidence": np.ones((4, 15)).tolist()}, "confidence has 4 entries for 5 frames"),
        ({"times": [0.0, 0.1]}, "times has 2 entries for 5 frames"),
        ({"lagged_motion": [0.0, 0.1]}, "lagged_motion must map lags"),
        ({"lagged_motion": {"one": [0.0] * 5}}, "a lag 'one'; lags are whole frames"),
    ],
)
def test_a_document_that_is_not_one_is_named_with_what_is_wrong(change, message):
    document = {**_document(), **change}
    with pytest.raises(CoachError, match=message) as caught:
        motion_from_document(document, "swing.json")
    assert "swing.json" in caught.value.message
    assert caught.value.field == "joints"


def test_a_missing_or_broken_file_is_said(tmp_path):
    with pytest.raises(CoachError, match="no such file"):
        read_motion(tmp_path / "absent.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(CoachError, match="not valid JSON"):
        read_motion(broken)
