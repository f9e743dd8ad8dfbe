import dataclasses
import inspect
import json
import tempfile
from pathlib import Path
from typing import Any
from unittest import mock

import cv2
import numpy as np
import pytest

from coach_core import tracking
from coach_core.errors import InvalidInputError, LabelError, VideoError
from coach_core.producer import FrameSource, warm_up
from coach_core.reference import (
    Reference,
    labels_document,
    load_reference,
    parse_labels,
    save_reference,
    track_frames,
    track_video,
)
from coach_core.shape_matching import MatchWeights
from coach_core.skeleton import JOINT_NAMES, N_JOINTS
from coach_core.tracking import KeyFrameTracker, TrackerOptions
from coach_core.video import iter_frames, write_video

from .conftest import Rendered, another_shot, pck, render


@pytest.fixture(scope="module")
def tracked(labelled_reference: Reference, trial_clip: Rendered):
    return track_frames(
        labelled_reference,
        trial_clip.frames,
        fps=trial_clip.clip.fps,
        size=trial_clip.clip.size,
        background=trial_clip.clip.background,
    )


def test_tracking_meets_the_accuracy_floor(tracked, trial_clip: Rendered):
    truth = trial_clip.clip.joints
    assert tracked.joints.shape == truth.shape
    assert pck(tracked.joints, truth, 0.2) >= 0.95
    wrists = [JOINT_NAMES.index("right_wrist"), JOINT_NAMES.index("left_wrist")]
    assert pck(tracked.joints, truth, 0.2, joints=wrists) >= 0.9
    assert pck(tracked.joints, truth, 0.1) >= 0.85


def test_a_replay_from_another_camera_leaves_the_swing_tracked(
    labelled_reference: Reference, tmp_path: Path
):
    from coach_core.assess import Motion, assess

    swing = render(motion="golf", noise=2.0, seed=2)
    replay, replay_joints = another_shot(swing)
    # The swing, then a cut to its replay at half speed from another camera, zoomed in: the
    # replay holds 2/3 of the clip, and of the samples its background is estimated from.
    path = tmp_path / "with_replay.mp4"
    frames = swing.frames + [frame for frame in replay for _ in range(2)]
    write_video(path, iter(frames), swing.clip.fps)
    tracked = track_video(path, labelled_reference)
    alone = tmp_path / "alone.mp4"
    write_video(alone, iter(swing.frames), swing.clip.fps)
    n = len(swing.frames)
    # Each shot's frames are cut against that shot's own scene, estimated as for a clip of that
    # shot alone: the swing is tracked as well as without the replay. (One plate for both
    # was the replay's scene, and the swing was tracked at 85%, its top 27 frames late.)
    without = pck(track_video(alone, labelled_reference).joints, swing.clip.joints, 0.2)
    assert without >= 0.9
    assert pck(tracked.joints[:n], swing.clip.joints, 0.2) >= without - 0.01
    # The replay is tracked too, where it shows the athlete (the zoom cuts the hands off
    # at the top of the swing).
    assert pck(tracked.joints[n:], np.repeat(replay_joints, 2, axis=0), 0.2) >= 0.65
    motion = Motion(
        tracked.joints, swing.clip.fps, motion=tracked.motion, club_motion=tracked.club_motion,
        repeated=tracked.repeated, lagged_motion=tracked.lagged_motion,
    )  # fmt: skip
    result = assess(motion)
    assert [s["analysed"] for s in result.document()["swings"]] == [True, False]
    for name in ("top", "impact"):
        assert result.events.frames[name] == pytest.approx(
            swing.clip.events[name] * swing.clip.fps, abs=1.5
        )


def test_a_cut_to_a_panel_over_the_swing_is_not_tracked(
    labelled_reference: Reference, tmp_path: Path
):
    from coach_core.assess import Motion, assess

    swing = render(motion="golf", noise=2.0, seed=2)
    # The swing, then the swing again under a panel that lets a fifth of it through (a phone's
    # control centre pulled over a screen recording): a shot of its own, with a background of
    # its own, against which a faint athlete is cut in about a quarter of the frames. Too
    # few for a shot that shows the athlete: none of it is tracked.
    panel = np.full_like(swing.frames[0], 90)
    for x in range(0, panel.shape[1], 60):
        cv2.rectangle(panel, (x + 8, 100), (x + 50, 140), (200, 200, 200), -1)
    under = [cv2.addWeighted(frame, 0.2, panel, 0.8, 0) for frame in swing.frames]
    path = tmp_path / "with_panel.mp4"
    write_video(path, iter(swing.frames + under), swing.clip.fps)
    tracked = track_video(path, labelled_reference)
    n = len(swing.frames)
    assert np.all(tracked.confidence[n:] == 0)
    assert np.all(tracked.undecidable[n:])
    assert pck(tracked.joints[:n], swing.clip.joints, 0.2) >= 0.9
    motion = Motion(tracked.joints, swing.clip.fps, confidence=tracked.confidence)
    result = assess(motion)
    assert len(result.document()["swings"]) == 1
    assert any(f"frames {n} to {2 * n - 1} could not be tracked" in w for w in result.warnings)
    # The hands' curve is left blank where nothing was tracked, and drawn where it was.
    curve = result.document()["pace"]["hand_height"]
    assert all(v is None for v in curve[n:])
    measured = tracked.confidence.max(axis=1) > 0
    assert [v is not None for v in curve] == measured.tolist()


def test_tracking_outputs_are_consistent(tracked, labelled_reference: Reference, trial_clip):
    n = len(trial_clip.frames)
    assert tracked.confidence.shape == (n, N_JOINTS)
    assert np.all((tracked.confidence >= 0) & (tracked.confidence <= 1))
    assert np.all(np.isfinite(tracked.joints))
    assert np.all(tracked.confidence[tracked.undecidable] == 0)
    assert set(tracked.keyframe.tolist()) <= set(labelled_reference.labels)
    assert np.all(tracked.keyframe_distance[tracked.keyframe >= 0] >= 0)


def test_a_trial_at_another_tempo_is_tracked_nearly_as_well(
    labelled_reference: Reference, slow_trial_clip: Rendered, tracked, trial_clip
):
    slow = track_frames(
        labelled_reference,
        slow_trial_clip.frames,
        fps=slow_trial_clip.clip.fps,
        size=slow_trial_clip.clip.size,
        background=slow_trial_clip.clip.background,
    )
    same_tempo = pck(tracked.joints, trial_clip.clip.joints, 0.2)
    other_tempo = pck(slow.joints, slow_trial_clip.clip.joints, 0.2)
    assert other_tempo >= same_tempo - 0.03


def test_the_keyframe_assignment_follows_the_swing(tracked, trial_clip: Rendered):
    # The trial and the reference share their tempo: the assigned key frame is never far from
    # the trial frame in time, except where poses repeat (address and the return to it).
    frames = np.arange(len(trial_clip.frames))
    events = trial_clip.clip.events
    fps = trial_clip.clip.fps
    swing = (frames > events["address"] * fps + 3) & (frames < events["finish"] * fps)
    lag = np.abs(tracked.keyframe[swing] - frames[swing])
    assert np.median(lag) <= 2


def test_no_labels_is_an_error(labelled_reference: Reference, trial_clip: Rendered):
    unlabelled = Reference(**{**labelled_reference.__dict__, "labels": {}})
    with pytest.raises(LabelError, match="no key frame is labelled"):
        track_frames(
            unlabelled,
            trial_clip.frames[:3],
            fps=30.0,
            size=(360, 480),
            background=trial_clip.clip.background,
        )
    with pytest.raises(InvalidInputError, match="background"):
        track_frames(labelled_reference, trial_clip.frames[:3], fps=30.0, size=(360, 480))


def test_reference_round_trips_through_its_folder(labelled_reference: Reference, tmp_path: Path):
    save_reference(labelled_reference, tmp_path / "ref")
    loaded = load_reference(tmp_path / "ref")
    np.testing.assert_array_equal(loaded.keyframes.indices, labelled_reference.keyframes.indices)
    np.testing.assert_array_equal(
        loaded.keyframes.association, labelled_reference.keyframes.association
    )
    assert loaded.keyframes.gamma == pytest.approx(labelled_reference.keyframes.gamma)
    for frame, joints in labelled_reference.labels.items():
        np.testing.assert_allclose(loaded.labels[frame], joints, atol=0.01)
        a = loaded.descriptors[frame]
        b = labelled_reference.descriptors[frame]
        np.testing.assert_allclose(a.context, b.context)
        np.testing.assert_allclose(a.silhouette.points, b.silhouette.points)
        for fitted, original in zip(a.silhouette.fit_points, b.silhouette.fit_points, strict=True):
            assert fitted.shape[0] > a.silhouette.points.shape[0]  # the dense sample
            np.testing.assert_allclose(fitted, original)


def test_label_document_errors_name_the_field():
    keys = [0, 10]
    size = (360, 480)
    good = {"keyframes": {"10": {"head": [100, 50], "neck": None}}}
    parsed = parse_labels(good, size=size, keyframes=keys)
    assert parsed[10][0].tolist() == [100.0, 50.0]
    assert np.isnan(parsed[10][1]).all()
    cases = [
        ({"frames": {}}, "keyframes", '"keyframes" object'),
        ({"keyframes": {"5": {}}}, "keyframes.5", "not a key frame"),
        ({"keyframes": {"ten": {}}}, "keyframes.ten", "not a frame number"),
        ({"keyframes": {"10": {"nose": [1, 1]}}}, "keyframes.10.nose", "unknown joint 'nose'"),
        ({"keyframes": {"10": {"head": [400, 10]}}}, "keyframes.10.head", "outside the 360x480"),
        ({"keyframes": {"10": {"head": [1, 2, 3]}}}, "keyframes.10.head", r"\[x, y\] or null"),
        ({"keyframes": {"10": {"head": ["a", 2]}}}, "keyframes.10.head", r"\[x, y\] or null"),
    ]
    for document, field, message in cases:
        with pytest.raises(LabelError, match=message) as caught:
            parse_labels(document, size=size, keyframes=keys)
        assert caught.value.field == field


def test_labels_document_round_trip():
    labels = {3: np.arange(30, dtype=float).reshape(15, 2)}
    labels[3][4] = np.nan
    document = json.loads(json.dumps(labels_document(labels)))
    back = parse_labels(document, size=(100, 100), keyframes=[3])
    np.testing.assert_array_equal(back[3], labels[3])


def test_a_match_far_worse_than_the_trials_typical_one_loses_trust():
    from coach_core.tracking import _relative_match

    trust = _relative_match(np.array([0.3, 0.25, 0.3, 0.35, 1.2, np.inf]), 2.0)[:, 0]
    assert trust[:4] == pytest.approx(np.exp(-0.5 * (np.array([0.3, 0.25, 0.3, 0.35]) / 0.6) ** 2))
    assert trust[4] == pytest.approx(np.exp(-2.0))
    assert trust[5] == 0.0
    assert _relative_match(np.array([np.inf, np.inf]), 2.0)[:, 0] == pytest.approx([1.0, 1.0])


def test_a_run_of_fast_frames_lowers_the_bar_its_fits_are_judged_by():
    from coach_core.tracking import _supported

    # The trial's median support is 1. Frames 10-14 are a run at 0.8 of it, frame 25 a lone
    # frame at 0.8; the bar is 0.7, which trusts 0.8 by ((0.8 - 0.7) / 0.3) ** 2 = 1/9.
    support = np.ones(30)
    support[10:15] = 0.8
    support[25] = 0.8
    plain = _supported(support, 0.7)[:, 0]
    assert plain[[10, 12, 14, 25]] == pytest.approx([1 / 9] * 4)
    # The picture changes fastest (its 95th percentile) on frames 0-14 and 25.
    fast = np.zeros(30)
    fast[:15] = 1.0
    fast[25] = 1.0
    trust = _supported(support, 0.7, fast, window=5)[:, 0]
    # In the run, the five frames around have a median of 0.8: the bar follows it from 0.9 of
    # the trial's, 0.8 / 0.9 of the way, and 0.8 is judged as 0.9: ((0.9 - 0.7) / 0.3) ** 2.
    assert trust[10:15] == pytest.approx([4 / 9] * 5)
    # A lone low fit among good ones, and every frame at the median, are judged as before.
    assert trust[25] == pytest.approx(1 / 9)
    assert trust[:10] == pytest.approx(1.0)
    # Where the picture is still, or changes at half its 95th percentile or less, nothing
    # changes; at three quarters, the bar comes half way down (0.8 judged as 0.8 / (17 / 18)).
    assert _supported(support, 0.7, np.zeros(30), window=5)[:, 0] == pytest.approx(plain)
    slower = fast.copy()
    slower[10:15] = 0.5
    assert _supported(support, 0.7, slower, window=5)[10:15, 0] == pytest.approx(plain[10:15])
    slower[10:15] = 0.75
    half = ((0.8 * 18 / 17 - 0.7) / 0.3) ** 2
    assert _supported(support, 0.7, slower, window=5)[10:15, 0] == pytest.approx([half] * 5)
    # The bar comes down to 0.75 of the trial's at most: a run at 0.6 is judged as 0.8.
    support[10:15] = 0.6
    assert _supported(support, 0.7, fast, window=5)[10:15, 0] == pytest.approx([1 / 9] * 5)
    assert _supported(support, 0.7)[10:15, 0] == pytest.approx([0.0] * 5)


def test_the_change_into_a_shots_first_frame_is_the_cuts_not_the_athletes(
    labelled_reference: Reference, trial_clip: Rendered, monkeypatch: pytest.MonkeyPatch
):
    from coach_core import reference as reference_module

    judged: list[np.ndarray] = []
    plain = tracking._supported

    def spy(support: np.ndarray, low: float, motion: np.ndarray, **kw: Any) -> np.ndarray:
        judged.append(motion.copy())
        return plain(support, low, motion, **kw)

    monkeypatch.setattr(tracking, "_supported", spy)
    frames = trial_clip.frames[24:48]  # the backswing: the picture changes in every frame
    clip = trial_clip.clip
    kw: dict[str, Any] = {"fps": clip.fps, "size": clip.size, "background": clip.background}
    track_frames(labelled_reference, frames, **kw)
    (whole,) = judged
    assert whole[0] == 0
    assert (whole[1:] > 0).all()
    judged.clear()
    result = track_frames(labelled_reference, frames, cuts=[12], **kw)
    first, second = judged
    np.testing.assert_array_equal(first, whole[:12])
    # The shot after the cut starts still, as the clip does.
    assert second[0] == 0
    np.testing.assert_array_equal(second[1:], whole[13:])
    # So does the change the events are found on, frame to frame and over several frames.
    assert result.motion is not None
    assert result.lagged_motion
    assert result.motion[12] == 0
    assert (result.motion[13:] > 0).all()
    for lag, counted in result.lagged_motion.items():
        assert counted[12] == 0, lag

    # One value a frame, or the trial is not tracked.
    def one_short(_grids: np.ndarray, joints: np.ndarray, _size: tuple[int, int]) -> np.ndarray:
        return np.zeros(len(joints) - 1)

    monkeypatch.setattr(reference_module, "athlete_motion", one_short)
    with pytest.raises(ValueError, match="one a frame"):
        track_frames(labelled_reference, frames[:12], **kw)


def test_tracker_options_are_the_trackers_own_parameters_and_reach_it(
    labelled_reference: Reference,
):
    """``TrackerOptions`` mirrors ``KeyFrameTracker``'s keyword parameters, defaults included,
    and what it is given is what the tracker runs with."""
    parameters = inspect.signature(KeyFrameTracker.__init__).parameters
    tuned = {name: p.default for name, p in parameters.items() if p.kind is p.KEYWORD_ONLY}
    fields = {f.name: f.default for f in dataclasses.fields(TrackerOptions)}
    assert fields == tuned
    tracker = labelled_reference.tracker(TrackerOptions(shortlist=1, refine=False))
    assert (tracker.shortlist, tracker.refine) == (1, False)
    assert labelled_reference.tracker().shortlist == TrackerOptions().shortlist


def test_tracker_options_forward_every_field_as_given(monkeypatch: pytest.MonkeyPatch):
    seen: dict[str, object] = {}
    monkeypatch.setattr(tracking, "KeyFrameTracker", lambda _keyframes, **kw: seen.update(kw))
    options = TrackerOptions(
        shortlist=5, threshold=0.3, weights=MatchWeights(shape=2.0), radius=0.2,
        distance_scale=4.0, refine=False, fit_iterations=(1, 1),
    )  # fmt: skip
    options.tracker([])
    assert seen == {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
    assert seen["weights"] is options.weights


def test_silhouettes_cut_in_a_second_process_track_to_the_same_bits(
    labelled_reference: Reference, trial_clip: Rendered, tmp_path: Path
):
    path = tmp_path / "trial.mp4"
    write_video(path, iter(trial_clip.frames), trial_clip.clip.fps)
    clip = trial_clip.clip
    plate = {"fps": clip.fps, "size": clip.size, "background": clip.background}
    pairs = [
        # A background plate: fitted to the frames in the second process; and the cuts told
        # to it, as the change is counted there (a cut at 40, as a clip would be given).
        (
            track_frames(labelled_reference, iter_frames(path), cuts=[40], **plate),
            track_frames(
                labelled_reference,
                FrameSource(str(path)),
                pipeline="process",
                cuts=[40],
                **plate,
            ),
        ),
        # The background estimated from samples of the clip, as a service's trial is.
        (
            track_video(path, labelled_reference),
            track_video(path, labelled_reference, pipeline="process"),
        ),
    ]
    for alone, split in pairs:
        assert alone.joints.shape[0] == len(trial_clip.frames)
        for name in ("joints", "confidence", "keyframe", "keyframe_distance", "motion",
                     "club_motion", "repeated"):  # fmt: skip
            assert np.array_equal(getattr(alone, name), getattr(split, name), equal_nan=True), name
        assert alone.lagged_motion is not None
        assert split.lagged_motion is not None
        assert sorted(alone.lagged_motion) == sorted(split.lagged_motion) == [2, 4, 8, 16]
        for lag, motion in alone.lagged_motion.items():
            assert np.array_equal(motion, split.lagged_motion[lag]), lag
    cut = pairs[0][1]
    assert cut.motion is not None
    assert cut.motion[40] == 0
    assert cut.motion[39] > 0


def test_a_trial_tracked_from_its_spooled_frames_is_decoded_once_to_the_same_bits(
    labelled_reference: Reference, trial_clip: Rendered, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
):  # fmt: skip
    import coach_core.video as video

    path = tmp_path / "trial.mp4"
    write_video(path, iter(trial_clip.frames), trial_clip.clip.fps)
    spools = tmp_path / "spools"
    spools.mkdir()
    # The second process's server is started first, where it always is: its socket lives in
    # the temporary folder, and one this deep is too long a path for a socket.
    warm_up()
    monkeypatch.setattr(tempfile, "tempdir", str(spools))
    opened = 0
    open_decoder = video._Decoder.__init__

    def counted(self: Any, source: Path) -> None:
        nonlocal opened
        opened += 1
        open_decoder(self, source)

    monkeypatch.setattr(video._Decoder, "__init__", counted)
    decoded_again = track_video(path, labelled_reference, spool_bytes=0)
    assert opened == 2  # probed, then streamed
    opened = 0
    spooled = track_video(path, labelled_reference)
    assert opened == 1
    # In a second process, which reads the spool: the video is gone once probed.
    import coach_core.reference as reference

    probe = reference.probe_and_spool

    def probed_then_gone(*args: Any, **options: Any) -> Any:
        out = probe(*args, **options)
        path.rename(tmp_path / "gone.mp4")
        return out

    monkeypatch.setattr(reference, "probe_and_spool", probed_then_gone)
    second_process = track_video(path, labelled_reference, pipeline="process")
    for result in (spooled, second_process):
        for name in ("joints", "confidence", "keyframe", "motion", "club_motion", "repeated"):
            assert np.array_equal(
                getattr(decoded_again, name), getattr(result, name), equal_nan=True
            ), name
    assert list(spools.iterdir()) == []  # each spool removed once tracked


def test_an_error_in_the_second_process_reaches_the_caller_typed(
    labelled_reference: Reference, trial_clip: Rendered, tmp_path: Path
):
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"this is no video at all" * 100)
    clip = trial_clip.clip
    with pytest.raises(VideoError) as raised:
        track_frames(
            labelled_reference, FrameSource(str(broken)), pipeline="process", fps=clip.fps,
            size=clip.size, background=clip.background,
        )  # fmt: skip
    assert raised.value.field == "video"
    with pytest.raises(InvalidInputError, match="FrameSource"):
        track_frames(
            labelled_reference, iter(trial_clip.frames), pipeline="process", fps=clip.fps,
            size=clip.size, background=clip.background,
        )  # fmt: skip


def test_a_second_process_that_dies_is_an_error_not_a_wait(trial_clip: Rendered, tmp_path: Path):
    import os
    import signal

    from coach_core.producer import DescribingProcess, Estimated
    from coach_core.reference import background_from_frames
    from coach_core.tracking import StageTimes

    path = tmp_path / "trial.mp4"
    write_video(path, iter(trial_clip.frames), trial_clip.clip.fps)
    producer = DescribingProcess(FrameSource(str(path)), depth=2).start()
    pid = producer._process.pid if producer._process is not None else None
    assert pid is not None
    background = Estimated(*background_from_frames(trial_clip.frames[::10]))
    descriptors = producer.descriptors(background, StageTimes())
    next(descriptors)
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(RuntimeError, match=r"ended \(exit code -9\)"):
        for _ in descriptors:
            pass
    # Gone before it was handed the background (killed, or out of memory, at its start).
    early = DescribingProcess(FrameSource(str(path))).start()
    assert early._process is not None
    os.kill(early._process.pid, signal.SIGKILL)
    early._process.join(timeout=5.0)
    with pytest.raises(RuntimeError, match=r"ended \(exit code -9\) before the clip's first"):
        next(early.descriptors(background, StageTimes()))


def test_the_second_process_takes_half_the_second_fits_and_its_loss_costs_none(
    labelled_reference: Reference, trial_clip: Rendered, tmp_path: Path
):
    import os
    import signal

    from coach_core.producer import DescribingProcess, Estimated
    from coach_core.reference import background_from_frames
    from coach_core.tracking import StageTimes

    path = tmp_path / "trial.mp4"
    write_video(path, iter(trial_clip.frames[:24]), trial_clip.clip.fps)
    producer = DescribingProcess(FrameSource(str(path))).start()
    try:
        background = Estimated(*background_from_frames(trial_clip.frames[:24:4]))
        descriptors = list(producer.descriptors(background, StageTimes()))
        tracker = labelled_reference.tracker()
        jobs = []
        for descriptor in descriptors:
            result = tracker.track(descriptor)
            points, orientation = descriptor.silhouette.fit_points
            jobs.append((result.joints, result.keyframe, points.astype(np.float32),
                         orientation.astype(np.float16), descriptor.silhouette.scale))  # fmt: skip
        here = [tracker.refit(*job) for job in jobs]
        assert any(support > 0 for _, support in here)  # the fits did fit

        def same(fits: list[tuple[np.ndarray, float]]) -> bool:
            return len(fits) == len(here) and all(
                np.array_equal(a, b, equal_nan=True) and s == t
                for (a, s), (b, t) in zip(here, fits, strict=True)
            )

        # Fits made in this process are counted (the second process has a class of its own).
        made_here: list[int] = []
        refit = KeyFrameTracker.refit

        def counted(self: KeyFrameTracker, *job: Any) -> tuple[np.ndarray, float]:
            made_here.append(int(job[1]))
            return refit(self, *job)

        with mock.patch.object(KeyFrameTracker, "refit", counted):
            assert same(producer.refit(tracker, jobs))
            assert len(made_here) == len(jobs) // 2
            # A process lost by then costs no fit: they are all made here.
            process = producer._process
            assert process is not None
            assert process.pid is not None
            os.kill(process.pid, signal.SIGKILL)
            process.join(timeout=10)
            made_here.clear()
            assert same(producer.refit(tracker, jobs))
            assert len(made_here) == len(jobs)
    finally:
        producer.close()


def test_silhouettes_cut_in_threads_come_out_as_one_at_a_time(trial_clip: Rendered):
    from coach_core.motion import ChangeCounter
    from coach_core.reference import background_from_frames, describe_frames

    frames = trial_clip.frames[:40]
    model, static = background_from_frames(frames[::4])

    def run(workers: int, stream: Any) -> tuple[list[Any], ChangeCounter, Exception | None]:
        changes, out, error = ChangeCounter(), [], None
        try:
            for descriptor in describe_frames(
                stream, model, static, changes=changes, workers=workers
            ):
                out.append(descriptor)
        except ValueError as raised:
            error = raised
        return out, changes, error

    alone, alone_changes, _ = run(1, iter(frames))
    threaded, threaded_changes, _ = run(2, iter(frames))
    assert len(threaded) == len(alone) == len(frames)
    for a, b in zip(alone, threaded, strict=True):
        assert np.array_equal(a.silhouette.points, b.silhouette.points)
        assert np.array_equal(a.context, b.context)
    assert np.array_equal(alone_changes.raw, threaded_changes.raw)

    def broken() -> Any:  # a stream that breaks off after 9 frames
        yield from frames[:9]
        raise ValueError("the stream broke")

    for workers in (1, 2):
        out, _, error = run(workers, broken())
        assert len(out) == 9, workers
        assert str(error) == "the stream broke", workers
    # A consumer that stops early is not kept waiting, and nothing is left running.
    early = describe_frames(iter(frames), model, static, workers=2)
    next(early)
    early.close()
    assert next(early, None) is None


def _damage(folder: Path, damage: str) -> None:
    meta_path = folder / "reference.json"
    meta = json.loads(meta_path.read_text())
    if damage == "not an object":
        meta_path.write_text("[1, 2]")
    elif damage == "fps as text":
        meta_path.write_text(json.dumps({**meta, "fps": "fast"}))
    elif damage == "no key frames":
        meta_path.write_text(json.dumps({k: v for k, v in meta.items() if k != "keyframes"}))
    elif damage == "a key frame not in the archive":
        other = min(set(range(len(meta["association"]))) - set(meta["keyframes"]))
        meta_path.write_text(json.dumps({**meta, "keyframes": sorted([*meta["keyframes"], other])}))
    elif damage == "size zero":
        meta_path.write_text(json.dumps({**meta, "size": [0, 480]}))
    elif damage == "size of three":
        meta_path.write_text(json.dumps({**meta, "size": [640, 480, 3]}))
    elif damage == "fps infinite":
        meta_path.write_text(json.dumps({**meta, "fps": float("inf")}))
    elif damage == "distance short":
        meta_path.write_text(json.dumps({**meta, "distance": meta["distance"][:-1]}))
    elif damage == "a key frame off the clip":
        meta_path.write_text(json.dumps({**meta, "keyframes": [-1]}))
    elif damage == "archive":
        (folder / "keyframes.npz").write_bytes(b"not an archive")
    elif damage == "flow":
        (folder / "flow.npy").write_bytes(b"not an array")


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("not an object", "is not a reference's description: it must be a JSON object"),
        ("fps as text", "holds a damaged reference .*could not convert string to float"),
        ("no key frames", r"holds a damaged reference \(keyframes is missing\)"),
        ("a key frame not in the archive", r"keyframes\.npz holds nothing of key frame \d+"),
        ("size zero", r"holds a damaged reference .*size \(0, 480\).* must be positive"),
        ("size of three", r"size must be \[width, height\], got \[640, 480, 3\]"),
        ("fps infinite", "fps inf and scale .* must be positive and finite"),
        ("distance short", "association, strength and distance must give one value per frame"),
        ("a key frame off the clip", r"keyframes must be frames of the clip \(0 to \d+\)"),
        ("archive", r"holds a damaged reference \(keyframes\.npz is not a NumPy archive\)"),
        ("flow", r"flow\.npy is damaged"),
    ],
)
def test_a_damaged_reference_folder_is_refused_with_what_is_damaged(
    labelled_reference: Reference, tmp_path: Path, damage: str, message: str
):
    save_reference(labelled_reference, tmp_path)
    if damage == "flow":
        assert (tmp_path / "flow.npy").is_file()
    _damage(tmp_path, damage)
    with pytest.raises(InvalidInputError, match=message) as caught:
        load_reference(tmp_path)
    assert caught.value.field == "reference"


def test_a_trial_of_the_reference_s_scene_is_cut_against_the_reference_s_plate(
    reference_clip: Rendered,
):
    from coach_core import reference as reference_module
    from coach_core.reference import build_reference, estimate_shots
    from coach_core.synthetic import SwingParams

    reference, _ = build_reference(reference_clip.frames, fps=reference_clip.clip.fps)
    reference.labels = {
        int(k): reference_clip.clip.joints[int(k)] for k in reference.keyframes.indices
    }
    # Another swing, slower, filmed in the same scene (the renderer's scene is its seed's).
    trial = render(motion="golf", swing=SwingParams(backswing_s=1.0), noise=2.0, seed=1)
    samples = trial.frames[::3]
    own = estimate_shots(samples)
    like = estimate_shots(samples, like=reference.scene)
    same = np.all(like.model.image == reference.background, axis=2)
    assert same.mean() > 0.95
    assert np.all(own.model.image == reference.background, axis=2).mean() < 0.5
    # A trial of another scene keeps its own plate.
    other = render(motion="golf", noise=2.0, seed=2).frames[::3]
    np.testing.assert_array_equal(
        estimate_shots(other, like=reference.scene).model.image, estimate_shots(other).model.image
    )
    # Tracking hands the reference's plate and median to the trial's estimate.
    seen: list[Any] = []
    real = reference_module.estimate_shots

    def spy(*args: Any, **kwargs: Any) -> Any:
        seen.append(kwargs.get("like"))
        return real(*args, **kwargs)

    with mock.patch.object(reference_module, "estimate_shots", spy):
        track_frames(
            reference, trial.frames, fps=trial.clip.fps, size=trial.clip.size,
            background_samples=samples,
        )  # fmt: skip
    assert len(seen) == 1
    assert seen[0] is not None
    assert seen[0][0] is reference.background
    assert seen[0][1] is reference.median
