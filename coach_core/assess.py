"""A whole trial assessed: events and tempo, view, pace curves, backswing metrics, similarity."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .backswing import Metric, backswing_metrics, pose_at
from .body import WRISTS, check_joints
from .errors import InvalidInputError, NoSwingError
from .events import (
    Swing,
    SwingEvents,
    ViewEstimate,
    detect_golf_events,
    detect_view,
    find_swings,
    main_swing,
    transfer_events,
)
from .pace import Alignment, align, hand_height, keyframe_progress, phase_speeds
from .similarity import (
    Comparison,
    compare_to_references,
    explain_difference,
    likeness,
    motion_signature,
    shape_vector,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Motion:
    """Joints of one trial with what tracking says about them.

    ``confidence`` defaults to ones; ``keyframe`` (reference frame per trial frame, -1 none) and
    ``reference_frames`` enable the key-frame pace curve; ``events`` are marks in this motion's
    own frames (a coach's marks on a reference); ``times`` (seconds per frame, from a
    variable-rate video's timestamps), ``motion`` and ``club_motion`` (changed pixels around
    the athlete per frame, and outside the body's box), ``lagged_motion`` (the change around
    the athlete over a few frames, per lag) and ``repeated`` (frames that repeat the one
    before: :mod:`coach_core.motion`) come with a tracked video.
    """

    joints: FloatArray
    fps: float
    confidence: FloatArray | None = None
    keyframe: NDArray[np.intp] | None = None
    reference_frames: int | None = None
    events: dict[str, float] = field(default_factory=dict)
    times: FloatArray | None = None
    motion: FloatArray | None = None
    club_motion: FloatArray | None = None
    repeated: NDArray[np.bool_] | None = None
    lagged_motion: dict[int, FloatArray] | None = None


@dataclass(frozen=True)
class Assessment:
    events: SwingEvents
    view: ViewEstimate
    metrics: dict[str, Metric]
    #: Per frame, the hands above the body's centre (body heights); NaN where no joint was
    #: measured.
    hand_height: FloatArray
    keyframe_progress: FloatArray | None
    reference: str | None
    alignment: Alignment | None
    reference_hand_height: FloatArray | None
    phase_speed: dict[str, float]
    view_mismatch: str | None
    similarity: Comparison | None
    top_similarity: Comparison | None
    swings: tuple[Swing, ...] = ()
    warnings: tuple[str, ...] = ()
    #: The same measures on the primary reference, for a coach to read beside the trial's.
    reference_metrics: dict[str, Metric] = field(default_factory=dict)

    def document(self) -> dict[str, Any]:
        """A JSON-ready summary (curves as lists, rounded)."""

        def r(x: float | None, digits: int = 4) -> float | None:
            return None if x is None or not np.isfinite(x) else round(float(x), digits)

        def comparison(c: Comparison | None) -> dict[str, Any] | None:
            if c is None:
                return None
            return {
                "measure": c.measure,
                "ranking": [
                    {"reference": n, "distance": r(d, 6), "likeness": r(likeness(d, c.measure), 1)}
                    for n, d in c.ranking
                ],
                "rank": c.rank,
                "joints": {k: r(v) for k, v in list(c.difference.joints.items())[:5]},
                "phases": {k: r(v) for k, v in c.difference.phases.items()},
            }

        tempo = self.events.tempo
        seconds = self.events.time_of
        return {
            "swings": [
                {
                    "start": s.start,
                    "end": s.end,
                    "top": s.top,
                    "impact": s.impact,
                    "top_s": r(seconds(s.top), 3),
                    "impact_s": r(seconds(s.impact), 3),
                    "analysed": s.start <= self.events.frames["impact"] < s.end,
                }
                for s in self.swings
            ],
            "warnings": list(self.warnings),
            "events": {
                "method": self.events.method,
                "frames": {k: r(v, 2) for k, v in self.events.frames.items()},
                "shown": dict(self.events.shown),
                "seconds": {k: r(v, 4) for k, v in self.events.seconds.items()},
                "top_pause_s": r(self.events.top_pause_s, 4),
            },
            "tempo": {
                "backswing_s": r(tempo.backswing_s),
                "downswing_s": r(tempo.downswing_s),
                "ratio": r(tempo.ratio, 3),
            },
            "view": {
                "view": self.view.view,
                "view_confidence": r(self.view.view_confidence, 2),
                "handed": self.view.handed,
                "handed_confidence": r(self.view.handed_confidence, 2),
                "mismatch": self.view_mismatch,
            },
            "metrics": {
                m.name: {
                    "value": r(m.value),
                    "unit": m.unit,
                    "confidence": r(m.confidence, 2),
                    "event": m.event,
                    "reason": m.reason,
                    "doubt": m.doubt,
                    "label": m.label,
                    "description": m.description,
                    "reference": None
                    if m.name not in self.reference_metrics
                    else r(self.reference_metrics[m.name].value),
                }
                for m in self.metrics.values()
            },
            "pace": {
                "reference": self.reference,
                "hand_height": [r(v) for v in self.hand_height],
                "keyframe_progress": None
                if self.keyframe_progress is None
                else [r(v) for v in self.keyframe_progress],
                "reference_time": None
                if self.alignment is None
                else [r(v, 2) for v in self.alignment.reference_time],
                "phase_speed": {k: r(v, 3) for k, v in self.phase_speed.items()},
            },
            "similarity": comparison(self.similarity),
            "top_similarity": comparison(self.top_similarity),
        }


def assess(
    trial: Motion,
    references: Mapping[str, Motion] | None = None,
    *,
    motion: str = "golf",
    primary: str | None = None,
) -> Assessment:
    """Assess a trial, against stored references when given.

    Parameters
    ----------
    trial : Motion
    references : mapping of name to Motion, optional
        Reference trials. The pace is measured against ``primary`` (default: the nearest by
        whole-motion dissimilarity).
    motion : {"golf", "other"}
        Golf events are detected from the hands' path; for other motions the events marked on
        the primary reference are carried over through the temporal alignment.
    """
    joints = check_joints(trial.joints, "trial", 8)
    if motion not in ("golf", "other"):
        raise InvalidInputError(f"motion must be 'golf' or 'other', got {motion!r}", field="motion")
    confidence = (
        np.ones(joints.shape[:2]) if trial.confidence is None else np.asarray(trial.confidence)
    )
    swings: list[Swing] = []
    if motion == "golf":
        # First: a clip without a swing gets a message, not numbers measured on nothing. Nor
        # is a "swing" one where no joint was measured from its top to its impact: the joints
        # there are filled in, not seen (a shot of another scene that nothing could be tracked
        # in, a phone's control centre over a screen recording).
        measured = confidence.max(axis=1) > 0
        swings = [s for s in find_swings(joints, trial.fps) if measured[s.top : s.impact + 1].any()]
        if not swings:
            raise NoSwingError(
                "no full swing in this clip: the hands never go up from address to a top and "
                "back down through impact (a waggle, a half swing, or no golf swing at all?)",
                field="video",
            )
    refs = dict(references or {})
    # Ranked now, explained below once the events give the phases.
    similarity = (
        compare_to_references(joints, {n: m.joints for n, m in refs.items()}, explain=False)
        if refs
        else None
    )
    chosen = primary or (similarity.ranking[0][0] if similarity else None)
    if chosen is not None and chosen not in refs:
        raise InvalidInputError(f"unknown reference {chosen!r}", field="primary")
    alignment = align(joints, refs[chosen].joints) if chosen else None
    notes: list[str] = []
    if motion == "golf":
        main = main_swing(swings)
        end = main.end
        lost = _untracked_after(confidence, main.impact, round(0.3 * trial.fps))
        if lost is not None:
            notes.append(
                f"frames {lost} to {joints.shape[0] - 1} could not be tracked (nothing in them "
                "looks like the reference's key frames) and are left out of the events"
            )
            end = min(end, lost)
        span = slice(main.start, end)
        found = detect_golf_events(
            joints[span],
            trial.fps,
            motion=None if trial.motion is None else np.asarray(trial.motion)[span],
            club_motion=None if trial.club_motion is None else np.asarray(trial.club_motion)[span],
            repeated=None if trial.repeated is None else np.asarray(trial.repeated)[span],
            lagged_motion=None
            if trial.lagged_motion is None
            else {lag: np.asarray(m)[span] for lag, m in trial.lagged_motion.items()},
            downswing=(main.top - main.start, main.impact - main.start),
            hands_seen=np.all(confidence[span][:, WRISTS] > 0, axis=1),
        )
        events = _shifted(found, main.start)
        if len(swings) > 1:
            notes.append(
                f"{len(swings)} swings in this clip (tops at frames "
                + ", ".join(str(s.top) for s in swings)
                + f"); the one with its top at frame {main.top} is analysed"
            )
        if trial.times is not None:
            events = dataclasses.replace(events, times=np.asarray(trial.times, dtype=np.float64))
    else:
        if chosen is None or not refs[chosen].events or alignment is None:
            raise InvalidInputError(
                "for motions other than golf, a reference with marked events is needed",
                field="references",
            )
        events = transfer_events(refs[chosen].events, alignment, trial.fps)
    view = detect_view(joints, events)
    mismatch = None
    reference_hands = None
    reference_metrics: dict[str, Metric] = {}
    if chosen is not None:
        ref = refs[chosen]
        ref_events = ref.events or (
            detect_golf_events(ref.joints, ref.fps).frames if motion == "golf" else {}
        )
        if ref_events:
            marked = SwingEvents(dict(ref_events), ref.fps)
            ref_view = detect_view(ref.joints, marked)
            if ref_view.view != view.view:
                mismatch = (
                    f"trial filmed {view.view}, reference {chosen!r} {ref_view.view}: 2D "
                    "comparisons hold only from the same view"
                )
            if all(name in ref_events for name in ("address", "top", "impact")):
                ref_confidence = (
                    np.ones(ref.joints.shape[:2]) if ref.confidence is None else ref.confidence
                )
                reference_metrics = backswing_metrics(ref.joints, ref_confidence, marked, ref_view)
        reference_hands = hand_height(ref.joints)
    metrics = backswing_metrics(joints, confidence, events, view)
    progress = None
    if trial.keyframe is not None and trial.reference_frames:
        progress = keyframe_progress(trial.keyframe, trial.reference_frames)
    speeds = (
        phase_speeds(alignment, events.frames, trial_fps=trial.fps, reference_fps=refs[chosen].fps)
        if alignment is not None and chosen is not None
        else {}
    )
    top_similarity = None
    if refs:
        tops = {}
        for name, ref in refs.items():
            ref_top = ref.events.get("top") if ref.events else None
            if ref_top is None and motion == "golf":
                ref_top = detect_golf_events(ref.joints, ref.fps).frames["top"]
            if ref_top is not None:
                tops[name] = pose_at(ref.joints, ref_top)
        if tops:
            top_similarity = compare_to_references(pose_at(joints, events.frames["top"]), tops)
    if similarity is not None and alignment is not None:
        f = events.frames
        phases = {
            "address": (0.0, f["address"]),
            "backswing": (f["address"], f["top"]),
            "downswing": (f["top"], f["impact"]),
            "follow-through": (f["impact"], f["finish"]),
            "finish": (f["finish"], float(joints.shape[0])),
        }
        nearest = similarity.ranking[0][0]
        # The primary reference's alignment is already at hand when it is also the nearest.
        pairs = alignment.path if nearest == chosen else None
        difference = explain_difference(joints, refs[nearest].joints, phases, pairs=pairs)
        similarity = dataclasses.replace(similarity, difference=difference)
    # The curve a coach reads shows what was tracked: frames in which no joint was measured
    # (filled in, as a cut to another scene or a phone's panel over the swing) are left blank.
    hands = hand_height(joints)
    hands[confidence.max(axis=1) <= 0] = np.nan
    return Assessment(
        events=events,
        view=view,
        metrics=metrics,
        hand_height=hands,
        keyframe_progress=progress,
        reference=chosen,
        alignment=alignment,
        reference_hand_height=reference_hands,
        phase_speed=speeds,
        view_mismatch=mismatch,
        similarity=similarity,
        top_similarity=top_similarity,
        swings=tuple(swings),
        warnings=tuple(notes),
        reference_metrics=reference_metrics,
    )


def _untracked_after(confidence: FloatArray, frame: int, span: int) -> int | None:
    """First frame after ``frame`` of a run of at least ``span`` frames in which no joint was
    measured, lasting to the clip's end (a cut to something else, a phone's control panel)."""
    measured = confidence.max(axis=1) > 0
    if measured[frame:].all():
        return None
    seen = np.flatnonzero(measured)
    last = int(seen[-1]) if seen.size else -1
    if confidence.shape[0] - 1 - last >= span and last >= frame:
        return last + 1
    return None


def _shifted(events: SwingEvents, offset: int) -> SwingEvents:
    """``events`` of a part of a clip that starts at frame ``offset``, in the clip's frames."""
    if offset == 0:
        return events
    pause = events.top_pause
    return dataclasses.replace(
        events,
        frames={name: frame + offset for name, frame in events.frames.items()},
        top_pause=None if pause is None else (pause[0] + offset, pause[1] + offset),
    )


def similarity_features(
    joints: FloatArray, events: SwingEvents
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Shape vectors of a motion for similarity queries against many references at once.

    Returns the backswing-top pose and the phase-normalised motion (address, top, impact,
    finish), each as :func:`coach_core.similarity.shape_vector`.
    """
    f = events.frames
    top = shape_vector(pose_at(joints, f["top"]))
    marks = [f["address"], f["top"], f["impact"], f["finish"]]
    motion = shape_vector(motion_signature(joints, marks))
    return top, motion
