import dataclasses

import numpy as np
import pytest

from coach_core.errors import LabelError
from coach_core.labelling import labelling_order, propose_labels
from coach_core.reference import build_reference

from .conftest import Rendered


@pytest.fixture(scope="module")
def reference(reference_clip: Rendered):
    built, _ = build_reference(
        reference_clip.frames,
        fps=reference_clip.clip.fps,
        background=reference_clip.clip.background,
    )
    return built


def test_a_key_frame_is_proposed_from_its_labelled_neighbours(reference, reference_clip):
    truth = reference_clip.clip.joints
    keys = [int(k) for k in reference.keyframes.indices]
    labelled = dataclasses.replace(reference, labels={k: truth[k] for k in keys[:-1]})
    proposals = propose_labels(labelled)
    assert set(proposals) == {keys[-1]}
    proposal = proposals[keys[-1]]
    assert proposal.origin == "this"
    assert proposal.source in keys[:-1]
    torso = np.linalg.norm(truth[keys[-1], 1] - truth[keys[-1], 8])
    error = np.linalg.norm(proposal.joints - truth[keys[-1]], axis=1)
    assert np.median(error) < 0.2 * torso
    assert np.all((proposal.confidence >= 0) & (proposal.confidence <= 1))


def test_the_same_camera_earlier_gives_back_its_labels(reference, reference_clip):
    # The same clip labelled earlier: every key frame is its own best match there.
    truth = reference_clip.clip.joints
    keys = [int(k) for k in reference.keyframes.indices]
    earlier = dataclasses.replace(reference, labels={k: truth[k] for k in keys})
    proposals = propose_labels(dataclasses.replace(reference, labels={}), earlier={"old": earlier})
    assert set(proposals) == set(keys)
    for frame, proposal in proposals.items():
        assert proposal.origin == "old"
        assert proposal.source == frame
        np.testing.assert_allclose(proposal.joints, truth[frame], atol=1.0)


def test_nothing_labelled_or_another_camera_is_said(reference):
    with pytest.raises(LabelError, match="label at least one key frame"):
        propose_labels(dataclasses.replace(reference, labels={}))
    other = dataclasses.replace(reference, size=(100, 100))
    with pytest.raises(LabelError, match="not the same camera"):
        propose_labels(reference, earlier={"other": other})


def test_the_nearest_in_time_to_a_labelled_frame_comes_first(reference, reference_clip):
    truth = reference_clip.clip.joints
    keys = [int(k) for k in reference.keyframes.indices]
    proposals = propose_labels(dataclasses.replace(reference, labels={keys[0]: truth[keys[0]]}))
    assert labelling_order(proposals, [keys[0]]) == keys[1:]
