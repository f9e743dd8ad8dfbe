import dataclasses

import cv2
import numpy as np
import pytest

from coach_core.errors import InvalidInputError
from coach_core.flow import MAX_PIXELS, SIDE, FlowClip
from coach_core.labelling import propose_labels
from coach_core.reference import build_reference, load_reference, save_reference

from .conftest import Rendered


def _texture(height: int, width: int, seed: int = 0) -> np.ndarray:
    noise = np.random.default_rng(seed).uniform(0, 255, (height // 8, width // 8))
    return cv2.resize(noise, (width, height), interpolation=cv2.INTER_CUBIC).clip(0, 255)


def _panning(n: int, step: tuple[float, float], size: tuple[int, int] = (480, 360)) -> list:
    """Frames of a texture moving by ``step`` pixels per frame (exact sub-pixel shifts)."""
    width, height = size
    texture = _texture(height + 200, width + 200).astype(np.float32)
    frames = []
    for k in range(n):
        shift = np.float32([[1, 0, k * step[0] - 100], [0, 1, k * step[1] - 100]])
        moved = cv2.warpAffine(texture, shift, (width, height), flags=cv2.INTER_CUBIC)
        frames.append(cv2.cvtColor(moved.clip(0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
    return frames


def test_points_follow_a_known_motion_there_and_back():
    frames = _panning(12, (1.5, -0.75))
    clip = FlowClip.of(frames, len(frames), full_width=960)  # the frames are half of 960 wide
    assert clip.frames.shape == (12, 240, 320)
    assert clip.scale == pytest.approx(320 / 960)
    points = np.array([[300.0, 300.0], [600.0, 400.0], [480.0, 200.0]])
    forward, error = clip.carry(points, 2, 10)
    # 8 frames of 1.5 / -0.75 working pixels, twice that at full resolution.
    np.testing.assert_allclose(forward, points + 8 * 2 * np.array([1.5, -0.75]), atol=0.6)
    assert np.all(error < 0.2)
    backward, _ = clip.carry(forward, 10, 2)
    np.testing.assert_allclose(backward, points, atol=0.6)
    same, _ = clip.carry(points, 5, 5)
    np.testing.assert_allclose(same, points)


def test_a_point_that_cannot_be_followed_is_dropped_not_guessed():
    frames = _panning(6, (1.0, 0.0))
    # From frame 3 on, the left half shows another scene: a point there has no way back.
    for k in range(3, 6):
        other = _texture(360, 480, seed=k + 10).astype(np.uint8)
        frames[k][:, :240] = cv2.cvtColor(other, cv2.COLOR_GRAY2BGR)[:, :240]
    clip = FlowClip.of(frames, len(frames), full_width=480)
    points = np.array([[100.0, 180.0], [360.0, 180.0], [np.nan, np.nan]])
    carried, error = clip.carry(points, 0, 5)
    assert np.isnan(carried[0]).all()
    assert error[0] > 1.0
    np.testing.assert_allclose(carried[1], [365.0, 180.0], atol=0.5)
    assert np.isnan(carried[2]).all()
    assert np.isinf(error[2])
    # Outside the clip: nothing carried.
    assert np.isnan(clip.carry(points, 0, 9)[0]).all()


def test_carrying_to_many_frames_at_once_is_carrying_to_each_alone():
    frames = _panning(14, (1.2, 0.4))
    for k in range(9, 14):  # the left half changes late: some points are lost on the way
        other = _texture(360, 480, seed=k + 20).astype(np.uint8)
        frames[k][:, :240] = cv2.cvtColor(other, cv2.COLOR_GRAY2BGR)[:, :240]
    clip = FlowClip.of(frames, len(frames), full_width=480)
    points = np.array([[100.0, 180.0], [360.0, 100.0], [300.0, 250.0], [np.nan, np.nan]])
    ends = [0, 2, 5, 11, 13, 6, 20]
    together = clip.carry_many(points, 6, ends)
    assert set(together) == set(ends)
    for end in ends:
        alone = clip.carry_many(points, 6, [end])[end]
        np.testing.assert_array_equal(together[end][0], alone[0])
        np.testing.assert_array_equal(together[end][1], alone[1])
    assert np.isnan(together[13][0][0]).all()
    assert np.isfinite(together[13][0][1]).all()
    assert np.isnan(together[20][0]).all()  # outside the clip


def test_a_long_clip_gets_smaller_frames_within_the_pixel_bound():
    frame = np.zeros((360, 640, 3), np.uint8)
    n = 2 * MAX_PIXELS // (SIDE * SIDE * 9 // 16)  # twice what fits at the full flow side
    clip = FlowClip.of([frame] * 3, n, full_width=1280)
    height, width = clip.frames.shape[1:]
    assert width < SIDE
    assert n * width * height <= MAX_PIXELS
    assert clip.scale == pytest.approx(width / 1280)
    short = FlowClip.of([frame] * 3, 3, full_width=1280)
    assert short.frames.shape[2] == SIDE


def test_the_clip_is_kept_with_the_reference_and_read_back_lazily(
    reference_clip: Rendered, tmp_path
):
    reference, _ = build_reference(
        reference_clip.frames,
        fps=reference_clip.clip.fps,
        background=reference_clip.clip.background,
    )
    assert reference.flow is not None
    assert len(reference.flow) == len(reference_clip.frames)
    save_reference(reference, tmp_path)
    loaded = load_reference(tmp_path)
    assert loaded.flow is not None
    assert isinstance(loaded.flow.frames, np.memmap)
    np.testing.assert_array_equal(loaded.flow.frames, reference.flow.frames)
    assert loaded.flow.scale == pytest.approx(reference.flow.scale)
    # Folders written before the clip was kept still load, without it.
    (tmp_path / "flow.npy").unlink()
    assert load_reference(tmp_path).flow is None


def test_an_estimated_plate_is_kept_with_the_median_it_was_made_from(
    reference_clip: Rendered, tmp_path
):
    reference, _ = build_reference(reference_clip.frames, fps=reference_clip.clip.fps)
    assert reference.median is not None
    # The median keeps the still legs that the plate has filled in.
    assert np.abs(reference.median.astype(int) - reference.background).max(axis=2).max() > 40
    save_reference(reference, tmp_path)
    loaded = load_reference(tmp_path)
    np.testing.assert_array_equal(loaded.median, reference.median)
    np.testing.assert_array_equal(loaded.background, reference.background)
    # A damaged one is named; folders written before it was kept load without it.
    (tmp_path / "median.png").write_bytes(b"not a picture")
    with pytest.raises(InvalidInputError, match=r"median\.png is damaged"):
        load_reference(tmp_path)
    (tmp_path / "median.png").unlink()
    assert load_reference(tmp_path).median is None
    # A plate given whole has no median of its own.
    given, _ = build_reference(
        reference_clip.frames, fps=reference_clip.clip.fps,
        background=reference_clip.clip.background,
    )  # fmt: skip
    assert given.median is None


def test_flow_brings_proposals_closer_to_the_truth(reference_clip: Rendered):
    reference, _ = build_reference(
        reference_clip.frames,
        fps=reference_clip.clip.fps,
        background=reference_clip.clip.background,
    )
    truth = reference_clip.clip.joints
    keys = [int(k) for k in reference.keyframes.indices]
    labelled = {k: truth[k] for k in keys[::2]}
    with_flow = propose_labels(dataclasses.replace(reference, labels=labelled))
    without = propose_labels(dataclasses.replace(reference, labels=labelled, flow=None))
    assert set(with_flow) == set(without) == set(keys[1::2])

    def error(proposals: dict) -> float:
        return float(
            np.nanmedian(
                [np.linalg.norm(p.joints - truth[frame], axis=1) for frame, p in proposals.items()]
            )
        )

    assert any(p.carried.any() for p in with_flow.values())
    assert not any(p.carried.any() for p in without.values())
    assert error(with_flow) < error(without)
    for proposal in with_flow.values():
        assert np.all(proposal.confidence[proposal.carried] >= 0.5)


def test_saving_a_reference_over_its_own_folder_keeps_the_clip(reference_clip: Rendered, tmp_path):
    reference, _ = build_reference(
        reference_clip.frames,
        fps=reference_clip.clip.fps,
        background=reference_clip.clip.background,
    )
    save_reference(reference, tmp_path)
    loaded = load_reference(tmp_path)  # its frames are a memory map of the folder's file
    save_reference(loaded, tmp_path)
    again = load_reference(tmp_path)
    assert again.flow is not None
    np.testing.assert_array_equal(again.flow.frames, reference.flow.frames)
    # Into another folder, the frames are written out.
    save_reference(loaded, tmp_path / "copy")
    np.testing.assert_array_equal(load_reference(tmp_path / "copy").flow.frames, loaded.flow.frames)
