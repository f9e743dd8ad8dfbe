"""Swing events and tempo, handedness and camera view, from tracked joints.

Events (address = takeaway start, top of the backswing, impact, finish) are found on the hands'
path with sub-frame timing, since 30 fps cannot resolve a 3:1 tempo to one frame:

- top: the highest hand point *before* the downswing (the finish, where hands often go higher,
  comes after the fastest hand motion and is never a candidate). Its sub-frame time is where
  the hands turn back along their path, from two half-parabolas that share their vertex (the
  hands arrive slowly and leave fast: one parabola would put the top early);
- impact: the lowest hand point between the top and the finish, refined by a parabola;
- address and finish: where the hands leave and come back to rest. A hand starting from rest
  moves away as a quadratic and cubic in time; that curve, fitted over the first quarter of the
  takeaway, starts at the onset (likewise, backwards, at the finish).

For motions other than golf, :func:`transfer_events` carries the event frames a coach marked on
the reference over to the trial through the temporal alignment.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter

from .body import GROUND, TORSO, WRISTS, body_height, check_joints
from .errors import InvalidInputError, NoSwingError
from .motion import repeated_frames
from .pace import Alignment, hand_height, smooth
from .skeleton import JOINT_INDEX

FloatArray = NDArray[np.float64]

EVENT_NAMES = ("address", "top", "impact", "finish")
J = JOINT_INDEX


@dataclass(frozen=True)
class Tempo:
    """Backswing and downswing durations (seconds) and their ratio."""

    backswing_s: float
    downswing_s: float

    @property
    def ratio(self) -> float:
        return self.backswing_s / self.downswing_s if self.downswing_s > 0 else float("inf")


@dataclass(frozen=True)
class SwingEvents:
    """Event times in (sub-)frames of the trial, and what they imply.

    Attributes
    ----------
    frames : dict of str to float
        address, top, impact, finish (sub-frame indices).
    fps : float
    method : str
        "detected" (from the hands' path) or "transferred" (from reference marks).
    top_pause : (float, float), optional
        First and last frame of a rest of the hands at the top (a pause of at least 0.15 s),
        when there was one; the top is then its end, where the downswing starts.
    """

    frames: dict[str, float]
    fps: float
    method: str = "detected"
    top_pause: tuple[float, float] | None = None
    times: FloatArray | None = None

    def time_of(self, frame: float) -> float:
        """Seconds from the first frame to the (sub-)frame ``frame``: from the frames'
        timestamps in a variable-rate clip, else ``frame / fps``."""
        if self.times is None:
            return frame / self.fps
        return float(np.interp(frame, np.arange(self.times.size), self.times))

    @property
    def top_pause_s(self) -> float:
        """Length of the hands' rest at the top, seconds (0 without one)."""
        if self.top_pause is None:
            return 0.0
        return self.time_of(self.top_pause[1]) - self.time_of(self.top_pause[0])

    @property
    def seconds(self) -> dict[str, float]:
        return {name: self.time_of(frame) for name, frame in self.frames.items()}

    @property
    def shown(self) -> dict[str, int | None]:
        """The clip's frame nearest each event, the one a coach is shown as that event (GolfDB
        marks its events on frames, and scores a detector's frames). Tempo keeps the
        sub-frame times: at 30 fps a frame is 12% of a downswing.

        An event half-way between two frames was timed by the change between them (the club
        leaving address, coming to rest in the finish): the earlier is shown, the last still
        frame before the takeaway, or the first of the held finish (:func:`shown_frame`)."""
        return {name: shown_frame(frame) for name, frame in self.frames.items()}

    @property
    def tempo(self) -> Tempo:
        t = self.seconds
        return Tempo(t["top"] - t["address"], t["impact"] - t["top"])


def shown_frame(frame: float) -> int | None:
    """The clip's frame shown for an event at the sub-frame ``frame``: the nearest, and of
    two as near the earlier (:attr:`SwingEvents.shown`); None for a time that is not finite."""
    return int(np.ceil(frame - 0.5)) if np.isfinite(frame) else None


def _parabola_peak(values: FloatArray, index: int, half_window: int = 1) -> float:
    """Sub-frame position of the extremum of ``values`` near ``index``.

    A parabola is fitted by least squares to the ``2 * half_window + 1`` samples around
    ``index`` (3 samples: the classic three-point vertex); its vertex, kept within one frame of
    ``index``, is returned. A wider window rides over the small plateaus that key-frame matching
    leaves at high frame rates.
    """
    lo, hi = max(index - half_window, 0), min(index + half_window, values.size - 1)
    if hi - lo < 2:
        return float(index)
    t = np.arange(lo, hi + 1, dtype=np.float64) - index
    a, b, _ = np.polyfit(t, values[lo : hi + 1], 2)
    if a == 0:
        return float(index)
    return float(index + np.clip(-b / (2 * a), -1.0, 1.0))


def _best_origin(
    y: FloatArray,
    candidates: FloatArray,
    design: Callable[[float], FloatArray],
    nonnegative: tuple[int, ...],
    fallback: float,
) -> tuple[float, float]:
    """The candidate ``t0`` whose model ``design(t0) @ c`` fits ``y`` best by least squares,
    among those where the coefficients ``c[nonnegative]`` come out non-negative, and its sum
    of squared residuals (``fallback`` and infinity when no candidate qualifies)."""
    best, best_cost = fallback, np.inf
    for t0 in candidates:
        matrix = design(float(t0))
        coefficients, *_ = np.linalg.lstsq(matrix, y, rcond=None)
        if np.any(coefficients[list(nonnegative)] < 0):
            continue
        cost = float(((matrix @ coefficients - y) ** 2).sum())
        if cost < best_cost:
            best, best_cost = float(t0), cost
    return best, best_cost


def turning_point(values: FloatArray, index: int, half_window: int = 2) -> float:
    """Sub-frame time of a maximum at which a motion reverses, near ``index``.

    A motion that stops and turns back (the hands at the top of the backswing) peaks at zero
    speed but with a different acceleration on each side: a slow arrival, a fast departure. A
    single parabola then puts the peak on the slow side (a quarter of a frame early on a
    synthetic 3:1 swing). This fits one half-parabola to each side, sharing their vertex:
    ``h - a (t - t0)^2`` before ``t0`` and ``h - b (t - t0)^2`` after, linear in ``(h, a, b)``
    for a given ``t0``, which is searched on a fine grid within one frame of ``index``. The
    window stays short (two frames each side), where the quadratic model holds.
    """
    lo, hi = max(index - half_window, 0), min(index + half_window, values.size - 1)
    if index - lo < 1 or hi - index < 1 or hi - lo < 3:
        return _parabola_peak(values, index, 1)
    t = np.arange(lo, hi + 1, dtype=np.float64)

    def design(t0: float) -> FloatArray:
        before = np.where(t < t0, (t - t0) ** 2, 0.0)
        after = np.where(t >= t0, (t - t0) ** 2, 0.0)
        return np.column_stack([np.ones_like(t), -before, -after])

    candidates = np.linspace(index - 1.0, index + 1.0, 201)
    return _best_origin(values[lo : hi + 1], candidates, design, (1, 2), float(index))[0]


def _onset(
    distance: FloatArray,
    travel: float,
    low: float = 0.02,
    high: float = 0.35,
    lead_in: int = 2,
    abrupt_gain: float = 4.0,
) -> float:
    """Sub-frame time at which ``distance`` (from rest, non-decreasing start) leaves zero.

    A limb leaving rest does so with a continuous velocity: its distance grows as
    ``b (t - t0)^2 + c (t - t0)^3`` (``b >= 0``) and is zero before ``t0``. That curve is fitted
    by least squares to the frames where ``distance`` lies between ``low`` and ``high`` times
    ``travel``, up to the first frame beyond ``high``, and to the rest before them (the frames
    under ``low`` just before, at least ``lead_in`` of them), which holds it to zero before the
    start, for ``t0`` on a fine grid within that rest; ``t0`` is the onset.
    A start at once, ``a (t - t0) + ...`` (a joint that jumps, as tracked joints can), is taken
    instead only when it fits ``abrupt_gain`` times better: its free linear term otherwise
    trades the start time against the first speed and follows tracking jitter (it put tracked
    takeaways up to 1.25 frames late at 30 fps).
    """
    beyond = np.flatnonzero(distance > high * travel)
    end = int(beyond[0]) if beyond.size else distance.size - 1
    # Only the final departure counts: small motions before it (a waggle, tracking jitter)
    # come back under the low mark.
    under = np.flatnonzero(distance[: end + 1] < low * travel)
    begin = int(under[-1]) + 1 if under.size else 0
    window = np.arange(begin, end + 1)
    usable = window[distance[begin : end + 1] >= low * travel]
    if usable.size < 3:
        return float(max(usable[0] - 1 if usable.size else end - 1, 0))
    first = float(usable[0])
    # The rest the motion leaves: the frames under the low mark just before it. The onset is
    # not looked for before it, in a slow drift that left the low mark earlier.
    resting = np.flatnonzero(distance[: int(usable[0])] >= low * travel)
    rest_start = int(resting[-1]) + 1 if resting.size else 0
    rest_start = max(min(rest_start, int(usable[0]) - lead_in), 0)
    fitted = np.arange(rest_start, int(usable[-1]) + 1)
    t = fitted.astype(np.float64)
    y = distance[fitted]

    def from_rest(powers: tuple[int, ...]) -> Callable[[float], FloatArray]:
        def design(t0: float) -> FloatArray:
            d = np.maximum(t - t0, 0.0)
            return np.column_stack([d**k for k in powers])

        return design

    # The slower the start, the longer before the low mark it began.
    earliest = max(first - max(8.0, float(usable.size)), float(rest_start))
    candidates = np.linspace(earliest, first, round(20 * (first - earliest)) + 1)
    onset, cost = _best_origin(y, candidates, from_rest((2, 3)), (0,), first)
    jump, jump_cost = _best_origin(y, candidates, from_rest((1, 2, 3)), (0, 1), first)
    if jump_cost * abrupt_gain < cost:
        onset = jump
    return float(np.clip(onset, 0.0, float(end)))


def _along_path(joints: FloatArray, scale: float, index: int, reach: int = 3) -> FloatArray:
    """The hands' position relative to the torso, projected on their direction of travel at
    ``index``: a signal that peaks where the hands turn back.

    Near the top of a backswing the hands move mostly sideways, so their height alone changes
    little from frame to frame and its peak drowns in tracking noise; the hands arrive along
    their arc and leave back along it, so their position along that arc carries the whole
    motion. The direction is the one from the neighbouring frames' mean position to the hands
    at ``index``.
    """
    relative = (joints[:, WRISTS].mean(axis=1) - joints[:, TORSO].mean(axis=1)) / scale
    window = relative[max(index - reach, 0) : index + reach + 1]
    direction = relative[index] - window.mean(axis=0)
    norm = float(np.hypot(*direction))
    if norm < 1e-9:
        direction, norm = np.array([0.0, -1.0]), 1.0
    return np.asarray((relative - relative[index]) @ (direction / norm))


def _rest_around(speed: FloatArray, index: int, limit: float) -> tuple[int, int] | None:
    """The run of frames around ``index`` where ``speed`` stays under ``limit``, if any."""
    if speed[index] >= limit:
        return None
    slow = speed < limit
    start = index
    while start > 0 and slow[start - 1]:
        start -= 1
    end = index
    while end < speed.size - 1 and slow[end + 1]:
        end += 1
    return start, end


def _plateau_end(
    height: FloatArray, held: FloatArray, index: int, peak: int, within: float, frames: float
) -> int | None:
    """Where the hands leave a plateau of ``height`` around its top ``index`` (within
    ``within`` of it, ``frames`` long or more, no later than the downswing's ``peak``) that
    they cross: the frame on it where they (``held``, relative to the torso) are farthest from
    where they reached it, when that is more than a frame past ``index``. None without such a
    plateau, and for a smooth top, where the hands go out and back and are farthest at its
    apex."""
    plateau = _rest_around(height[index] - height[: peak + 1], index, within)
    if plateau is None or plateau[1] - plateau[0] < frames:
        return None
    start, end = plateau
    away = np.linalg.norm(held[start : end + 1] - held[start], axis=1)
    far = start + int(np.argmax(away))
    return far if far - index > 1 else None


def _rest_starts(still: NDArray[np.bool_], span: int) -> NDArray[np.intp]:
    """Frames that start ``span`` still frames in a row; none in a stretch shorter than that."""
    if still.size < span:
        return np.zeros(0, dtype=np.intp)
    run = np.convolve(still.astype(int), np.ones(span, dtype=int), mode="valid")
    return np.flatnonzero(run == span)


def _start_of_last_run(starts: NDArray[np.intp]) -> int:
    """The first of the last run of consecutive indices in ``starts`` (not empty)."""
    breaks = np.flatnonzero(np.diff(starts) > 1)
    return int(starts[breaks[-1] + 1]) if breaks.size else int(starts[0])


def _last_low_rest(
    still: NDArray[np.bool_], height: FloatArray, span: int, *, share: float = 0.5
) -> int:
    """Start of the last rest (``span`` still frames or more) with the hands in the lowest
    ``share`` of their range (the lower half by default), ended before an earlier swing's
    rise; 0 when the clip holds no such rest after another swing (the usual single swing from
    address)."""
    if np.ptp(height) <= 0:
        return 0
    low = height < height.min() + share * np.ptp(height)
    starts = _rest_starts(still, span)
    starts = starts[low[starts]]
    if starts.size == 0:
        return 0
    last = _start_of_last_run(starts)
    # Only a rest that follows a high point of an earlier swing starts a new swing.
    return last if height[:last].size and not low[:last].all() else 0


def detect_golf_events(
    joints: FloatArray,
    fps: float,
    *,
    motion: FloatArray | None = None,
    club_motion: FloatArray | None = None,
    repeated: NDArray[np.bool_] | None = None,
    lagged_motion: dict[int, FloatArray] | None = None,
    downswing: tuple[int, int] | None = None,
    hands_seen: NDArray[np.bool_] | None = None,
    slowed_share: float = 0.3,
    rest_speed: float = 0.03,
    pause_speed: float = 0.05,
    min_pause_s: float = 0.15,
    plateau_share: float = 0.03,
    first_share: float = 0.8,
    rest_s: float = 0.1,
    turn_window_s: float = 0.05,
    impact_window_s: float = 0.035,
    takeaway_share: float = 0.25,
    moving_change: float = 1e-4,
    smooth_window: int = 5,
    peak_slack: int = 2,
    top_search: float = 3.0,
    rise_share: float = 0.5,
    bottom_band: float = 0.02,
    bottom_reach: float = 0.2,
    early_share: float = 1 / 3,
    settle_delay: float = 0.5,
    min_settle_delay: int = 3,
    low_rest_share: float = 0.5,
) -> SwingEvents:
    """Address, top, impact and finish of a golf swing from the tracked joints.

    Parameters
    ----------
    joints : ndarray of shape (n_frames, 15, 2)
    fps : float
    motion : ndarray of shape (n_frames,), optional
        Share of changed pixels around the athlete per frame (:mod:`coach_core.motion`). Where
        it tells a different frame from the hands for the club leaving address, turning at the
        top or coming to rest in the finish, its frame is taken (:func:`club_events`).
    club_motion : ndarray of shape (n_frames,), optional
        The same, outside the body's box (:func:`coach_core.motion.club_motion`): where the
        club turns at the top.
    repeated : ndarray of shape (n_frames,), bool, optional
        Frames that repeat the one before (:func:`coach_core.motion.repeated_frames`); found
        from ``motion`` when not given.
    lagged_motion : dict of int to ndarray of shape (n_frames,), optional
        The change around the athlete from the frame that many frames before, per lag
        (:meth:`coach_core.motion.ChangeCounter.lagged_grids`): in slow motion, where the
        club leaves address too slowly to change a pixel from one frame to the next.
    downswing : (int, int), optional
        Rough frames of the top and of impact (:func:`find_swings`): the swing is timed there,
        whatever faster jolt of tracking lies elsewhere in the clip.
    hands_seen : ndarray of shape (n_frames,), bool, optional
        Frames whose wrists were measured, not filled in (tracking's ``undecidable``, thesis
        2.5): the hands' rest after the follow-through is looked for where they were seen.
        Hands lost in the follow-through and filled in from the frames around move little
        or not at all, which reads as a rest: on the sample clip they were filled in from 3
        frames after impact and stalled there for half a second, which put the finish 0.2 s
        after impact; seen again, they rose on into the finish, 1.4 s after impact in
        MediaPipe's joints.
    slowed_share : float
        Playback counts as slowed by repeated frames when at least this share of the frames in
        motion are copies; they are then dropped before timing.
    rest_speed : float
        Share of the peak hand speed under which the hands count as at rest.
    pause_speed, min_pause_s : float
        The hands rest at the top when they move slower than ``pause_speed`` times their peak
        speed for at least ``min_pause_s`` seconds; the top is then the end of that rest.
    plateau_share : float
        Without such a rest, the hands may still hold the top's height while they go on across
        the frame (down the line, they travel along the target line at the top). When their
        height stays within this share of its range of the top's for ``min_pause_s`` or
        longer, and they are farthest on that plateau from where they reached it more than a
        frame after its highest point, the top is there, where they stop going on and drop
        into the downswing, as at the end of a rest: their highest point on it is tracking
        noise (6 frames before the club turned, on a mirrored real clip). On a smooth top
        they go out and back, farthest at its apex, and the top stays where they turn.
    first_share : float
        Without ``downswing``, the downswing timed is the first whose hands move at least this
        share of the clip's fastest (in a clip of several swings, the first whole one rather
        than whichever is a little faster).
    rest_s : float
        The hands rest when they stay under ``rest_speed`` this long (two frames at least).
    turn_window_s, impact_window_s : float
        Half the window of the half-parabolas fitted at the top (two frames at least) and of
        the parabola fitted at impact (one frame at least).
    takeaway_share : float
        The takeaway has begun once the hands are this share of the way to the top; the rest
        at address is looked for before it.
    moving_change : float
        Frames whose ``motion`` exceeds this are in motion (for ``slowed_share``).
    smooth_window : int
        Window in frames of the zero-phase smoothing of the hands' path and height, on which
        the fastest motion, the top, impact and the rests are looked for.
    peak_slack : int
        With ``downswing``, the hands' fastest motion is looked for from the rough top to this
        many frames after the rough impact.
    top_search : float
        With ``downswing``, the top is looked for no earlier than this many of its downswings
        before the rough top.
    rise_share : float
        Impact is looked for between the hands' highest point and their rise into the
        follow-through: back above the top's height less this share of the hands' range
        before the downswing, once they have come down past it.
    bottom_band, bottom_reach : float
        Impact is the lowest hand point of that span up to ``bottom_reach`` of their descent
        (from their highest point to their first frame within ``bottom_band`` of their drop of
        the lowest) after that first frame (one frame at least). Real hands pass through the
        bottom of their arc quickly, within 2% of their drop of it for about a tenth of a
        downswing; tracked hands held at the bottom after impact (fits stuck in the bottom pose
        through a blurred follow-through) make a flat trough whose lowest frame can come
        0.3 of a descent late. A slow-motion trough is wider in frames, not in descents: the
        reach is a share of the descent, not a number of frames.
    early_share : float
        The hands' place at address is their median over this share of the frames before the
        top: the ``takeaway_share`` is measured from it, and the address too when no rest is
        found before the takeaway.
    settle_delay, min_settle_delay : float, int
        The hands' final rest is measured from their first still frame after the
        follow-through to ``settle_delay`` of the follow-through's length (impact to that
        frame) later, ``min_settle_delay`` frames at least, while the athlete still holds the
        finish (smoothing spreads motion, so that frame can come before the true rest).
    low_rest_share : float
        In a clip of several swings, a rest starts a later swing only with the hands in the
        lowest ``low_rest_share`` of their height range, after a high point of an earlier swing.

    Raises
    ------
    NoSwingError
        If the clip holds no swing (no clear top between address and a faster downswing).
    """
    j = check_joints(joints, "joints", 8)
    if fps <= 0:
        raise InvalidInputError(f"fps must be positive, got {fps}", field="fps")
    # Passed on whole where a part of the clip is timed on its own (floats and frame counts).
    tuning: dict[str, Any] = {
        "slowed_share": slowed_share, "rest_speed": rest_speed, "pause_speed": pause_speed,
        "min_pause_s": min_pause_s, "plateau_share": plateau_share, "first_share": first_share,
        "rest_s": rest_s,
        "turn_window_s": turn_window_s, "impact_window_s": impact_window_s,
        "takeaway_share": takeaway_share, "moving_change": moving_change,
        "smooth_window": smooth_window, "peak_slack": peak_slack, "top_search": top_search,
        "rise_share": rise_share, "bottom_band": bottom_band, "bottom_reach": bottom_reach,
        "early_share": early_share, "settle_delay": settle_delay,
        "min_settle_delay": min_settle_delay, "low_rest_share": low_rest_share,
    }  # fmt: skip
    if body_height(j) <= 1e-6:
        raise NoSwingError("no swing found: no athlete was seen", field="joints")
    seen = (
        np.asarray(hands_seen, dtype=bool)
        if hands_seen is not None and np.size(hands_seen) == j.shape[0]
        else None
    )
    repeats = np.zeros(j.shape[0], dtype=bool)
    if motion is not None and np.size(motion) == j.shape[0]:
        repeats = (
            repeated_frames(np.asarray(motion, dtype=np.float64))
            if repeated is None or np.size(repeated) != j.shape[0]
            else np.asarray(repeated, dtype=bool)
        )
        m = np.asarray(motion, dtype=np.float64)
        moving = m > moving_change
        if repeats.sum() >= slowed_share * max(int((moving | repeats).sum()), 1):
            # Playback slowed by repeating frames: the copies carry no time of their own, and
            # the hands' path stalls at each. The swing is timed on the frames that show
            # something new, at the rate they come at, and the events mapped back to the
            # clip's frames. A copy here and there (25 to 30 fps conversion) stays: dropping it
            # would move the events by the fraction of a frame the copy stood in for.
            kept = np.flatnonzero(~repeats)
            # The lagged changes count the clip's own frames, not the kept ones: left out.
            events = detect_golf_events(
                j[kept],
                fps * kept.size / j.shape[0],
                motion=np.asarray(motion)[kept],
                club_motion=None if club_motion is None else np.asarray(club_motion)[kept],
                repeated=np.zeros(kept.size, dtype=bool),
                downswing=None
                if downswing is None
                else (
                    int(np.searchsorted(kept, downswing[0])),
                    int(np.searchsorted(kept, downswing[1])),
                ),
                hands_seen=None if seen is None else seen[kept],
                **tuning,
            )
            index = np.arange(kept.size)

            def back(frame: float) -> float:
                return float(np.interp(frame, index, kept))

            pause = events.top_pause
            return SwingEvents(
                {name: back(frame) for name, frame in events.frames.items()},
                fps,
                top_pause=None if pause is None else (back(pause[0]), back(pause[1])),
            )
    hands = j[:, WRISTS].mean(axis=1)
    # The hands relative to the torso (for the top and the finish, a pose held) and relative
    # to the lower legs (for the takeaway: the hips and shoulders shift and settle while the
    # hands wait at the ball). Both move with a shaking camera, as the hands do.
    held = hands - j[:, TORSO].mean(axis=1)
    grounded = hands - j[:, GROUND].mean(axis=1)
    scale = body_height(j)
    raw_height = hand_height(j, centre="torso", window=1)
    height = smooth(raw_height, smooth_window)
    speed = np.linalg.norm(np.gradient(smooth(hands, smooth_window), axis=0), axis=1) / scale
    fastest = float(speed.max())
    if fastest <= 0:
        raise NoSwingError("no swing found: the hands never move fast", field="joints")
    # The first downswing nearly as fast as the fastest: in a clip of several swings the first
    # whole one, rather than whichever is a little faster (perhaps cut off by the clip's end).
    if downswing is not None:
        rough_top, rough_impact = downswing
        peak = rough_top + int(np.argmax(speed[rough_top : rough_impact + peak_slack + 1]))
        fastest = float(speed[peak])
    else:
        fast = np.flatnonzero(speed >= first_share * fastest)
        runs = np.split(fast, np.flatnonzero(np.diff(fast) > 1) + 1)
        peak = int(runs[0][np.argmax(speed[runs[0]])])
    if peak < 3:
        raise NoSwingError("no swing found: the hands never move fast", field="joints")
    still = speed < rest_speed * fastest
    span = max(round(rest_s * fps), 2)
    origin = _last_low_rest(still[: peak + 1], height[: peak + 1], span, share=low_rest_share)
    if origin > 0:
        # A clip of several swings: this one, from the rest at address before it (an earlier
        # swing's top may be higher than this one's).
        events = detect_golf_events(
            j[origin:],
            fps,
            motion=None if motion is None else motion[origin:],
            club_motion=None if club_motion is None else club_motion[origin:],
            repeated=None if repeated is None else np.asarray(repeated)[origin:],
            lagged_motion=None
            if lagged_motion is None
            else {lag: np.asarray(m)[origin:] for lag, m in lagged_motion.items()},
            downswing=None
            if downswing is None
            else (max(downswing[0] - origin, 0), max(downswing[1] - origin, 1)),
            hands_seen=None if seen is None else seen[origin:],
            **tuning,
        )
        pause = events.top_pause
        return SwingEvents(
            {name: frame + origin for name, frame in events.frames.items()},
            fps,
            top_pause=None if pause is None else (pause[0] + origin, pause[1] + origin),
        )
    # The top: highest hands before the fastest motion (the downswing), near the rough top
    # when there is one.
    before = height[: peak + 1]
    since = 0
    if downswing is not None:
        searched = top_search * (downswing[1] - downswing[0])
        since = max(int(np.floor(downswing[0] - searched)), 0)
    top_index = since + int(np.argmax(before[since:]))
    if top_index < 2:
        raise NoSwingError("no swing found: no backswing before the downswing", field="joints")
    half_window = max(1, round(impact_window_s * fps))
    turn_window = max(2, round(turn_window_s * fps))
    top = turning_point(_along_path(j, scale, top_index), top_index, turn_window)
    # A rest at the top (common in slowed playback): the hands are highest all through it, and
    # the downswing starts as they leave it, which is where the top is put.
    # One-frame blips of tracking noise do not break a rest.
    steady = median_filter(speed, size=3, mode="nearest")
    pause = _rest_around(steady, top_index, pause_speed * speed[peak])
    top_pause = None
    if pause is not None and (pause[1] - pause[0]) / fps >= min_pause_s:
        top_pause = (float(pause[0]), float(pause[1]))
        top = float(pause[1])
    else:
        # The hands hold the top's height while still moving: no rest (top_pause stays None),
        # but the downswing starts where they leave that height too.
        end = _plateau_end(
            height, held, top_index, peak, plateau_share * float(np.ptp(before)),
            min_pause_s * fps,
        )  # fmt: skip
        if end is not None:
            top = float(end)
    # Impact: the lowest hands between the top and the hands' rise into the follow-through,
    # soon after they first reach that low.
    halfway = height[top_index] - rise_share * np.ptp(before)
    below = np.flatnonzero(height[peak:] < halfway)
    low_start = peak + (int(below[0]) if below.size else 0)
    above = np.flatnonzero(height[low_start:] >= halfway)
    rise = low_start + (int(above[0]) if above.size else int(height.size - 1 - low_start))
    rise = min(max(rise, low_start + 1), height.size - 1)
    down = height[top_index : rise + 1]
    lowest = float(down.min())
    arrived = int(np.argmax(down <= lowest + bottom_band * (height[top_index] - lowest)))
    bottom_end = arrived + max(1, int(np.floor(bottom_reach * arrived)))
    impact_index = top_index + int(np.argmin(down[: bottom_end + 1]))
    impact = _parabola_peak(raw_height, impact_index, half_window)
    # The hands at rest after the swing: the first still stretch (a tenth of a second) once they
    # have risen into the follow-through, or the stillest frame, in a clip that stops first.
    settled = np.zeros(0, dtype=np.intp)
    if seen is not None:
        # Where the hands were seen still, not where they were filled in unmoving.
        settled = _rest_starts((still & seen)[rise:], span)
    if not settled.size:
        settled = _rest_starts(still[rise:], span)
    rest_index = rise + (int(settled[0]) if settled.size else int(np.argmin(speed[rise:])))
    # Address: the hands leave their last rest before the takeaway (a forward press or a
    # waggle before it moves them to another rest, from which the takeaway starts). Rests once
    # the hands are a quarter of the way to the top (a pause at the top) do not count.
    early_frames = max(int(early_share * top_index), 1)
    early = np.median(hands[:early_frames], axis=0)
    gone = np.linalg.norm(hands[: top_index + 1] - early, axis=1)
    reach = float(np.linalg.norm(hands[top_index] - early))
    rising = np.flatnonzero(gone > takeaway_share * reach)
    takeaway_by = int(rising[0]) if rising.size else top_index
    # A clip that starts with the hands already on their way has no rest before the takeaway.
    rests = _rest_starts(still[:takeaway_by], span)
    # The takeaway is timed on the hands relative to the lower legs (grounded): relative to
    # the torso, a sway of the body before it (a hundredth of its height) read as the hands
    # leaving, a frame or more early.
    if rests.size:
        first = _start_of_last_run(rests)
        start = np.median(grounded[first : int(rests[-1]) + span], axis=0)
    else:
        start = np.median(grounded[:early_frames], axis=0)
    travel = float(np.linalg.norm(grounded[top_index] - start))
    away = np.linalg.norm(grounded[: top_index + 1] - start, axis=1)
    address = _onset(away, travel)
    # Finish: mirror image of the address, from the final rest position backwards. The still
    # frame found above can precede the true rest (smoothing spreads motion), so the search
    # starts a little later, while the athlete still holds the finish.
    delay = max(min_settle_delay, int(np.floor(settle_delay * (rest_index - impact_index))))
    hold_end = min(j.shape[0] - 1, rest_index + delay)
    final = np.median(held[rest_index : hold_end + 1], axis=0)
    tail = np.linalg.norm(held[impact_index : hold_end + 1][::-1] - final, axis=1)
    follow_travel = float(np.linalg.norm(held[impact_index] - final))
    finish = hold_end - _onset(tail, follow_travel)
    frames = {"address": address, "top": top, "impact": impact, "finish": float(finish)}
    if motion is not None and np.size(motion) == j.shape[0]:
        club = None
        if club_motion is not None and np.size(club_motion) == j.shape[0]:
            club = _bridge(np.asarray(club_motion, dtype=np.float64), repeats)
        picture = _bridge(np.asarray(motion, dtype=np.float64), repeats)
        lagged = {lag: m for lag, m in (lagged_motion or {}).items() if np.size(m) == j.shape[0]}
        frames = club_events(picture, frames, fps, club=club, hands=height, lagged=lagged)
    return SwingEvents(frames, fps, top_pause=top_pause)


def _bridge(values: FloatArray, gaps: NDArray[np.bool_]) -> FloatArray:
    """``values`` with the entries at ``gaps`` interpolated from the others (the change at a
    repeated frame is no stop of the athlete)."""
    if not gaps.any() or gaps.all():
        return values
    index = np.arange(values.size)
    out = values.copy()
    out[gaps] = np.interp(index[gaps], index[~gaps], values[~gaps])
    return out


def _plateau_middle(
    values: FloatArray, index: int, level: float, allowed: NDArray[np.bool_] | None = None
) -> float:
    """Middle of the run of ``values`` at or under ``level`` around ``index``, within the
    ``allowed`` frames (all by default); at a single low frame, the vertex of the parabola
    through it and its neighbours (when they are allowed too, else the frame itself)."""
    ok = np.ones(values.size, dtype=bool) if allowed is None else allowed
    start = end = index
    while start > 0 and ok[start - 1] and values[start - 1] <= level:
        start -= 1
    while end < values.size - 1 and ok[end + 1] and values[end + 1] <= level:
        end += 1
    if end > start:
        return 0.5 * (start + end)
    if not ok[max(index - 1, 0) : index + 2].all():
        return float(index)
    return _parabola_peak(values, index)


def _picture_address(
    motion: FloatArray,
    address: float,
    top: float,
    downswing: float,
    *,
    earliest: int,
    rest_percentile: float,
    start_share: float,
    quiet_window: float,
    min_quiet: int,
    flicker_percentile: float,
    clean: float,
    agree: float,
    address_reach: float,
) -> float | None:
    """Where ``motion`` sees the club leave address (parameters as :func:`club_events`), or
    None where it does not tell."""
    calm = median_filter(motion, size=3, mode="nearest")
    backswing = float(np.median(motion[int(address) : int(top) + 1]))
    start = round(address)
    rest = float(np.percentile(motion[earliest : start + 1], rest_percentile))
    moving = rest + start_share * (backswing - rest)
    if not (backswing > rest and calm[start] > moving):
        return None
    # Back from the hands' onset, through the club's motion, to the rest it left.
    first = start
    while first > earliest and calm[first - 1] > moving:
        first -= 1
    onset = first - 0.5
    # Only a still picture can tell when the club starts: a shaking camera, a waggle or
    # flickering light just before leave the hands' own onset.
    quiet_frames = max(min_quiet, round(quiet_window * downswing))
    quiet = motion[max(first - quiet_frames, earliest) : first]
    at_rest = quiet.size >= 2 and (
        float(np.percentile(quiet, flicker_percentile)) - rest < clean * (backswing - rest)
    )
    # The club head leaves before the hands visibly do, never after them.
    earlier = address - onset
    # The hands leave within the first ``address_reach`` of the club's backswing (from its start
    # to the top): at the default, the start lies less than the hands' own backswing before
    # their onset (half of theirs was too short a reach where they were tracked leaving late).
    bound = address_reach * (top - onset)
    if at_rest and first > earliest and agree * downswing < earlier < bound:
        return float(onset)
    return None


def club_events(
    motion: FloatArray,
    frames: dict[str, float],
    fps: float,
    *,
    club: FloatArray | None = None,
    hands: FloatArray | None = None,
    lagged: dict[int, FloatArray] | None = None,
    lag_share: float = 0.125,
    top_high: float = 0.3,
    top_lag: float = 0.5,
    top_agree: tuple[float, float] = (0.05, 0.15),
    finish_late: float = 1.0,
    finish_within: float = 1.0,
    late_hold: float = 1.5,
    min_late_hold: int = 8,
    agree: float = 0.3,
    clean: float = 0.03,
    start_share: float = 0.04,
    settle_share: float = 0.05,
    top_reach: float = 0.5,
    clear_low: float = 0.75,
    valley: float = 0.5,
    low_band: float = 0.05,
    address_window_s: float = 1.0,
    rest_percentile: float = 10.0,
    quiet_window: float = 0.5,
    min_quiet: int = 3,
    flicker_percentile: float = 80.0,
    address_reach: float = 0.5,
    hold_window: float = 0.5,
    min_hold: int = 4,
    hold_band: float = 2.0,
) -> dict[str, float]:
    """Address, top and finish moved to where the picture says the club moves, turns, stops.

    The hands are a poor clock for the club: it leaves address before they visibly move, keeps
    turning at the top after they have, and settles with them only roughly. ``motion`` (share of
    changed pixels around the athlete per frame) is at the still scene's level at address,
    lowest at the top where the club reverses, and back at rest once the finish is held.

    - top: the lowest ``club`` (the change outside the body's box, where the club is at the
      top; ``motion`` without it) within ``top_reach`` of a downswing of the hands' turn, on
      either side, on frames where the ``hands`` (their height, when given) are high: within
      ``top_high`` of their rise from address below the top before their turn (the club turns
      with the hands up; earlier in the backswing the club can pass inside the body's box,
      where no change outside it is counted), within ``top_lag`` after it (the club lags the
      hands: it goes on turning as they start down, and hands hidden behind the head at the
      top are tracked early and low): the middle of the run of frames within ``low_band`` of
      the way from that low to the backswing's level (to the valley's lower side, where only
      the valley makes it clear, below), or a parabola's vertex at a single low frame;
    - address: the first frame of the last climb from the rest level (the rest's
      ``rest_percentile``, its lowest decile by default, plus ``start_share`` of the way to the
      backswing's median), less half a frame (the onset lies between it and the frame
      before), looked for within ``address_window_s`` seconds before the hands' takeaway,
      when the rest just before it (``quiet_window`` of a downswing, ``min_quiet`` frames at
      least) is still: its flicker (its ``flicker_percentile`` over the rest level) under
      ``clean`` times the backswing's level;
    - finish: the first frame after the follow-through's peak that is back within
      ``settle_share`` of the way from the final rest level (the ``rest_percentile`` of the
      picture after impact) to that peak, less half a frame, when the picture stays that
      still for ``hold_window`` of a downswing after it (``min_hold`` frames at least): within
      ``hold_band`` times that band above the rest level.

    ``motion[k]`` is the change from frame ``k - 1`` to ``k``, so it stands for the instant half a
    frame before ``k``.

    Each replaces the hands' time only by a margin measured in the downswing's length (about 8
    frames at 30 fps), so that the margins hold at any frame rate and playback speed. Elsewhere,
    the hands' sub-frame time is kept.

    - Top: taken when the picture's low is clear, and is more than the upper ``top_agree`` away
      from the hands' turn, on either side.
      - Clear means under ``clear_low`` times the backswing's level, or a valley: some change,
        under ``valley`` times the most on each side of it within the window. The valley counts
        where the backswing's level says little: down the line, the club hides in the body's
        box for most of the backswing.
      - Within the lower ``top_agree``, the hands' turn is kept; between the two shares, the top
        moves from the one to the other in proportion.
      - Why the picture wins: the top is where the club reverses, which the picture sees and
        the hands only suggest. The club lags the hands, and tracked hands can turn late where
        the torso moves at the transition. Near the hands' own turn, their sub-frame time is
        the finer clock.
      - Why a blend: it keeps the top continuous in the evidence. A hard switch jumps by the
        whole disagreement when one frame's change tips it, as the same swing slowed down or
        encoded again can (the slowed pair of ``bench/real_clips.py``).
    - Address: taken when it comes more than ``agree`` before the hands' onset (the club head
      leaves first), with the hands' onset within the first ``address_reach`` of the backswing
      from it (its start to the hands' top).
      - At the default, that start lies less than the hands' own backswing before their
        onset. Half of theirs was too short a reach for hands tracked late.
      - In slow motion, where ``motion`` does not see the club leave, the same is done on the
        change over a few frames, ``lagged``, taking the earliest that any lag up to
        ``lag_share`` of the club's downswing sees (from the top found above). That is no lag
        at 30 fps in real time, 2 at 60 fps, and up to 8 in 8x slow motion at 50 fps.
      - Each lag's start is put half a frame before the first frame it sees change, as the
        frame-to-frame one's is. It leans late by up to the lag when the club starts faster
        than it creeps.
    - Finish: taken when it comes before the hands settle. The held pose is reached before the
      hands come to rest: they drift on as the athlete relaxes, and tracked hands settle slowly.
      - It is also taken up to ``finish_late`` after the hands settle (the club still moving
        once the hands have stopped), when the picture then stays that still for ``late_hold``
        of a downswing (``min_late_hold`` frames at least), or up to the clip's end.
      - Where the two agree within ``finish_within`` frames (the picture's own resolution),
        the hands' time is kept.
    """
    keep, take = top_agree
    if not 0 <= keep <= take:
        raise InvalidInputError(
            f"top_agree must be two shares of the downswing, the first not above the second, "
            f"got {top_agree}",
            field="top_agree",
        )
    out = dict(frames)
    n = motion.size
    address, top, impact = frames["address"], frames["top"], frames["impact"]
    if not (0 <= address < top < impact < n):
        return out
    downswing = impact - top
    calm = median_filter(motion, size=3, mode="nearest")
    # Top.
    # Within half a downswing of the hands' turn, on either side.
    lo = int(np.floor(top - max(1.0, top_reach * downswing)))
    hi = int(np.ceil(top + top_reach * downswing))
    lo, hi = max(lo, 0), min(hi, n - 1)
    turning = motion if club is None else club
    club_backswing = float(np.median(turning[int(address) : int(top) + 1]))
    candidates = np.asarray(turning, dtype=np.float64).copy()
    if hands is not None and np.size(hands) == n:
        peak = float(hands[round(top)])
        rise = peak - float(hands[round(address)])
        if rise > 0:
            drop = (peak - np.asarray(hands, dtype=np.float64)) / rise
            past_turn = np.arange(n) > top
            candidates[np.where(past_turn, drop > top_lag, drop > top_high)] = np.inf
    if hi - lo >= 2 and np.isfinite(candidates[lo : hi + 1]).any():
        low_index = lo + int(np.argmin(candidates[lo : hi + 1]))
        lowest = float(candidates[low_index])
        # A reversal is a valley: the club slows into the turn and speeds away from it. Where
        # the backswing's level says little (the club hidden in the body's box for most of a
        # down-the-line backswing, or creeping away from address), the valley's own sides
        # (the most change on each side of the low, within the window) tell a clear low: one
        # of change seen, as a run of none there is as likely the club hidden again (behind
        # the head) as still.
        before = float(turning[lo:low_index].max()) if low_index > lo else 0.0
        after = float(turning[low_index + 1 : hi + 1].max()) if low_index < hi else 0.0
        sides = min(before, after)
        below_backswing = lowest < clear_low * club_backswing
        if below_backswing or 0 < lowest < valley * sides:
            # ``motion[k]`` is the change from frame k - 1 to k, centred half a frame before k;
            # but the hands and club arrive at the top slowly and leave fast, which puts the
            # least change on the slow side, about as much earlier: the two cancel (within 0.6
            # frames on synthetic swings whose club turns with the hands).
            high = club_backswing if below_backswing else sides
            level = lowest + low_band * (high - lowest)
            turn = _plateau_middle(turning, low_index, level, np.isfinite(candidates))
            # Near the hands' own sub-frame turn the picture is the coarser clock (its change
            # is counted per frame): it is taken where the two disagree by more than that,
            # and in part where they disagree by a little less.
            gap = abs(turn - top) / downswing
            weight = float(np.clip((gap - keep) / max(take - keep, 1e-9), 0.0, 1.0))
            out["top"] = top + weight * (turn - top)
    # Address: where the change frame to frame, or over a few frames in slow motion, sees the
    # club leave; the earliest, as each lag sees a slow start only once it has changed pixels.
    # How slow the playback is, the lags it needs, is told by the club's downswing: where the
    # hands held still at the top after the club had turned (a long pause in slow motion),
    # theirs is the shorter.
    club_downswing = impact - out["top"]
    pictures = [motion] + [
        np.asarray(values, dtype=np.float64)
        for lag, values in sorted((lagged or {}).items())
        if lag <= lag_share * club_downswing
    ]
    leaving = functools.partial(
        _picture_address, address=address, top=top, downswing=downswing,
        earliest=max(round(address) - round(address_window_s * fps), 0),
        rest_percentile=rest_percentile, start_share=start_share, quiet_window=quiet_window,
        min_quiet=min_quiet, flicker_percentile=flicker_percentile, clean=clean, agree=agree,
        address_reach=address_reach,
    )  # fmt: skip
    seen = [onset for onset in map(leaving, pictures) if onset is not None]
    if seen:
        out["address"] = min(seen)
    # Finish.
    after = calm[int(impact) :]
    if after.size > 3:
        peak_at = int(np.argmax(after))
        peak = float(after[peak_at])
        settled = float(np.percentile(after, rest_percentile))
        level = settled + settle_share * (peak - settled)
        still = np.flatnonzero(after[peak_at:] <= level)
        if still.size and peak > settled:
            settle = int(impact) + peak_at + int(still[0])
            held_level = settled + hold_band * (level - settled)

            def still_for(frames: int) -> bool:
                """The picture stays quiet for ``frames`` from the settle, or to the clip's end."""
                return float(motion[settle : settle + frames].max()) <= held_level

            finish = settle - 0.5
            # Held still, as a finish is: not a lull in a camera's zoom or pan, or in a shake.
            steady = still_for(max(min_hold, round(hold_window * downswing)))
            # The held pose is reached before the hands come to rest (they drift on as the
            # athlete relaxes); a club still drooping or wrapping round the body once the hands
            # have stopped settles after them, within a downswing or so. That later stop is
            # taken only on longer evidence, a picture held still for ``late_hold`` downswings
            # (``min_late_hold`` frames at least) or to the clip's end, where clips of a held
            # finish stop: a lull in a shaking camera's noise is shorter.
            late = finish - frames["finish"]
            settled_late = still_for(max(min_late_hold, round(late_hold * downswing)))
            if (
                steady
                and abs(late) > finish_within
                and (late < 0 or (settled_late and late <= finish_late * downswing))
            ):
                out["finish"] = finish
    return out


def transfer_events(
    reference_events: dict[str, float], alignment: Alignment, fps: float
) -> SwingEvents:
    """Events marked on the reference (reference frames), carried to the trial's timeline."""
    frames = {name: alignment.to_trial_time(frame) for name, frame in reference_events.items()}
    return SwingEvents(frames, fps, method="transferred")


@dataclass(frozen=True)
class ViewEstimate:
    """Camera view and handedness, with a confidence in [0, 1] each.

    view: "face-on", "down-the-line" or "other"; handed: "right" or "left".
    """

    view: str
    view_confidence: float
    handed: str
    handed_confidence: float
    shoulder_width: float


def detect_view(
    joints: FloatArray,
    events: SwingEvents,
    *,
    hands_ahead_dtl: float = 0.12,
    narrow: float = 0.1,
    wide_shoulders: float = 0.15,
    wide_stance: float = 0.12,
    wide_stance_alone: float = 0.25,
    ramp: float = 0.04,
    face_on_ramp: float = 1.25,
    handed_ramp: float = 0.1,
    address_s: float = 0.3,
) -> ViewEstimate:
    """Which side the camera films from, and which hand leads.

    Face-on, both shoulders and both feet show apart at address and the hands hang in front of
    the body; down the line, the hands hang ahead of it, towards the ball, and the near
    shoulder and foot hide the far ones (less so from an oblique camera). Face-on,
    the hands of a right-handed golfer go to the viewer's left in the backswing; down the line
    (camera behind the hands), a right-handed golfer faces the viewer's right, leaning the head
    towards the ball.

    Measured in body heights over the address (the last ``address_s`` seconds up to the
    takeaway): down the line when the hands hang more than ``hands_ahead_dtl`` ahead of the
    pelvis, or when the shoulders and the feet both lie less than ``narrow`` apart; face-on
    when the shoulders lie more than ``wide_shoulders`` and the feet more than
    ``wide_stance`` apart, or the feet alone more than ``wide_stance_alone`` (down the line the
    feet line up with the camera: feet that far apart face it, where shoulders turned at
    address, or tracked narrow, may not show); else "other". The confidence grows from 0 at a
    threshold to 1 ``ramp`` beyond it (``face_on_ramp`` times as far for face-on, a quarter
    more by default). The handedness's confidence grows from 0 to 1 as the head's lean
    towards the ball (down the line) or the hands' sideways travel to the top (face-on)
    reaches ``handed_ramp``.
    """
    j = check_joints(joints)
    at = round(np.clip(events.frames["address"], 0, j.shape[0] - 1))
    top = round(np.clip(events.frames["top"], 0, j.shape[0] - 1))
    scale = body_height(j)
    # Measured over the address, not on one frame.
    before = slice(max(at - round(address_s * events.fps), 0), at + 1)

    def spread(right: str, left: str) -> float:
        return float(np.median(np.abs(j[before, J[right], 0] - j[before, J[left], 0]))) / scale

    width = spread("right_shoulder", "left_shoulder")
    stance = spread("right_ankle", "left_ankle")
    # Down the line the hands hang ahead of the body, towards the ball, a fifth of the body's
    # height from the pelvis; face-on they hang in front of it. This holds in an oblique
    # down-the-line view too, where the shoulders and feet already show apart.
    hands_ahead = (
        float(
            np.median(np.abs(j[before][:, WRISTS].mean(axis=1)[:, 0] - j[before, J["pelvis"], 0]))
        )
        / scale
    )
    if hands_ahead > hands_ahead_dtl or (width < narrow and stance < narrow):
        view = "down-the-line"
        view_conf = float(
            max(
                min((hands_ahead - hands_ahead_dtl) / ramp, 1.0),
                min((narrow - width) / ramp, (narrow - stance) / ramp, 1.0),
            )
        )
    elif (width > wide_shoulders and stance > wide_stance) or stance > wide_stance_alone:
        view = "face-on"
        wider = face_on_ramp * ramp
        both = min((width - wide_shoulders) / wider, (stance - wide_stance) / wider)
        view_conf = float(
            min(
                max(both, (stance - wide_stance_alone) / wider),
                (hands_ahead_dtl - hands_ahead) / ramp,
                1.0,
            )
        )
    else:
        view, view_conf = "other", 0.5
    if view == "down-the-line":
        lean = (j[at, J["head"], 0] - j[at, J["pelvis"], 0]) / scale
        handed = "right" if lean > 0 else "left"
        handed_conf = float(min(abs(lean) / handed_ramp, 1.0))
    else:
        hands_at = j[at, WRISTS].mean(axis=0)
        hands_top = j[top, WRISTS].mean(axis=0)
        sideways = (hands_top[0] - hands_at[0]) / scale
        handed = "right" if sideways < 0 else "left"
        handed_conf = float(min(abs(sideways) / handed_ramp, 1.0))
    return ViewEstimate(view, view_conf, handed, handed_conf, float(width))


@dataclass(frozen=True)
class Swing:
    """One full swing found in a clip.

    Attributes
    ----------
    start, end : int
        The frames it spans, half-open: from the rest before its takeaway to the rest after its
        finish (or the clip's ends).
    top, impact : int
        Frames of the hands' highest point and of their lowest point after it (rough; the
        events of the analysed swing are timed by :func:`detect_golf_events`).
    speed : float
        Mean speed at which the hands come down from the top to impact, body heights per
        second.
    """

    start: int
    end: int
    top: int
    impact: int
    speed: float


def find_swings(
    joints: FloatArray,
    fps: float,
    *,
    min_rise: float = 0.2,
    relative_rise: float = 0.5,
    faster: float = 0.4,
    relative_speed: float = 0.3,
    min_drop: float = 0.45,
    rest_band: float = 0.1,
    follow_rise: float = 0.3,
    follow_span: int = 3,
    follow_slack: int = 2,
    leave_share: float = 0.1,
    smooth_window: int = 5,
) -> list[Swing]:
    """Every full swing in a clip, in order: waggles, half swings and the relaxing after a
    finish are not swings.

    A full swing lifts the hands from low to high and brings them back down faster than they
    went up: a peak of the hands' height (relative to the torso, in body heights) that rises at
    least ``min_rise`` above the low point before it, and at least ``relative_rise`` times the
    clip's largest such rise, from which the hands come down at least ``min_drop`` times as far
    (0.45 leaves room for a bottom that tracking misses: where the frames at impact of a real
    broadcast clip were not tracked, the hands filled in across them came down 0.49 times as far
    as they rose), at least ``faster`` times as fast on average as they rose (a 3:1 tempo comes
    down three times as fast; the default leaves room for a top that tracking smears: on a
    hand-held clip whose silhouettes are poor, the tracked hands peak early and come down in a
    straight line, at 0.49 times the speed they rose, while the hands lowered from a finish came
    down at 0.33 at most on the real clips), and rise again into a follow-through (by
    ``follow_rise`` of the rise, within ``follow_span`` downswings). The rise is timed from the
    last frame within ``rest_band`` of it above the low point (a rest at address is flat). Its
    downswing is at least ``relative_speed`` times as fast on average as the clip's fastest (a
    slow-motion replay at up to about 3x is still listed; the hands lowered from a finish at the
    clip's end are not a swing). The finish also lifts the hands, but they come down from it
    slowly, if at all, and stay down. Where they drop from it fast (a cut to a replay of the
    swing), the finish is still no swing: its rise starts at the swing's impact (within
    ``follow_slack`` frames), where a swing's rise starts at an address; and the swing's part of
    the clip ends where the hands leave the finish (by ``leave_share`` of that drop), so that
    its events are not timed across the cut.

    Parameters
    ----------
    joints : ndarray of shape (n_frames, 15, 2)
    fps : float
        Frames per second (the speeds are per second; the criteria are ratios).
    smooth_window : int
        Window in frames of the zero-phase smoothing of the hands' height.

    Returns
    -------
    list of Swing
        Empty when the clip holds no full swing.
    """
    j = check_joints(joints, "joints", 8)
    n = j.shape[0]
    if body_height(j) <= 1e-6:
        return []  # no athlete seen: nothing was measured, every joint stands in one place
    height = hand_height(j, centre="torso", window=smooth_window)
    peaks = [i for i in range(1, n - 1) if height[i] >= height[i - 1] and height[i] > height[i + 1]]
    by_impact: dict[int, tuple[int, int, float, float, int]] = {}
    lowest = float(height.min())
    for top in peaks:
        if height[top] - lowest < min_rise:
            continue  # jitter at address: no low point lies far enough below it
        # The low points on either side: where the hands stop going down, away from the top.
        low = _trough(height, top, -1)
        rise = float(height[top] - height[low])
        impact = _trough(height, top, 1)
        drop = float(height[top] - height[impact])
        if rise < min_rise or drop < min_drop * rise or impact <= top:
            continue
        # Where the rise starts: the last frame near the low point (a rest at address is flat).
        near_low = np.flatnonzero(height[low : top + 1] <= height[low] + rest_band * rise)
        start = low + int(near_low[-1])
        up = rise / max(top - start, 1)
        down = drop / (impact - top)
        if down < faster * up:
            continue
        # And a follow-through lifts the hands again (unless the clip ends first); the hands
        # lowered after a finish stay low.
        after = height[impact : impact + follow_span * (impact - top) + 2]
        within = impact + follow_span * (impact - top) + 2 < n
        if within and after.max() - height[impact] < follow_rise * rise:
            continue
        # Jitter on a slow rise makes several peaks before one downswing: the highest counts.
        if impact not in by_impact or by_impact[impact][2] < rise:
            by_impact[impact] = (start, top, rise, down * fps, low)
    # A peak whose rise starts at another's impact is that swing's finish, not a swing of its
    # own, however fast the hands then drop from it (a cut to a replay of the swing, the club
    # let fall): a swing rises from an address. Dropped as fast as a swing comes down, the
    # hands end that swing's part of the clip as they leave the finish (by ``leave_share`` of
    # the drop); lowered slowly, they are the end of its finish.
    finished: dict[int, tuple[int, float]] = {}
    for impact, (_start, top, _rise, speed, low) in list(by_impact.items()):
        earlier = [i for i in by_impact if i != impact and abs(i - low) <= follow_slack]
        if earlier:
            del by_impact[impact]
            level = height[top] - leave_share * (height[top] - height[impact])
            leave = top + int(np.argmax(height[top : impact + 1] < level))
            finished[min(earlier)] = (leave, speed)
    if not by_impact:
        return []
    largest = max(c[2] for c in by_impact.values())
    fastest = max(c[3] for c in by_impact.values())
    # Lowering the hands from a held finish, or walking off, is a slow descent from high: a
    # downswing is at least ``relative_speed`` times as fast as the clip's fastest.
    kept = sorted(
        (start, top, impact, speed)
        for impact, (start, top, rise, speed, _low) in by_impact.items()
        if rise >= relative_rise * largest and speed >= relative_speed * fastest
    )
    swings: list[Swing] = []
    for k, (_start, top, impact, speed) in enumerate(kept):
        begin = 0 if k == 0 else swings[-1].end
        end = n if k + 1 == len(kept) else max(impact + 1, (impact + kept[k + 1][0]) // 2)
        leave, drop_speed = finished.get(impact, (n, 0.0))
        if drop_speed >= relative_speed * fastest:
            end = min(end, max(leave, impact + 1))
        swings.append(Swing(begin, end, top, impact, speed))
    return swings


def _trough(
    values: FloatArray, index: int, step: int, share: float = 0.5, floor: float = 0.05
) -> int:
    """The lowest point reached going from the peak at ``index`` in direction ``step`` (+1 or
    -1) before the values climb back by ``share`` of the peak's height above the clip's lowest
    value, and by ``floor`` at least: jitter on a slow stretch, or a tracking glitch near the
    top, climbs back by a little; the next swing, or the follow-through, by much more."""
    climb = max(share * float(values[index] - values.min()), floor)
    low = k = index
    while 0 <= k + step < values.size:
        k += step
        if values[k] < values[low]:
            low = k
        elif values[k] - values[low] > climb:
            break
    return low


def main_swing(swings: list[Swing], share: float = 0.8) -> Swing:
    """The swing to analyse: the first whose downswing is nearly as fast as the fastest (a
    practice swing before it is slower; a slowed replay after it is too)."""
    fastest = max(s.speed for s in swings)
    return next(s for s in swings if s.speed >= share * fastest)
