from pathlib import Path
from typing import Any

import numpy as np
import pytest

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
    assert drawn[:, :width].any()
    assert drawn[:, width:].any()
    left, right = np.argwhere(drawn[:, :width]), np.argwhere(drawn[:, width:])
    np.testing.assert_allclose(left.mean(axis=0), right.mean(axis=0), atol=3.0)
    expected = draw_skeleton(trial, joints)
    np.testing.assert_array_equal(both[:, :width], expected)
    # Captions are written in each panel's top-left corner, and nowhere else.
    captioned = side_by_side(trial, reference, captions=("trial", "reference"))
    changed = np.abs(captioned.astype(int) - plain.astype(int)).sum(axis=2) > 0
    rows = np.nonzero(changed)[0]
    assert rows.max() < trial.shape[0] // 8
    assert changed[:, :width].any()
    assert changed[:, width : width + width // 2].any()
    assert not changed[:, width // 2 : width].any()


def _tracked_as_rendered(folder: Path) -> tuple[Any, Any, Any]:
    """A trial and a reference clip written to ``folder`` (trial.mp4, reference.mp4), and the
    trial's tracking result made of its true joints."""
    from coach_core.synthetic import write_clip
    from coach_core.tracking import TrackResult

    trial = write_clip(folder / "trial.mp4", motion="golf", seed=3)
    reference = write_clip(folder / "reference.mp4", motion="golf", seed=4)
    n = trial.joints.shape[0]
    result = TrackResult(
        joints=trial.joints, confidence=np.ones((n, 15)), undecidable=np.zeros((n, 15), bool),
        keyframe=np.zeros(n, np.intp), keyframe_distance=np.zeros(n), quality=np.ones(n),
        fps=trial.fps, size=trial.size,
    )  # fmt: skip
    return trial, reference, result


def test_stills_show_the_trial_above_the_reference_at_each_event(tmp_path):
    import cv2

    from coach_core.events import detect_golf_events
    from coach_core.pipeline import write_stills

    trial, reference, result = _tracked_as_rendered(tmp_path)
    events = detect_golf_events(trial.joints, trial.fps).frames
    marks = detect_golf_events(reference.joints, reference.fps).frames
    out = tmp_path / "stills.png"
    assert write_stills(
        tmp_path / "trial.mp4", result, events, out, reference_video=tmp_path / "reference.mp4",
        reference_joints=reference.joints, reference_events=marks, height=200,
    )  # fmt: skip
    picture = cv2.imread(str(out))
    width = round(trial.size[0] * 200 / trial.size[1])
    assert picture.shape == (400, 3 * width, 3)  # two rows of three
    # Each still is the event's frame: the trial's top differs from its address.
    address, top = picture[:200, :width], picture[:200, width : 2 * width]
    assert np.abs(address.astype(int) - top.astype(int)).mean() > 2
    # Without the reference's events, the trial alone; with no events, nothing.
    assert write_stills(tmp_path / "trial.mp4", result, events, out, height=200)
    assert cv2.imread(str(out)).shape[0] == 200
    assert not write_stills(tmp_path / "trial.mp4", result, {"top": 10.0}, out)
    # The stills are the frames the results show for the events: half-way between two frames,
    # the earlier (on odd frames, where rounding half to even would take the later).
    odd = {name: float(int(frame) | 1) for name, frame in events.items()}
    halfway = {name: frame + 0.5 for name, frame in odd.items()}
    assert write_stills(tmp_path / "trial.mp4", result, odd, out, height=200)
    on_frames = cv2.imread(str(out))
    assert write_stills(tmp_path / "trial.mp4", result, halfway, out, height=200)
    assert np.array_equal(cv2.imread(str(out)), on_frames)
    # An event without a time has no still: no picture, and no error.
    assert not write_stills(tmp_path / "trial.mp4", result, {**events, "top": np.nan}, out)


@pytest.mark.parametrize("shrink", [2, 1.5])  # a whole factor and another
def test_videos_are_drawn_at_most_their_size_with_the_skeleton_where_the_joints_are(
    tmp_path, shrink, monkeypatch
):
    from coach_core.assess import Motion, assess
    from coach_core.pipeline import write_overlay, write_side_by_side, write_videos
    from coach_core.video import VideoWriter, iter_frames, probe_video

    trial, reference, result = _tracked_as_rendered(tmp_path)
    n = trial.joints.shape[0]
    drawn: dict[Path, list[np.ndarray]] = {}
    add = VideoWriter.add

    def kept(writer: VideoWriter, frame: np.ndarray) -> None:
        drawn.setdefault(writer.path, []).append(frame.copy())
        add(writer, frame)

    monkeypatch.setattr(VideoWriter, "add", kept)
    assessment = assess(
        Motion(trial.joints, trial.fps), {"reference": Motion(reference.joints, reference.fps)}
    )
    width, height = trial.size
    side = round(max(width, height) / shrink)
    written = write_videos(
        tmp_path / "trial.mp4", result, tmp_path, reference_video=tmp_path / "reference.mp4",
        assessment=assessment, reference_joints=reference.joints, max_side=side,
    )  # fmt: skip
    assert written == ["overlay", "side_by_side"]
    small = (round(width * side / max(width, height)), round(height * side / max(width, height)))
    overlay = probe_video(tmp_path / "overlay.mp4")
    assert (overlay.width, overlay.height) == (small[0] + small[0] % 2, small[1] + small[1] % 2)
    assert overlay.n_frames == n
    assert probe_video(tmp_path / "side_by_side.mp4").height == small[1] + small[1] % 2
    # Both from one decoding of the trial: the frames each writer draws on its own, to the bit
    # (as given to the encoder, whose threads need not give the same bits twice).
    alone = tmp_path / "alone"
    alone.mkdir()
    assert write_overlay(tmp_path / "trial.mp4", result, alone / "overlay.mp4", max_side=side) == n
    assert write_side_by_side(
        tmp_path / "trial.mp4", result, tmp_path / "reference.mp4",
        assessment.alignment.reference_time, alone / "side_by_side.mp4", reference.joints,
        max_side=side,
    ) == n  # fmt: skip
    for name in ("overlay.mp4", "side_by_side.mp4"):
        both, one = drawn[tmp_path / name], drawn[alone / name]
        assert len(both) == len(one) == n
        assert all(np.array_equal(a, b) for a, b in zip(both, one, strict=True)), name
    # The joints are drawn where they are in the smaller frame: green dots (confidence 1).
    scale = np.array([small[0] / width, small[1] / height])
    for k, frame in enumerate(iter_frames(tmp_path / "overlay.mp4")):
        if k % 10:
            continue
        for x, y in np.round(trial.joints[k] * scale).astype(int):
            # Within a pixel: a dot drawn after it (the other wrist) can ring its centre.
            near = frame[y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3).astype(int)
            green = (near[:, 1] > 150) & (near[:, 2] < 110)
            assert green.any(), (k, x, y, near.tolist())


def test_the_reference_is_read_along_with_the_trial_where_its_times_go_forward(tmp_path):
    from coach_core.pipeline import _pairing
    from coach_core.synthetic import write_clip
    from coach_core.video import iter_frames

    reference = write_clip(tmp_path / "reference.mp4", motion="golf", seed=4)
    frames = list(iter_frames(tmp_path / "reference.mp4"))
    last = len(frames) - 1
    trial = np.zeros_like(frames[0])
    joints = reference.joints[0]
    # On past the clip's end: its last frame.
    forward = np.linspace(0.0, last + 5.0, 40)
    # Decoded first, then held; past the end, the last of those frames.
    back_and_forth = np.array([5.2, 3.0, 8.7, 2.4, last + 3.0])
    for times, past_end in ((forward, last), (back_and_forth, 9)):
        pair = _pairing(tmp_path / "reference.mp4", times, reference.joints)
        assert pair is not None
        for i, t in enumerate(times):
            at = round(t) if round(t) <= last else past_end
            expected = side_by_side(trial, frames[at], joints, reference.joints[at])
            assert np.array_equal(pair(i, trial, joints), expected), (t, at)
