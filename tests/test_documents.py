import json

import numpy as np
import pytest

from coach_core.documents import joints_document, motion_from_document, read_motion
from coach_core.errors import CoachError
from coach_core.tracking import TrackResult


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
        ({"lagged_motion": {"8": None}}, r"lagged_motion\['8'\] must be 5 numbers"),
        ({"lagged_motion": {"8": [0.0, "x", 0, 0, 0]}}, r"lagged_motion\['8'\] must be 5"),
        ({"lagged_motion": {"8": [0.0] * 4}}, r"lagged_motion\['8'\] must be 5 numbers"),
        ({"lagged_motion": {"8": [0.0] * 5, "08": [0.0] * 5}}, "gives lag 8 twice"),
        ({"confidence": [["x"] * 15] * 5}, "confidence must give 15 numbers per frame"),
        ({"confidence": [0.5] * 5}, "confidence must give 15 numbers per frame"),
        ({"times": [[0.0], [0.1, 0.2], [0], [0], [0]]}, "times must give a number per frame"),
        ({"keyframe": ["a"] * 5}, "keyframe must give a number per frame"),
        ({"keyframe": [0, 0.5, 1, 1, 1]}, "keyframe must give a frame number per frame"),
        ({"fps": float("inf")}, "fps positive and finite"),
        ({"events": {"top": 10**400}}, r"frame numbers \(got 'top': 1000"),
        ({"motion": ["a"] * 5}, "motion must be a list of numbers"),
        ({"motion": [[0.1, 0.2]] * 5}, "motion must be a list of numbers"),
        ({"club_motion": {"a": 1}}, "club_motion must be a list of numbers"),
        ({"events": [1, 2]}, "events must map event names to frame numbers"),
        ({"events": {"top": "x"}}, r"frame numbers \(got 'top': 'x'\)"),
        ({"events": {"top": None}}, r"frame numbers \(got 'top': None\)"),
        ({"repeated_frames": 5}, "repeated_frames must be a list of frame indices"),
        ({"repeated_frames": ["x"]}, "repeated_frames must be a list of frame indices"),
        ({"reference_frames": "x"}, "reference_frames must be a whole number of frames, 2 or"),
        ({"reference_frames": 1}, "reference_frames must be a whole number of frames, 2 or"),
    ],
)
def test_a_document_that_is_not_one_is_named_with_what_is_wrong(change, message):
    document = {**_document(), **change}
    with pytest.raises(CoachError, match=message) as caught:
        motion_from_document(document, "swing.json")
    assert "swing.json" in caught.value.message
    assert caught.value.field == "joints"


@pytest.mark.parametrize("document", [[1, 2, 3], "joints", None, 5])
def test_a_document_that_is_no_json_object_is_refused_as_such(document):
    with pytest.raises(CoachError, match="must be a JSON object with joints and fps"):
        motion_from_document(document, "swing.json")


def test_what_tracking_writes_is_read_back_with_its_lagged_motion():
    n = 4
    result = TrackResult(
        joints=np.zeros((n, 15, 2)), confidence=np.ones((n, 15)),
        undecidable=np.zeros((n, 15), bool), keyframe=np.zeros(n, np.intp),
        keyframe_distance=np.zeros(n), quality=np.ones(n), fps=30.0, size=(64, 48),
        motion=np.array([0.0, 0.01, 0.02, 0.0]),
        lagged_motion={2: np.array([0.0, 0.01, 0.03, 0.02]), 4: np.array([0.0, 0.01, 0.03, 0.03])},
    )  # fmt: skip
    motion = motion_from_document(json.loads(json.dumps(joints_document(result))), "swing.json")
    assert motion.lagged_motion is not None
    assert sorted(motion.lagged_motion) == [2, 4]
    assert motion.lagged_motion[2].tolist() == [0.0, 0.01, 0.03, 0.02]
    assert motion.lagged_motion[4].tolist() == [0.0, 0.01, 0.03, 0.03]


def test_a_missing_or_broken_file_is_said(tmp_path):
    with pytest.raises(CoachError, match="no such file"):
        read_motion(tmp_path / "absent.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(CoachError, match="not valid JSON"):
        read_motion(broken)
