import dataclasses
import inspect
import itertools

import numpy as np
import pytest

from coach_core import keyframes
from coach_core.errors import InvalidInputError
from coach_core.keyframes import (
    KeyFrameOptions,
    association_strength,
    cover_keyframes,
    propose_keyframes,
)
from coach_core.reference import build_reference
from coach_core.shape_matching import MatchWeights

from .conftest import Rendered


def test_association_strength_follows_section_4_2():
    in_w = np.array([1, 1, 0, 0, 0, 0, 0, 0, 0, 1], dtype=bool)
    # Frames 2-4 are within 3 frames of frame 1; 6-8 within 3 of frame 9; frame 5 of neither.
    np.testing.assert_array_equal(association_strength(in_w), [0, 0, 1, 1, 1, 2, 1, 1, 1, 0])
    np.testing.assert_array_equal(association_strength(np.zeros(3, bool)), [2, 2, 2])


@pytest.fixture(scope="module")
def proposal(reference_clip: Rendered):
    reference, descriptors = build_reference(
        reference_clip.frames,
        fps=reference_clip.clip.fps,
        background=reference_clip.clip.background,
    )
    return reference.keyframes, descriptors


def test_keyframes_summarise_the_clip(proposal):
    keys, descriptors = proposal
    n = len(descriptors)
    assert 4 <= keys.indices.size <= 40
    assert keys.indices[0] == 0
    assert np.all(np.diff(keys.indices) > 0)
    # Every key frame represents itself; every frame in W_K is associated with a key frame
    # closer than gamma (eq. 4.1).
    np.testing.assert_array_equal(keys.association[keys.indices], keys.indices)
    in_w = keys.association >= 0
    assert np.all(np.isin(keys.association[in_w], keys.indices))
    assert np.all(keys.distance[in_w] < keys.gamma + 1e-12)
    assert keys.association.shape == keys.strength.shape == (n,)
    np.testing.assert_array_equal(keys.strength, association_strength(in_w))


def test_the_fast_downswing_needs_more_keyframes_than_the_still_address(proposal, reference_clip):
    keys, _ = proposal
    fps = reference_clip.clip.fps
    events = reference_clip.clip.events
    address = keys.indices[keys.indices < events["address"] * fps].size
    swing = keys.indices[
        (keys.indices >= events["top"] * fps) & (keys.indices <= events["finish"] * fps)
    ].size
    assert address <= 2
    assert swing >= 4


def test_a_larger_gamma_gives_fewer_keyframes(proposal):
    _, descriptors = proposal
    counts = [propose_keyframes(descriptors, gamma=g).indices.size for g in (0.3, 1.0, 3.0, 30.0)]
    assert counts == sorted(counts, reverse=True)
    assert counts[0] > counts[-1]


def test_max_keyframes_leaves_unrepresented_frames_out_of_w(proposal):
    _, descriptors = proposal
    keys = propose_keyframes(descriptors, gamma=0.3, max_keyframes=3)
    assert keys.indices.size == 3
    assert (keys.association == -1).any()
    assert set(np.unique(keys.strength)) <= {0, 1, 2}
    assert (keys.strength[keys.association == -1] > 0).all()


def test_bad_parameters_are_named(proposal):
    _, descriptors = proposal
    with pytest.raises(InvalidInputError, match="descriptors is empty"):
        propose_keyframes([])
    with pytest.raises(InvalidInputError, match="gamma"):
        propose_keyframes(descriptors, gamma=-1.0)
    with pytest.raises(InvalidInputError, match="max_keyframes"):
        propose_keyframes(descriptors, max_keyframes=0)
    with pytest.raises(InvalidInputError, match="budget"):
        propose_keyframes(descriptors, budget=0)


def test_a_budget_covers_every_phase_of_the_swing(proposal, reference_clip):
    _, descriptors = proposal
    keys = propose_keyframes(descriptors, budget=8)
    assert keys.indices.size == 8
    assert keys.indices[0] == 0
    # Every frame is represented, and every phase of the swing has a key frame of its own.
    assert (keys.association >= 0).all()
    events = {k: v * reference_clip.clip.fps for k, v in reference_clip.clip.events.items()}
    for start, end in (("address", "top"), ("top", "impact"), ("impact", "finish")):
        inside = (keys.indices > events[start]) & (keys.indices <= events[end])
        assert inside.any(), (start, end)


def test_cover_keyframes_picks_the_extremes_of_a_line():
    # Poses along a line: the farthest from the first is the other end, then the middle.
    points = np.column_stack([np.linspace(0.0, 1.0, 11), np.zeros(11)])
    assert cover_keyframes(points, 3, time_weight=0.0) == [0, 5, 10]
    assert cover_keyframes(points, 1) == [0]
    assert cover_keyframes(points, 50, time_weight=0.0) == list(range(11))


def _radius(points: np.ndarray, chosen: list[int]) -> float:
    distance = np.linalg.norm(points[:, None] - points[chosen][None], axis=2)
    return float(distance.min(axis=1).max())


def test_cover_keyframes_is_within_twice_the_best_covering_radius():
    rng = np.random.default_rng(3)
    for _ in range(5):
        points = rng.normal(size=(9, 3))
        chosen = cover_keyframes(points, 3, time_weight=0.0)
        best = min(_radius(points, list(c)) for c in itertools.combinations(range(9), 3))
        assert _radius(points, chosen) <= 2.0 * best + 1e-12


def test_an_automatic_gamma_widens_rather_than_stop_short_of_the_clips_end(proposal):
    _, descriptors = proposal
    free = propose_keyframes(descriptors)
    capped = propose_keyframes(descriptors, max_keyframes=5)
    assert free.indices.size > 5
    assert capped.indices.size <= 5
    assert capped.gamma > free.gamma
    # Every frame is still represented, the end of the swing included.
    assert (capped.association >= 0).all()
    assert capped.indices.max() > 0.6 * len(descriptors)


def test_keyframe_options_are_the_proposals_own_parameters():
    """``KeyFrameOptions`` mirrors ``propose_keyframes``'s keyword parameters, defaults
    included, so that passing it down changes nothing but what it sets."""
    parameters = inspect.signature(propose_keyframes).parameters
    tuned = {name: p.default for name, p in parameters.items() if p.kind is p.KEYWORD_ONLY}
    assert {f.name: f.default for f in dataclasses.fields(KeyFrameOptions)} == tuned


def test_keyframe_options_forward_every_field_as_given(monkeypatch: pytest.MonkeyPatch):
    seen: dict[str, object] = {}
    monkeypatch.setattr(keyframes, "propose_keyframes", lambda _descriptors, **kw: seen.update(kw))
    options = KeyFrameOptions(
        budget=7, gamma=0.8, gamma_factor=3.0, max_keyframes=9, time_weight=0.1, shortlist=2,
        threshold=0.3, weights=MatchWeights(position=1.0), min_quality=0.4, alpha_offset=0.5,
    )  # fmt: skip
    options.propose([])
    assert seen == {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}


def test_the_scan_takes_the_thesis_rule_s_key_frames(proposal):
    # A slow reference of eq. 4.1: a frame is a key frame when its nearest shortlisted key
    # frame, every distance computed, is farther than gamma.
    _, descriptors = proposal
    usable = list(range(len(descriptors)))
    for gamma in (0.3, 1.0, 3.0):
        slow = keyframes._Distances(descriptors, 0.45, MatchWeights(), 0.0)
        chosen = [usable[0]]
        for i in usable[1:]:
            if slow.nearest(i, chosen, 4)[1] > gamma:
                chosen.append(i)
        assert keyframes.scan_keyframes(descriptors, usable, gamma, 1000) == (chosen, True)


def test_frames_of_another_scene_are_not_proposed(reference_clip: Rendered):
    # A clip that ends on a phone's screen (a screen recording stopped) and has a cut to
    # another picture in the middle: the athlete is in none of those frames, so a coach
    # would only mark every joint hidden there.
    frames = [frame.copy() for frame in reference_clip.frames]
    n = len(frames)
    rng = np.random.default_rng(3)
    screen = rng.integers(0, 255, size=(8, 8, 3), dtype=np.uint8)
    screen = np.kron(
        screen, np.ones((frames[0].shape[0] // 8 + 1, frames[0].shape[1] // 8 + 1, 1), np.uint8)
    )
    other = {n // 2, *range(n - 6, n)}
    for i in other:
        frames[i] = np.ascontiguousarray(screen[: frames[0].shape[0], : frames[0].shape[1]])
    reference, descriptors = build_reference(
        frames, fps=reference_clip.clip.fps, background=reference_clip.clip.background
    )
    for i, descriptor in enumerate(descriptors):
        assert descriptor.silhouette.scene == (0.0 if i in other else 1.0), i
    # Their silhouettes look well cut (the rule, not their quality, keeps them out) ...
    assert min(descriptors[i].silhouette.quality for i in other) >= KeyFrameOptions().min_quality
    # ... and unlike any pose of the swing, they would be key frames.
    keys = set(reference.keyframes.indices.tolist())
    assert not keys & other
    assert all(reference.keyframes.association[i] != i for i in other)


def test_a_clip_with_no_frame_of_its_background_s_scene_still_gets_key_frames(
    reference_clip: Rendered,
):
    # A plate of another place altogether (a wrong upload): every frame differs from it over
    # most of the picture. The rule then has nothing to tell apart, and quality decides alone.
    plate = np.ascontiguousarray(255 - reference_clip.clip.background)
    reference, descriptors = build_reference(
        reference_clip.frames, fps=reference_clip.clip.fps, background=plate
    )
    assert max(d.silhouette.scene for d in descriptors) == 0.0
    quality = KeyFrameOptions().min_quality
    assert set(reference.keyframes.indices.tolist()) <= {
        i for i, d in enumerate(descriptors) if d.silhouette.quality >= quality
    }
    assert reference.keyframes.indices.size >= 1
