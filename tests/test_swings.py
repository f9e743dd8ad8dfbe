"""Finding the swings in a clip, and timing them whatever the playback speed or frame timing."""

import inspect

import numpy as np
import pytest

from coach_core import events as events_module
from coach_core.assess import Motion, assess
from coach_core.body import body_height
from coach_core.errors import InvalidInputError, NoSwingError
from coach_core.events import SwingEvents, club_events, detect_golf_events, detect_view, find_swings
from coach_core.motion import ChangeCounter, athlete_motion, repeated_frames
from coach_core.postprocess import fill_gaps_kinematic
from coach_core.skeleton import JOINT_INDEX
from coach_core.synthetic import SwingParams, render_clip


def swing_clip(fps: float = 30.0, tempo: float = 1.0, *, frames: bool = False, **kwargs):
    swing = SwingParams(backswing_s=0.75 * tempo, downswing_s=0.25 * tempo, **kwargs)
    clip, stream = render_clip("golf", swing=swing, fps=fps, keep_frames=frames, noise=1.0)
    return clip, list(stream) if frames else None


def two_swings():
    """A slow practice swing, a walk back to address over a second, then the swing itself."""
    practice, _ = swing_clip(30.0, 2.5, top_angle=175.0)
    real, _ = swing_clip(30.0, 1.0, top_angle=140.0)
    u = np.linspace(0.0, 1.0, 30)[:, None, None]
    back = (1 - u) * practice.joints[-1] + u * real.joints[0]
    return practice, real, np.concatenate([practice.joints, back, real.joints])


def test_both_swings_of_a_clip_are_found_and_the_full_speed_one_is_analysed():
    practice, real, joints = two_swings()
    offset = practice.joints.shape[0] + 30
    swings = find_swings(joints, 30.0)
    assert len(swings) == 2
    assert swings[0].top == pytest.approx(practice.events["top"] * 30.0, abs=1.5)
    assert swings[1].top == pytest.approx(real.events["top"] * 30.0 + offset, abs=1.5)
    assert swings[0].end == swings[1].start
    assert swings[1].speed > swings[0].speed
    result = assess(Motion(joints, 30.0))
    assert [s["analysed"] for s in result.document()["swings"]] == [False, True]
    assert "2 swings" in result.warnings[0]
    for name, seconds in real.events.items():
        assert result.events.frames[name] == pytest.approx(seconds * 30.0 + offset, abs=1.0)


def test_one_swing_is_one_swing_and_its_finish_is_not_another():
    clip, _ = swing_clip(finish_angle=-180.0)  # the hands higher at the finish than at the top
    (swing,) = find_swings(clip.joints, 30.0)
    assert swing.top == pytest.approx(clip.events["top"] * 30.0, abs=1.5)
    assert (swing.start, swing.end) == (0, clip.joints.shape[0])


def test_a_swing_whose_top_tracking_smears_is_still_a_swing():
    clip, _ = swing_clip()
    top, impact = (round(clip.events[name] * 30.0) for name in ("top", "impact"))
    # Poorly tracked, the hands peak ten frames early and come down in a straight line to
    # impact: on average slower than they rose (about half as fast), as on a hand-held clip.
    joints = clip.joints.copy()
    peak = top - 10
    u = np.linspace(0.0, 1.0, impact - peak + 1)[:, None, None]
    joints[peak : impact + 1] = (1 - u) * clip.joints[peak] + u * clip.joints[impact]
    (swing,) = find_swings(joints, 30.0)
    assert swing.top == pytest.approx(peak, abs=1.5)
    assert swing.impact == pytest.approx(impact, abs=1.5)


def test_a_swing_whose_impact_tracking_misses_the_bottom_is_still_a_swing():
    clip, _ = swing_clip()
    impact = round(clip.events["impact"] * 30.0)
    # The frames around impact poorly tracked (as where two were lost and filled in across):
    # the hands drawn mostly on the straight line over them, so that they come down less than
    # half as far from the top as they rose (0.48 here).
    joints = clip.joints.copy()
    start, end = impact - 3, impact + 3
    u = np.linspace(0.0, 1.0, end - start + 1)[:, None, None]
    line = (1 - u) * clip.joints[start] + u * clip.joints[end]
    joints[start : end + 1] = 0.2 * clip.joints[start : end + 1] + 0.8 * line
    (swing,) = find_swings(joints, 30.0)
    assert swing.top == pytest.approx(clip.events["top"] * 30.0, abs=1.5)
    assert swing.impact == pytest.approx(impact, abs=1.5)


def test_hands_held_at_the_bottom_after_impact_leave_impact_where_they_arrived():
    clip, _ = swing_clip()
    impact = round(clip.events["impact"] * 30.0)
    before = detect_golf_events(clip.joints, 30.0).frames["impact"]
    assert before == pytest.approx(clip.events["impact"] * 30.0, abs=0.5)
    # Tracking stuck in the bottom pose through the blurred follow-through: the hands held at
    # impact for five more frames before they rise into the follow-through. Smoothed, the held
    # stretch is lowest at its far edge, four frames after impact.
    held = np.repeat(clip.joints[impact : impact + 1], 5, axis=0)
    joints = np.concatenate([clip.joints[: impact + 1], held, clip.joints[impact + 1 :]])
    # Impact stays where the hands reached the bottom (within the held frames' own ambiguity).
    assert detect_golf_events(joints, 30.0).frames["impact"] == pytest.approx(before, abs=1.5)
    # Looked for all the way to the hands' rise, the held stretch's far edge is taken.
    late = detect_golf_events(joints, 30.0, bottom_reach=1.0).frames["impact"]
    assert late == pytest.approx(impact + 4, abs=1.0)


def test_hands_lowered_slowly_from_the_finish_at_the_clips_end_are_no_second_swing():
    clip, _ = swing_clip(finish_angle=-200.0)
    # After the held finish the golfer lowers the club over a second, and the clip ends.
    u = np.linspace(0.0, 1.0, 30)[:, None, None]
    lowered = (1 - u) * clip.joints[-1] + u * clip.joints[0]
    joints = np.concatenate([clip.joints, lowered])
    (swing,) = find_swings(joints, 30.0)
    assert swing.top == pytest.approx(clip.events["top"] * 30.0, abs=1.5)
    assert swing.end == joints.shape[0]


def test_a_cut_to_a_replay_of_the_swing_makes_no_swing_of_its_finish():
    clip, _ = swing_clip(finish_angle=-200.0)
    # The swing, then at once (a cut, no frame between) its replay at half speed.
    replay = np.repeat(clip.joints, 2, axis=0)
    joints = np.concatenate([clip.joints, replay])
    cut = clip.joints.shape[0]
    first, second = find_swings(joints, 30.0)
    assert first.top == pytest.approx(clip.events["top"] * 30.0, abs=1.5)
    assert second.top == pytest.approx(cut + 2 * clip.events["top"] * 30.0, abs=3.0)
    # The first swing's part ends before the hands drop at the cut: the finish held is in it.
    finish = clip.events["finish"] * 30.0
    assert finish < first.end <= cut
    result = assess(Motion(joints, 30.0))
    assert [s["analysed"] for s in result.document()["swings"]] == [True, False]
    for name, seconds in clip.events.items():
        assert result.events.frames[name] == pytest.approx(seconds * 30.0, abs=1.5)


def test_a_swing_where_nothing_was_measured_is_no_swing():
    clip, _ = swing_clip(finish_angle=-200.0)
    replay = np.repeat(clip.joints, 2, axis=0)
    joints = np.concatenate([clip.joints, replay])
    cut = clip.joints.shape[0]
    confidence = np.ones(joints.shape[:2])
    # Nothing measured after the cut (a shot that nothing could be tracked in): the joints
    # there are filled in, and the "swing" they draw is none that was seen.
    confidence[cut:] = 0.0
    result = assess(Motion(joints, 30.0, confidence=confidence))
    assert [s["analysed"] for s in result.document()["swings"]] == [True]
    assert any(f"frames {cut} to " in note for note in result.warnings)
    assert len(find_swings(joints, 30.0)) == 2  # as the joints alone have it
    confidence[:] = 0.0
    with pytest.raises(NoSwingError, match="no full swing"):
        assess(Motion(joints, 30.0, confidence=confidence))


def test_a_clip_without_a_full_swing_says_so():
    clip, _ = swing_clip()
    address = round(clip.events["address"] * 30.0)
    still = np.repeat(clip.joints[address : address + 1], 90, axis=0)
    # A waggle: the hands a few centimetres back and forth, never up to a top.
    waggle = still.copy()
    wave = 0.02 * float(np.ptp(clip.joints[:, :, 1])) * np.sin(np.linspace(0, 6 * np.pi, 90))
    for wrist in ("right_wrist", "left_wrist"):
        waggle[:, JOINT_INDEX[wrist], 0] += wave
    for joints in (still, waggle):
        assert find_swings(joints, 30.0) == []
        with pytest.raises(NoSwingError, match="no full swing in this clip"):
            assess(Motion(joints, 30.0))


def test_a_clip_slowed_by_doubling_frames_gives_the_same_tempo():
    clip, frames = swing_clip(frames=True)
    assert frames is not None
    doubled = [frame for frame in frames for _ in range(2)][1:]
    joints = np.repeat(clip.joints, 2, axis=0)[1:]

    def tempo(frames, joints) -> float:
        counter = ChangeCounter()
        for frame in frames:
            counter.add(frame)
        motion = athlete_motion(counter.grids, joints, clip.size)
        return assess(Motion(joints, 30.0, motion=motion)).events.tempo.ratio

    original = tempo(frames, clip.joints)
    assert original == pytest.approx(3.0, rel=0.05)
    assert tempo(doubled, joints) == pytest.approx(original, rel=0.03)
    # Without the picture, the copies read as stops: the doubled clip reads another tempo.
    hands_only = detect_golf_events(joints, 30.0).tempo.ratio
    assert abs(hands_only / original - 1) > 0.03


def test_a_clip_sped_up_by_dropping_frames_keeps_its_tempo():
    clip, _ = swing_clip(60.0)
    kept = np.arange(clip.joints.shape[0]) % 4 != 3  # every fourth frame dropped: 1.33x faster
    original = detect_golf_events(clip.joints, 60.0).tempo.ratio
    faster = detect_golf_events(clip.joints[kept], 60.0).tempo.ratio
    assert faster == pytest.approx(original, rel=0.05)


def test_repeated_frames_are_the_copies_between_moving_frames_not_a_rest():
    motion = np.array([0, 0, 0, 0, 0.002, 0, 0.003, 0, 0.004, 0.005, 0, 0, 0, 0.001])
    assert np.flatnonzero(repeated_frames(motion)).tolist() == [5, 7]


def test_the_picture_moves_address_top_and_finish_to_where_the_club_moves():
    # motion[k] is the change from frame k - 1 to k. The club leaves between frames 19 and 20,
    # changes least at frame 46, more than a frame after the hands turned, and has settled by
    # frame 80, five frames before the hands' estimate.
    frames = {"address": 22.7, "top": 44.6, "impact": 52.0, "finish": 85.0}
    t = np.arange(120, dtype=float)
    motion = np.zeros(120)
    motion[20:46] = 0.02 + 0.001 * (t[20:46] - 20)
    motion[46] = 0.004
    motion[47:60] = 0.06
    motion[60:80] = np.linspace(0.06, 0.004, 20)
    motion[80:] = 0.0005
    moved = club_events(motion, frames, 30.0)
    assert moved["address"] == pytest.approx(19.5)
    # The vertex of the parabola through frames 45-47 (0.045, 0.004, 0.06).
    assert moved["top"] == pytest.approx(46 - 0.0075 / (2 * 0.0485), abs=1e-6)
    assert moved["impact"] == frames["impact"]
    assert moved["finish"] == pytest.approx(79.5)
    # Outside the body's box (``club``) the turn shows later than around the athlete: the
    # parabola through frames 46-48 (0.01, 0.003, 0.06) has its vertex at 47 - 0.39.
    club = motion.copy()
    club[46], club[47] = 0.01, 0.003
    assert club_events(motion, frames, 30.0, club=club)["top"] == pytest.approx(46.61, abs=0.01)
    # A picture that agrees with the hands within a twentieth of the downswing at the top,
    # within a frame at address and two at the finish, leaves their sub-frame timing.
    agreeing = {"address": 19.8, "top": 46.1, "impact": 52.0, "finish": 79.0}
    assert club_events(motion, agreeing, 30.0) == agreeing
    # Hands tracked leaving late (frame 30) give way to the club's start 10.5 frames before
    # them: the reach is half the backswing from that start (13.3 frames to the top at 46.1),
    # not from theirs (8.05), which their lateness shortens. From 34, 14.5 frames after the
    # club, they are not moved.
    for hands, taken in ((30.0, 19.5), (34.0, 34.0)):
        assert club_events(motion, {**agreeing, "address": hands}, 30.0)["address"] == taken
    # Hands that stop before the club does (it droops on into the held pose) give way to the
    # picture's finish within a downswing (5.9 frames here) after them, not beyond; and only
    # when the picture then stays still for a downswing and a half: a lull of five frames in a
    # shaking camera's noise is no finish.
    for hands, taken in ((76.0, 79.5), (72.0, 72.0)):
        assert club_events(motion, {**agreeing, "finish": hands}, 30.0)["finish"] == taken
    lull = motion.copy()
    lull[85:95] = 0.01
    assert club_events(lull, {**agreeing, "finish": 76.0}, 30.0)["finish"] == 76.0
    # A clip that ends in the held finish holds it to its end, however short that is.
    ends = motion[:86]
    assert club_events(ends, {**agreeing, "finish": 76.0}, 30.0)["finish"] == 79.5
    # Hands that settle after the picture, by any more than a frame, give way to it.
    for hands, taken in ((80.5, 80.5), (81.5, 79.5), (90.0, 79.5)):
        assert club_events(motion, {**agreeing, "finish": hands}, 30.0)["finish"] == taken
    # Hands that turn two frames after the club reversed (tracked hands late at the
    # transition) give way to the picture, as hands that turn too early do.
    vertex = 46 - 0.0075 / (2 * 0.0485)
    for hands in (47.9, 44.0):
        assert club_events(motion, {**agreeing, "top": hands}, 30.0)["top"] == pytest.approx(vertex)
    # In between, the top moves from the hands' turn towards the picture's in proportion: a
    # tenth of a downswing apart (between a twentieth and three twentieths) is half way, and
    # the top moves continuously as the two drift apart, with no jump.
    hands = (vertex - 0.1 * 52.0) / 0.9  # (vertex - hands) / (impact - hands) = 0.1
    apart = vertex - hands
    half = club_events(motion, {**agreeing, "top": hands}, 30.0)["top"]
    assert half == pytest.approx(hands + 0.5 * apart, abs=1e-6)
    tops = [
        club_events(motion, {**agreeing, "top": vertex - d}, 30.0)["top"]
        for d in np.linspace(0.0, 1.5, 151)
    ]
    assert max(abs(np.diff(tops))) < 0.02
    with pytest.raises(InvalidInputError, match="top_agree"):
        club_events(motion, agreeing, 30.0, top_agree=(0.2, 0.1))


def test_in_slow_motion_the_club_creeping_from_address_is_seen_over_several_frames():
    # An 8x slowed swing: address at frame 10, the hands' onset found at 40, top at 250,
    # impact at 330 (an 80-frame downswing). The club creeps away too slowly to change a
    # pixel from one frame to the next until frame 45; over four frames it does from frame 14,
    # over eight from frame 11: each lag sees it once it has changed pixels, the longest first.
    frames = {"address": 40.0, "top": 250.0, "impact": 330.0, "finish": 420.0}
    t = np.arange(480, dtype=float)
    motion = np.where((t >= 45) & (t < 400), 0.02, 0.0)
    over_four = np.where((t >= 14) & (t < 404), 0.025, 0.0)
    over_eight = np.where((t >= 11) & (t < 408), 0.03, 0.0)
    assert club_events(motion, frames, 50.0)["address"] == 40.0
    assert club_events(motion, frames, 50.0, lagged={4: over_four})["address"] == 13.5
    lagged = {2: motion, 4: over_four, 8: over_eight, 16: over_eight}
    assert club_events(motion, frames, 50.0, lagged=lagged)["address"] == pytest.approx(10.5)
    # Lags beyond an eighth of the downswing are not looked at (ten frames here): in real
    # time, a lag spans more than the club's first motion.
    assert club_events(motion, frames, 50.0, lagged={16: over_eight})["address"] == 40.0
    # The lags a slow playback needs are told by the club's downswing, not the hands': hands
    # that hold still at the top for 20 frames after the club turned (a long pause in slow
    # motion) make a 60-frame downswing of the club's 80, whose eighth leaves out lag 8.
    turned = motion.copy()
    turned[247:254] = 0.002  # the club reversing at 250
    paused = {**frames, "top": 270.0}
    found = club_events(turned, paused, 50.0, lagged={4: over_four, 8: over_eight})
    assert found["top"] == pytest.approx(250.0)
    assert found["address"] == pytest.approx(10.5)
    real_time = {"address": 40.0, "top": 62.0, "impact": 70.0, "finish": 100.0}
    still = np.zeros(480)
    over_two = np.where((t >= 36) & (t < 90), 0.03, 0.0)
    assert club_events(still, real_time, 30.0, lagged={2: over_two})["address"] == 40.0
    wide = club_events(still, real_time, 30.0, lagged={2: over_two}, lag_share=0.25)
    assert wide["address"] == pytest.approx(35.5)


def test_a_slow_motion_trial_is_assessed_with_its_lagged_change():
    # A swing slowed 8x at 30 fps (a 60-frame downswing): lags up to 7.5 frames count.
    slow = SwingParams(address_s=4.0, backswing_s=6.0, downswing_s=2.0, follow_s=3.6, hold_s=3.2)
    clip, _ = render_clip("golf", swing=slow, fps=30.0, keep_frames=False)
    address, finish = clip.events["address"] * 30.0, clip.events["finish"] * 30.0
    t = np.arange(clip.joints.shape[0], dtype=float)
    # The picture, frame to frame, sees motion only once the hands do; over four frames, the
    # club head creeping away from 25 frames before.
    motion = np.where((t > address + 2) & (t < finish), 0.02, 0.0)
    over_four = np.where((t > address - 25) & (t < finish + 4), 0.03, 0.0)
    hands = assess(Motion(clip.joints, 30.0, motion=motion)).events.frames["address"]
    assert hands == pytest.approx(address, abs=0.5)
    lagged = assess(Motion(clip.joints, 30.0, motion=motion, lagged_motion={4: over_four}))
    assert lagged.events.frames["address"] == pytest.approx(address - 24.5)
    too_long = assess(Motion(clip.joints, 30.0, motion=motion, lagged_motion={8: over_four}))
    assert too_long.events.frames["address"] == hands


def test_the_change_over_several_frames_is_counted_from_that_many_frames_before():
    blank = np.full((90, 160, 3), 100, dtype=np.uint8)
    lit = blank.copy()
    lit[30:60, 60:100] = 200
    counter = ChangeCounter(lags=(4,))
    for k in range(20):
        counter.add(lit if k >= 10 else blank)
    changed = counter.grids.sum(axis=(1, 2)) > 0
    assert np.flatnonzero(changed).tolist() == [10]
    over_four = counter.lagged_grids(4).sum(axis=(1, 2)) > 0
    assert np.flatnonzero(over_four).tolist() == [10, 11, 12, 13]
    # Before the fourth frame, the change is counted from the first.
    early = ChangeCounter(lags=(4,))
    for k in range(6):
        early.add(lit if k >= 2 else blank)
    assert np.flatnonzero(early.lagged_grids(4).sum(axis=(1, 2)) > 0).tolist() == [2, 3, 4, 5]
    with pytest.raises(KeyError, match="lags counted"):
        counter.lagged_grids(2)


def test_the_change_into_another_shot_is_the_cuts_and_counts_as_none():
    # A still scene, then a cut (frame 10) to another still scene: nothing moves in either.
    blank = np.full((90, 160, 3), 100, dtype=np.uint8)
    other = blank.copy()
    other[20:70, 40:120] = 180
    frames = [blank if k < 10 else other for k in range(16)]
    plain = ChangeCounter(lags=(4,))
    counter = ChangeCounter(lags=(4,), cuts=[10])
    for frame in frames:
        plain.add(frame)
        counter.add(frame)
    # Counted across, the cut reads as change at 10 and, over four frames, at 10 to 13.
    assert np.flatnonzero(plain.grids.sum(axis=(1, 2)) > 0).tolist() == [10]
    assert np.flatnonzero(plain.lagged_grids(4).sum(axis=(1, 2)) > 0).tolist() == [10, 11, 12, 13]
    # Told of the cut, none: the shot starts afresh, as a clip does.
    assert not counter.grids.any()
    assert not counter.lagged_grids(4).any()
    # Motion within the new shot is still counted, from the shot's first frame on.
    moving = ChangeCounter(lags=(4,), cuts=[10])
    lit = other.copy()
    lit[30:40, 50:60] = 250
    for k, frame in enumerate(frames):
        moving.add(lit if k >= 12 else frame)
    assert np.flatnonzero(moving.grids.sum(axis=(1, 2)) > 0).tolist() == [12]
    assert np.flatnonzero(moving.lagged_grids(4).sum(axis=(1, 2)) > 0).tolist() == [12, 13, 14, 15]
    # The whole frame's change is the cut's as it is: a cut is no repeated frame.
    assert counter.raw[10] > 0.1


def test_the_club_turns_at_the_top_only_where_the_hands_are_high():
    # Hands that rise from address (22) to a flat top (44 to 50), then come down to impact
    # (58). Outside the body's box nothing changes at frames 34-37, where the club passes in
    # front of the body in the backswing, and the club reverses (least change) at frame 47.
    frames = {"address": 22.0, "top": 44.0, "impact": 58.0, "finish": 85.0}
    t = np.arange(120, dtype=float)
    hands = np.interp(t, [0, 22, 44, 50, 58, 70, 119], [0.0, 0.0, 1.0, 1.0, 0.0, 0.8, 0.8])
    motion = np.where((t > 22) & (t < 80), 0.03, 0.0005)
    club = motion.copy()
    club[34:38] = 0.0
    club[47] = 0.004
    # Frame 37 lies within half a downswing of the hands' turn (37 to 51), with the hands
    # there at 0.68 of their rise: without the hands, the top is taken in the backswing.
    assert club_events(motion, frames, 30.0, club=club)["top"] < 40.0
    top = club_events(motion, frames, 30.0, club=club, hands=hands)["top"]
    assert top == pytest.approx(47.0, abs=0.5)
    # Within ``top_high`` of the top (0.4 of the rise below it), frame 37 counts again.
    assert club_events(motion, frames, 30.0, club=club, hands=hands, top_high=0.4)["top"] < 40


def test_a_valley_in_the_clubs_change_is_its_turn_where_the_backswing_hides_it():
    # Down the line: the club is inside the body's box from address (22) to frame 37, where
    # nothing changes outside it, so the backswing's median change is nil. Then it is seen
    # rising (0.01 a frame), slows into its turn at 47 (0.003) and speeds away into the
    # downswing (0.02); the hands turn at 44.
    frames = {"address": 22.0, "top": 44.0, "impact": 58.0, "finish": 85.0}
    t = np.arange(120, dtype=float)
    hands = np.interp(t, [0, 22, 44, 58, 70, 119], [0.0, 0.0, 1.0, 0.0, 0.8, 0.8])
    motion = np.where((t > 22) & (t < 80), 0.03, 0.0005)
    club = np.where(t < 38, 0.0, np.where(t < 47, 0.01, 0.02))
    club[47] = 0.003
    assert np.median(club[22:45]) == 0.0
    top = club_events(motion, frames, 30.0, club=club, hands=hands)["top"]
    assert top == pytest.approx(47.0, abs=0.5)
    # Not a valley (the low over half its lower side's change): the hands' turn stands.
    assert club_events(motion, frames, 30.0, club=club, hands=hands, valley=0.25)["top"] == 44.0
    # Nor is a low at the window's edge, with nothing after it: a lull, not a turn.
    edge = np.where(t < 38, 0.0, 0.01)
    edge[51] = 0.003
    edge[52:] = 0.0
    assert club_events(motion, frames, 30.0, club=edge, hands=hands)["top"] == 44.0
    # Nor a run of no change at all: the club hidden again (behind the head), not turning.
    hidden = club.copy()
    hidden[40:43] = 0.0
    assert club_events(motion, frames, 30.0, club=hidden, hands=hands)["top"] == 44.0


def test_the_club_may_turn_after_the_hands_have_started_down():
    # Hands that rise from address (22) to a sharp turn at 44 and come down to impact (58):
    # the club lags them and reverses (least change) at frame 49, with the hands 0.36 of their
    # rise below the top. After their turn that is within ``top_lag`` (half their rise).
    frames = {"address": 22.0, "top": 44.0, "impact": 58.0, "finish": 85.0}
    t = np.arange(120, dtype=float)
    hands = np.interp(t, [0, 22, 44, 58, 70, 119], [0.0, 0.0, 1.0, 0.0, 0.8, 0.8])
    motion = np.where((t > 22) & (t < 80), 0.03, 0.0005)
    club = motion.copy()
    club[49] = 0.004
    assert 1.0 - hands[49] == pytest.approx(0.357, abs=0.001)
    top = club_events(motion, frames, 30.0, club=club, hands=hands)["top"]
    assert top == pytest.approx(49.0, abs=0.5)
    # Held to ``top_high`` on both sides of the turn, the low is not a candidate: the hands'
    # turn stands.
    assert club_events(motion, frames, 30.0, club=club, hands=hands, top_lag=0.3)["top"] == 44.0


def test_seconds_come_from_the_frames_timestamps():
    times = np.concatenate([[0.0], np.cumsum(np.where(np.arange(99) % 2, 0.05, 0.025))])
    events = SwingEvents(
        {"address": 10.0, "top": 40.0, "impact": 50.0, "finish": 70.0}, 26.7, times=times
    )
    assert events.seconds["top"] == pytest.approx(times[40])
    assert events.tempo.backswing_s == pytest.approx(times[40] - times[10])
    assert events.time_of(40.5) == pytest.approx(0.5 * (times[40] + times[41]))


def test_an_oblique_down_the_line_view_is_down_the_line():
    clip, _ = swing_clip()
    events = detect_golf_events(clip.joints, 30.0)
    # Seen from behind and to the side: the body narrowed less than straight down the line,
    # the hands hanging ahead of the pelvis, towards the ball.
    oblique = clip.joints.copy()
    centre = oblique[..., 0].mean()
    oblique[..., 0] = centre + 0.5 * (oblique[..., 0] - centre)
    height = float(np.ptp(clip.joints[:, :, 1]))
    for joint in ("right_elbow", "left_elbow"):
        oblique[:, JOINT_INDEX[joint], 0] += 0.1 * height
    for joint in ("right_wrist", "left_wrist"):
        oblique[:, JOINT_INDEX[joint], 0] += 0.2 * height
    assert detect_view(oblique, events).view == "down-the-line"
    assert detect_view(clip.joints, events).view == "face-on"


def test_feet_wide_apart_face_the_camera_whatever_the_shoulders_show():
    clip, _ = swing_clip()
    events = detect_golf_events(clip.joints, 30.0)
    height = body_height(clip.joints)
    face_on = detect_view(clip.joints, events)
    assert face_on.view == "face-on"

    def shoulders_and_feet(shoulders: float, feet: float) -> np.ndarray:
        # Shoulders and ankles set ``shoulders`` and ``feet`` body heights apart, about
        # their own middles, in every frame.
        joints = clip.joints.copy()
        for (right, left), spread in (
            (("right_shoulder", "left_shoulder"), shoulders),
            (("right_ankle", "left_ankle"), feet),
        ):
            r, lt = JOINT_INDEX[right], JOINT_INDEX[left]
            middle = 0.5 * (joints[:, r, 0] + joints[:, lt, 0])
            side = np.sign(joints[:, r, 0] - joints[:, lt, 0])
            joints[:, r, 0] = middle + side * 0.5 * spread * height
            joints[:, lt, 0] = middle - side * 0.5 * spread * height
        return joints

    # Shoulders turned (or tracked) narrow at address: the wide stance still faces the camera.
    turned = detect_view(shoulders_and_feet(0.12, 0.35), events)
    assert turned.view == "face-on"
    assert turned.view_confidence > 0.5
    # Neither wide enough on its own, nor both: not said.
    assert detect_view(shoulders_and_feet(0.12, 0.2), events).view == "other"


def test_a_joint_hidden_in_every_frame_is_placed_not_left_undefined():
    clip, _ = swing_clip()
    joints = clip.joints.copy()
    joints[:, JOINT_INDEX["left_ankle"]] = np.nan
    joints[:, JOINT_INDEX["head"]] = np.nan
    filled = fill_gaps_kinematic(joints)
    assert np.isfinite(filled).all()
    assert np.allclose(filled[:, JOINT_INDEX["left_ankle"]], joints[:, JOINT_INDEX["right_ankle"]])
    assert np.allclose(filled[:, JOINT_INDEX["head"]], joints[:, JOINT_INDEX["neck"]])


def test_the_tuning_reaches_the_swing_timed_on_its_own():
    """A clip of two swings times the second from its own address: the same events as the
    second swing alone, whatever the tuning, which must reach that inner timing."""
    _, real, joints = two_swings()
    offset = joints.shape[0] - real.joints.shape[0]
    for tuning in ({}, {"takeaway_share": 0.5, "turn_window_s": 0.12, "impact_window_s": 0.1}):
        both = detect_golf_events(joints, 30.0, **tuning).frames
        alone = detect_golf_events(real.joints, 30.0, **tuning).frames
        for name, frame in alone.items():
            assert both[name] - offset == pytest.approx(frame, abs=1e-6), (tuning, name)
    tuned = detect_golf_events(real.joints, 30.0, turn_window_s=0.12, impact_window_s=0.1).frames
    default = detect_golf_events(real.joints, 30.0).frames
    assert tuned != default  # the tuning above changes the answer


def test_every_tuning_parameter_is_passed_on_to_the_inner_timing(monkeypatch: pytest.MonkeyPatch):
    """Every keyword parameter of ``detect_golf_events`` but the clip's own signals reaches the
    timing of the later swing of a clip of two, with the value given."""
    _, _, joints = two_swings()
    parameters = inspect.signature(detect_golf_events).parameters
    signals = {"motion", "club_motion", "repeated", "downswing"}
    tuning = {
        name: p.default
        for name, p in parameters.items()
        if p.kind is p.KEYWORD_ONLY and name not in signals
    }
    seen: dict[str, object] = {}

    def inner(*args: object, **kwargs: object) -> SwingEvents:
        seen.update(kwargs)
        return detect_golf_events(*args, **kwargs)

    monkeypatch.setattr(events_module, "detect_golf_events", inner)
    detect_golf_events(joints, 30.0, **tuning)
    assert seen, "the later swing was not timed on its own"
    assert {name: seen.get(name) for name in tuning} == tuning
