import numpy as np
import pytest

from coach_core.assess import Motion, assess
from coach_core.backswing import joint_words, pose_at, shown
from coach_core.errors import InvalidInputError
from coach_core.events import detect_golf_events, detect_view, transfer_events
from coach_core.pace import align, dtw, hand_height, keyframe_progress, phase_speeds
from coach_core.skeleton import JOINT_INDEX
from coach_core.synthetic import SwingParams, mirror_joints, render_clip


def swing_clip(fps: float = 30.0, tempo: float = 1.0, **kwargs):
    swing = SwingParams(backswing_s=0.75 * tempo, downswing_s=0.25 * tempo, **kwargs)
    clip, _ = render_clip("golf", swing=swing, fps=fps, keep_frames=False)
    return clip, swing


def test_dtw_on_a_hand_computed_case():
    a = np.array([0.0, 1.0, 2.0])
    b = np.array([0.0, 0.0, 1.0, 2.0])
    cost = np.abs(a[:, None] - b[None, :])
    path, total = dtw(cost)
    assert total == 0.0
    assert path.tolist() == [[0, 0], [0, 1], [1, 2], [2, 3]]
    # Every path is monotone and joins the corners.
    rng = np.random.default_rng(0)
    path, total = dtw(rng.random((6, 9)))
    assert path[0].tolist() == [0, 0]
    assert path[-1].tolist() == [5, 8]
    assert np.all(np.diff(path, axis=0) >= 0)
    assert np.all(np.diff(path, axis=0).sum(axis=1) >= 1)


def test_dtw_total_matches_brute_force_on_small_matrices():
    rng = np.random.default_rng(1)
    cost = rng.random((4, 5))

    def best(i: int, j: int) -> float:
        if i == 0 and j == 0:
            return cost[0, 0]
        options = []
        if i > 0:
            options.append(best(i - 1, j))
        if j > 0:
            options.append(best(i, j - 1))
        if i > 0 and j > 0:
            options.append(best(i - 1, j - 1))
        return cost[i, j] + min(options)

    assert dtw(cost)[1] == pytest.approx(best(3, 4))


def test_pace_recovers_a_known_time_warp():
    reference, _ = swing_clip()
    # The trial runs the reference's motion through a known smooth warp of time.
    n = reference.joints.shape[0]
    t = np.arange(int(n * 1.25))
    warp = (n - 1) * (t / t[-1]) ** 1.3
    frames = np.arange(n)
    trial = np.stack(
        [np.stack([np.interp(warp, frames, reference.joints[:, j, k]) for k in (0, 1)], -1)
         for j in range(15)], axis=1,
    )  # fmt: skip
    alignment = align(trial, reference.joints)
    moving = (warp > 14) & (warp < 62)  # where poses change (address and finish hold still)
    error = np.abs(alignment.reference_time - warp)[moving]
    assert error.mean() <= 1.0


def test_events_and_tempo_on_synthetic_swings():
    for fps in (30.0, 60.0):
        for tempo in (1.0, 1.3):
            clip, swing = swing_clip(fps, tempo)
            events = detect_golf_events(clip.joints, fps)
            for name in ("address", "top", "impact"):
                assert events.seconds[name] == pytest.approx(clip.events[name], abs=1.0 / fps)
            assert events.seconds["finish"] == pytest.approx(clip.events["finish"], abs=2.5 / fps)
            true_ratio = swing.backswing_s / swing.downswing_s
            assert events.tempo.ratio == pytest.approx(true_ratio, rel=0.05)


def test_hands_filled_in_unmoving_after_impact_are_no_rest_for_the_finish():
    clip, _ = swing_clip()
    fps, n = clip.fps, clip.joints.shape[0]
    impact = round(clip.events["impact"] * fps)
    # The arms lost 4 frames after impact and filled in where they were lost, for 8 frames
    # (a stall as tracking's filling can leave), then seen again rising into the finish.
    lost = slice(impact + 4, impact + 12)
    joints = clip.joints.copy()
    arms = [
        JOINT_INDEX[f"{side}_{part}"] for side in ("left", "right") for part in ("elbow", "wrist")
    ]
    joints[lost, arms] = joints[lost.start, arms]
    seen = np.ones(n, dtype=bool)
    seen[lost] = False
    truth = clip.events["finish"] * fps
    assert lost.stop < truth
    # Taken for a rest, the stall is the finish, many frames early...
    assert detect_golf_events(joints, fps).frames["finish"] < truth - 5
    # ... but not where the hands were not seen; the other events do not move.
    found = detect_golf_events(joints, fps, hands_seen=seen).frames
    assert found["finish"] == pytest.approx(truth, abs=2.5)
    plain = detect_golf_events(joints, fps).frames
    for name in ("address", "top", "impact"):
        assert found[name] == plain[name]


def test_the_top_is_not_confused_with_a_higher_finish():
    # A short backswing and the hands straight up at the finish.
    clip, _ = swing_clip(top_angle=130.0, finish_angle=-180.0)
    events = detect_golf_events(clip.joints, 30.0)
    height = hand_height(clip.joints, centre="torso", window=1)
    assert height[int(events.frames["finish"])] > height[int(events.frames["top"])]
    assert events.seconds["top"] == pytest.approx(clip.events["top"], abs=1.0 / 30)


def test_a_left_handed_swing_gives_the_same_tempo_and_metrics():
    clip, _ = swing_clip()
    width = clip.size[0]
    lefty = mirror_joints(clip.joints, width)
    right = assess(Motion(clip.joints, clip.fps))
    left = assess(Motion(lefty, clip.fps))
    assert right.view.handed == "right"
    assert left.view.handed == "left"
    assert left.events.tempo.ratio == pytest.approx(right.events.tempo.ratio, rel=1e-9)
    for name, metric in right.metrics.items():
        assert metric.value is not None
        assert left.metrics[name].value == pytest.approx(metric.value, abs=1e-9), name


def test_spatial_measures_do_not_depend_on_playback_speed():
    normal, _ = swing_clip(30.0)
    fast, _ = swing_clip(60.0)  # the same swing sampled twice as often
    a = assess(Motion(normal.joints, 30.0)).metrics
    b = assess(Motion(fast.joints, 60.0)).metrics
    for name in ("backswing_height", "lead_arm_angle", "spine_tilt_top", "head_sway_top"):
        assert b[name].value == pytest.approx(
            a[name].value, abs=0.02 * max(abs(a[name].value), 1)
        ), name


def test_backswing_height_follows_the_swing():
    high, _ = swing_clip(top_angle=170.0)
    low, _ = swing_clip(top_angle=120.0)
    h_high = assess(Motion(high.joints, 30.0)).metrics["backswing_height"].value
    h_low = assess(Motion(low.joints, 30.0)).metrics["backswing_height"].value
    assert h_high > h_low + 0.1


def test_undecidable_joints_give_a_reason_instead_of_a_number():
    clip, _ = swing_clip()
    confidence = np.ones(clip.joints.shape[:2])
    confidence[:, 6] = 0.0  # the left (lead) elbow never decidable
    result = assess(Motion(clip.joints, 30.0, confidence=confidence))
    metric = result.metrics["lead_arm_angle"]
    assert metric.value is None
    assert "the left elbow was hidden or unclear at the top" in metric.reason
    assert result.metrics["backswing_height"].value is not None


def test_a_doubtful_measure_says_why_and_names_itself_in_words():
    clip, _ = swing_clip()
    confidence = np.ones(clip.joints.shape[:2])
    confidence[:, 7] = 0.3  # the left (lead) wrist seen, but poorly
    metrics = assess(Motion(clip.joints, 30.0, confidence=confidence)).metrics
    arm = metrics["lead_arm_angle"]
    assert arm.value is not None
    assert arm.confidence < 0.5
    assert arm.doubt == "the left wrist was hard to make out at the top"
    assert arm.label == "Lead arm at the top"
    assert metrics["spine_tilt_address"].label == "Spine tilt at address"
    assert metrics["spine_tilt_address"].doubt is None  # neck and pelvis are clear


def test_the_references_own_measures_come_with_the_trials():
    clip, _ = swing_clip()
    high, _ = swing_clip(top_angle=170.0)
    result = assess(Motion(clip.joints, 30.0), {"high": Motion(high.joints, 30.0)})
    alone = assess(Motion(high.joints, 30.0)).metrics
    assert set(result.reference_metrics) == set(result.metrics)
    for name, metric in result.reference_metrics.items():
        assert metric.value == pytest.approx(alone[name].value), name
    document = result.document()["metrics"]["backswing_height"]
    assert document["reference"] == pytest.approx(alone["backswing_height"].value, abs=1e-3)
    assert document["label"] == "Backswing height"


def test_measures_are_shown_at_a_precision_a_coach_reads():
    assert shown(147.575, "degrees") == "148°"
    assert shown(0.4213, "body heights") == "0.42 body heights"
    assert shown(None, "degrees") == "-"
    assert joint_words(["left_wrist"]) == "the left wrist"
    assert joint_words(["neck", "pelvis", "left_knee"]) == "the neck, pelvis and left knee"


def test_view_detection_and_mismatch_flag():
    clip, _ = swing_clip()
    events = detect_golf_events(clip.joints, 30.0)
    assert detect_view(clip.joints, events).view == "face-on"
    # Down the line the shoulders overlap: squash the figure sideways about its centre.
    dtl = clip.joints.copy()
    centre = dtl[..., 0].mean()
    dtl[..., 0] = centre + 0.15 * (dtl[..., 0] - centre)
    assert detect_view(dtl, events).view == "down-the-line"
    result = assess(Motion(clip.joints, 30.0), {"dtl": Motion(dtl, 30.0)})
    assert result.view_mismatch is not None
    assert "same view" in result.view_mismatch


def test_events_transfer_through_the_alignment():
    reference, _ = swing_clip()
    trial, _ = swing_clip(tempo=1.3)
    marks = {k: v * 30.0 for k, v in reference.events.items()}
    alignment = align(trial.joints, reference.joints)
    events = transfer_events(marks, alignment, 30.0)
    for name in ("top", "impact"):
        assert events.seconds[name] == pytest.approx(trial.events[name], abs=1.5 / 30)
    speeds = phase_speeds(alignment, events.frames)
    assert speeds["address-top"] == pytest.approx(1 / 1.3, rel=0.1)


def test_phase_speeds_against_a_reference_filmed_at_twice_the_frame_rate():
    # Same swing, reference at 60 fps, trial at 30: the same pace, two reference frames a
    # trial frame.
    reference, _ = swing_clip(fps=60.0)
    trial, _ = swing_clip(fps=30.0, tempo=1.25)
    result = assess(Motion(trial.joints, 30.0), {"ref": Motion(reference.joints, 60.0)})
    for phase in ("address-top", "top-impact"):
        assert result.phase_speed[phase] == pytest.approx(1 / 1.25, rel=0.1)
    alignment = align(trial.joints, reference.joints)
    frames = {k: v * 30.0 for k, v in trial.events.items()}
    per_frame = phase_speeds(alignment, frames)
    per_second = phase_speeds(alignment, frames, trial_fps=30.0, reference_fps=60.0)
    assert per_frame["address-top"] == pytest.approx(2.0 * per_second["address-top"])
    with pytest.raises(InvalidInputError, match="frame rates"):
        phase_speeds(alignment, frames, trial_fps=30.0, reference_fps=0.0)


def test_keyframe_progress_and_bad_input():
    progress = keyframe_progress(np.array([0, 5, -1, 9]), 10)
    np.testing.assert_allclose(progress[[0, 1, 3]], [0.0, 5 / 9, 1.0])
    assert np.isnan(progress[2])
    with pytest.raises(InvalidInputError, match="shape"):
        hand_height(np.zeros((10, 14, 2)))
    with pytest.raises(InvalidInputError, match="NaN"):
        hand_height(np.full((10, 15, 2), np.nan))
    with pytest.raises(InvalidInputError, match="no swing"):
        detect_golf_events(np.zeros((20, 15, 2)) + np.arange(15)[None, :, None], 30.0)


def test_pose_at_interpolates_between_frames():
    joints = np.zeros((3, 15, 2))
    joints[1] = 1.0
    joints[2] = 3.0
    np.testing.assert_allclose(pose_at(joints, 1.5), 2.0)
    np.testing.assert_allclose(pose_at(joints, 5.0), 3.0)


def test_the_frame_shown_as_an_event_is_the_nearest_and_the_earlier_of_two_as_near():
    from coach_core.events import SwingEvents

    # A half-frame time is the change between two frames: the still one of them is the earlier
    # (the last before the takeaway, the first of the held finish).
    events = SwingEvents({"address": 16.5, "top": 40.4, "impact": 48.6, "finish": 70.5}, 30.0)
    assert events.shown == {"address": 16, "top": 40, "impact": 49, "finish": 70}
    assert SwingEvents({"top": 3.49999, "impact": 3.50001}, 30.0).shown == {"top": 3, "impact": 4}
    assert SwingEvents({"top": float("nan")}, 30.0).shown == {"top": None}


def test_the_turning_point_of_an_asymmetric_peak_is_exact():
    # Slow arrival, three times faster departure: a single parabola would put the top early.
    from coach_core.events import _parabola_peak, turning_point

    for t0 in (10.0, 10.3, 10.77, 9.45):
        t = np.arange(21, dtype=float)
        curvature = np.where(t < t0, 0.01, 0.09)
        values = 1.0 - curvature * (t - t0) ** 2
        index = int(np.argmax(values))
        assert turning_point(values, index) == pytest.approx(t0, abs=0.011)
        assert abs(_parabola_peak(values, index) - t0) > 0.1


def test_a_rest_at_the_top_puts_the_top_where_the_downswing_starts():
    clip, _ = swing_clip(30.0, 1.0)
    assert detect_golf_events(clip.joints, 30.0).top_pause is None
    top = round(clip.events["top"] * 30.0)
    hold = 12  # 0.4 s with the hands still at the top, as in slowed playback
    joints = np.concatenate(
        [clip.joints[: top + 1], np.repeat(clip.joints[top : top + 1], hold, axis=0),
         clip.joints[top + 1 :]]
    )  # fmt: skip
    blip = top + hold // 2
    joints[blip, JOINT_INDEX["right_wrist"]] += 0.004 * float(np.ptp(joints[:, :, 1]))
    events = detect_golf_events(joints, 30.0)
    assert events.top_pause is not None  # a one-frame blip of tracking noise does not end it
    # The rest at the top is not the rest the takeaway starts from.
    assert events.frames["address"] == pytest.approx(clip.events["address"] * 30.0, abs=1.0)
    start, end = events.top_pause
    assert start == pytest.approx(top, abs=1.5)
    assert end == pytest.approx(top + hold, abs=1.5)
    assert events.frames["top"] == end
    assert events.top_pause_s == pytest.approx(hold / 30.0, abs=2.5 / 30.0)
    assert events.frames["impact"] == pytest.approx(clip.events["impact"] * 30.0 + hold, abs=1.0)


@pytest.mark.parametrize("tempo", [1.0, 2.0])
def test_hands_that_hold_the_tops_height_while_moving_on_put_the_top_where_they_drop(tempo):
    # Down the line, the hands travel along the target line at the top's height before they
    # drop: no rest, and the highest frame on that plateau is noise.
    clip, _ = swing_clip(30.0, tempo)
    top = round(clip.events["top"] * 30.0)
    plain = detect_golf_events(clip.joints, 30.0)
    # A smooth top is no plateau crossed (at tempo 2 it holds within 3% for 0.3 s, out and
    # back): there the top stays where the hands turn.
    assert plain.frames["top"] == pytest.approx(clip.events["top"] * 30.0, abs=0.5)
    hold = 9  # 0.3 s at the top's height
    joints = np.concatenate(
        [clip.joints[: top + 1], np.repeat(clip.joints[top : top + 1], hold, axis=0),
         clip.joints[top + 1 :]]
    )  # fmt: skip
    wrists = [JOINT_INDEX["right_wrist"], JOINT_INDEX["left_wrist"]]
    hands = clip.joints[:, wrists].mean(axis=1)
    step = 0.3 * float(np.linalg.norm(np.diff(hands, axis=0), axis=1).max())
    joints[top + 1 : top + 1 + hold, wrists, 0] += step * np.arange(1, hold + 1)[:, None]
    joints[top + 1 + hold :, wrists, 0] += step * hold  # across, then down from there
    joints[top + 2, wrists, 1] -= 0.004 * float(np.ptp(hands[:, 1]))  # highest: early on it
    events = detect_golf_events(joints, 30.0)
    assert events.top_pause is None  # the hands never rest
    assert events.frames["top"] == top + hold  # the last frame they went on across
    assert events.frames["impact"] == pytest.approx(plain.frames["impact"] + hold, abs=0.5)
    assert events.frames["address"] == pytest.approx(plain.frames["address"], abs=0.5)


@pytest.mark.parametrize("tempo", [1.0, 1.3])
def test_a_body_that_sways_before_the_takeaway_does_not_move_the_address(tempo):
    # The hips and shoulders shift (settling, a weight shift) while the hands wait at the ball:
    # timed relative to the torso, the hands seemed to leave early.
    clip, _ = swing_clip(30.0, tempo)
    plain = detect_golf_events(clip.joints, 30.0)
    address = clip.events["address"] * 30.0
    assert plain.frames["address"] == pytest.approx(address, abs=0.1)
    torso = [JOINT_INDEX[n] for n in ("head", "neck", "right_shoulder", "left_shoulder",
                                      "pelvis", "right_hip", "left_hip")]  # fmt: skip
    knees = [JOINT_INDEX["right_knee"], JOINT_INDEX["left_knee"]]
    frames = np.arange(clip.joints.shape[0], dtype=np.float64)
    for share in (0.01, 0.04):  # of the body's height, over the 8 frames before the takeaway
        sway = (
            share * float(np.ptp(clip.joints[:, :, 1])) * np.clip((frames - address) / 8 + 1, 0, 1)
        )
        joints = clip.joints.copy()
        joints[:, torso, 0] += sway[:, None]
        joints[:, knees, 0] += 0.25 * sway[:, None]  # the knees go a little of the way
        swayed = detect_golf_events(joints, 30.0)
        # Within a frame (the knees' share of the sway moves it by up to 0.65), where the
        # torso's put it 1.2 to 10 frames early and the tempo 5% to 37% off.
        assert swayed.frames["address"] == pytest.approx(address, abs=0.75)
        assert swayed.tempo.ratio == pytest.approx(plain.tempo.ratio, rel=0.03)


def test_the_onset_of_a_motion_from_rest_is_exact_for_smooth_and_abrupt_starts():
    from coach_core.events import _onset

    t = np.arange(60, dtype=float)
    for t0 in (20.0, 20.35, 21.7):
        after = np.clip(t - t0, 0.0, None)
        for distance in (0.004 * after**2 + 0.0002 * after**3, 0.03 * after):
            travel = float(distance[-1])
            assert _onset(distance, travel) == pytest.approx(t0, abs=0.06)


def test_the_onset_of_a_smooth_start_stays_within_a_frame_under_tracking_jitter():
    from coach_core.events import _onset

    # A takeaway at 30 fps: 100 px of travel over 22 frames along a smoothstep, seen through
    # half a pixel of jitter. A free linear term would trade the start against the first speed.
    t = np.arange(60, dtype=float)
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(40):
        t0 = 20.0 + rng.uniform(0.0, 1.0)
        u = np.clip((t - t0) / 22.0, 0.0, 1.0)
        distance = np.abs(100.0 * (3 * u**2 - 2 * u**3) + rng.normal(0.0, 0.5, t.size))
        errors.append(abs(_onset(distance, 100.0) - t0))
    assert np.median(errors) < 0.25
    assert max(errors) < 1.0


def test_a_forward_press_before_the_takeaway_is_not_the_address():
    clip, _ = swing_clip(30.0, 1.0)
    joints = clip.joints.copy()
    address = clip.events["address"] * 30.0
    press = int(address) - 8
    scale = float(np.ptp(joints[:, :, 1]))
    for wrist in ("right_wrist", "left_wrist"):
        joints[press:, JOINT_INDEX[wrist], 0] += 0.02 * scale  # hands pressed ahead, then held
    events = detect_golf_events(joints, 30.0)
    assert events.frames["address"] == pytest.approx(address, abs=1.0)


def test_in_a_clip_of_two_swings_the_events_are_the_first_full_speed_swing():
    # A slow practice swing with a higher top, then the swing itself.
    practice, _ = swing_clip(30.0, 2.5, top_angle=175.0)
    real, _ = swing_clip(30.0, 1.0, top_angle=140.0)
    # Back to address over a second, between the two.
    u = np.linspace(0.0, 1.0, 30)[:, None, None]
    back = (1 - u) * practice.joints[-1] + u * real.joints[0]
    joints = np.concatenate([practice.joints, back, real.joints])
    offset = practice.joints.shape[0] + back.shape[0]
    events = detect_golf_events(joints, 30.0)
    alone = detect_golf_events(real.joints, 30.0)
    for name, frame in alone.frames.items():
        assert events.frames[name] == pytest.approx(frame + offset, abs=1e-6)
    for name, seconds in real.events.items():
        assert events.frames[name] == pytest.approx(seconds * 30.0 + offset, abs=1.0)


def test_a_clip_that_starts_with_the_hands_moving_still_gets_its_events():
    clip, _ = swing_clip(30.0, 1.0)
    start = int(clip.events["address"] * 30.0) + 3  # the takeaway is under way
    events = detect_golf_events(clip.joints[start:], 30.0)
    assert events.frames["address"] == pytest.approx(0.0, abs=1.5)
    for name in ("top", "impact"):
        assert events.frames[name] == pytest.approx(clip.events[name] * 30.0 - start, abs=0.5)


def test_a_shaking_camera_does_not_move_the_takeaway():
    for seed, tempo in ((12, 1.0), (15, 1.3), (11, 0.9)):
        swing = SwingParams(backswing_s=0.75 * tempo, downswing_s=0.25 * tempo)
        clip, _ = render_clip(
            "golf", swing=swing, fps=30.0, shake_px=0.5, seed=seed, keep_frames=False
        )
        events = detect_golf_events(clip.joints, 30.0)
        # Half a pixel of shake moved it by up to 1.35 frames when timed on the image.
        assert events.frames["address"] == pytest.approx(clip.events["address"] * 30.0, abs=0.1)
