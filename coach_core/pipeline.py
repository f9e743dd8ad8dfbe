"""A trial analysed end to end: the one path the worker and the command line both take.

1. :func:`track_trial`: the video tracked against its labelled reference
   (:func:`coach_core.reference.track_video`), and its joints document
   (:func:`coach_core.documents.joints_document`);
2. :func:`assess_trial`: events, tempo, view, backswing measures, pace and similarity against
   stored references (:func:`coach_core.assess.assess`), and the plots of them;
3. :func:`write_videos`: the skeleton overlay, and the side-by-side with the reference at the
   trial's pace. These are a view of the results and may follow once the results are stored.

:func:`analyse_trial` runs 1 and 2 together; the worker runs them apart, because it picks the
references to compare with from the tracked joints.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .assess import Assessment, Motion, assess
from .documents import joints_document
from .errors import CoachError
from .events import shown_frame
from .reference import Pipeline, Reference, track_video
from .tracking import TrackResult
from .video import WORKING_SIZE

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Tracked:
    """A trial's tracking: the result and its joints document."""

    result: TrackResult
    document: dict[str, Any]

    def motion(self) -> Motion:
        """What the assessment reads of it."""
        r = self.result
        return Motion(
            r.joints, r.fps, r.confidence, keyframe=r.keyframe,
            reference_frames=self.document.get("reference_frames"), times=r.times,
            motion=r.motion, club_motion=r.club_motion, repeated=r.repeated,
            lagged_motion=r.lagged_motion,
        )  # fmt: skip


@dataclass(frozen=True)
class Assessed:
    """A trial's assessment, or why there is none (a clip with no full swing, say)."""

    assessment: Assessment | None
    error: str | None
    plots: list[Path] = field(default_factory=list)

    @property
    def warnings(self) -> list[str]:
        return [] if self.assessment is None else list(self.assessment.warnings)


@dataclass(frozen=True)
class TrialAnalysis:
    tracked: Tracked
    assessed: Assessed

    @property
    def warnings(self) -> list[str]:
        """What decoding worked around, then what the analysis noticed."""
        return list(self.tracked.result.warnings) + self.assessed.warnings


def track_trial(
    video: str | os.PathLike[str],
    reference: Reference,
    *,
    max_side: int | None = WORKING_SIZE,
    progress: Callable[[int, int], None] | None = None,
    pipeline: Pipeline = False,
    background: NDArray[np.uint8] | None = None,
    events: Mapping[str, float] | None = None,
) -> Tracked:
    """Track ``video`` against ``reference`` (a reference's own clip too, with a coach's
    ``events`` marked on it).

    ``pipeline`` decodes and cuts silhouettes in a thread (``True``) or a process
    (``"process"``) of their own, for one trial on a machine with cores to spare
    (:func:`coach_core.reference.track_frames`).
    """
    result = track_video(
        video, reference, background=background, max_side=max_side, progress=progress,
        pipeline=pipeline,
    )  # fmt: skip
    frames = int(reference.keyframes.association.size)
    return Tracked(result, joints_document(result, reference_frames=frames, events=events))


def assess_trial(
    trial: Motion,
    references: Mapping[str, Motion] | None = None,
    *,
    motion: str = "golf",
    primary: str | None = None,
    plots: str | os.PathLike[str] | None = None,
    reference_names: Mapping[str, str] | None = None,
) -> Assessed:
    """Assess ``trial`` against ``references`` and, given a folder, plot it there.

    A clip the assessment cannot read (no full swing, say) is no failure: the result says why.
    ``reference_names`` name the references in the plots (default: their keys).
    """
    refs = dict(references or {})
    try:
        assessment = assess(trial, refs, motion=motion, primary=primary)
    except CoachError as error:
        return Assessed(None, error.message)
    written: list[Path] = []
    if plots is not None:
        written = plot_trial(assessment, trial, refs, plots, reference_names)
    return Assessed(assessment, None, written)


def plot_trial(
    assessment: Assessment,
    trial: Motion,
    references: Mapping[str, Motion],
    folder: str | os.PathLike[str],
    reference_names: Mapping[str, str] | None = None,
) -> list[Path]:
    """The assessment's plots (hand height, pace) as PNG files in ``folder``; returns them.
    Apart from :func:`assess_trial` for a caller that stores the results before drawing."""
    from .plots import write_plots

    chosen = assessment.reference
    primary = references.get(chosen) if chosen is not None else None
    return write_plots(
        assessment, trial.fps, folder,
        reference_fps=None if primary is None else primary.fps,
        reference_name=(reference_names or {}).get(chosen or "", chosen),
    )  # fmt: skip


def analyse_trial(
    video: str | os.PathLike[str],
    reference: Reference,
    references: Mapping[str, Motion] | None = None,
    *,
    motion: str = "golf",
    primary: str | None = None,
    plots: str | os.PathLike[str] | None = None,
    reference_names: Mapping[str, str] | None = None,
    max_side: int | None = WORKING_SIZE,
    progress: Callable[[int, int], None] | None = None,
    pipeline: Pipeline = False,
) -> TrialAnalysis:
    """Track and assess a trial (:func:`track_trial`, then :func:`assess_trial`)."""
    tracked = track_trial(video, reference, max_side=max_side, progress=progress, pipeline=pipeline)
    assessed = assess_trial(
        tracked.motion(), references, motion=motion, primary=primary, plots=plots,
        reference_names=reference_names,
    )  # fmt: skip
    return TrialAnalysis(tracked, assessed)


#: Longest side of the videos drawn for the coach (pixels): a phone's 1080x1920 trial is
#: drawn at 720x1280, which a phone, a tablet or a dashboard's panel shows whole, for about a
#: quarter of the cost of encoding it at its own size (20 ms a frame on two cores).
VIDEO_SIZE = 1280


def _trial_frames(
    video: str | os.PathLike[str], result: TrackResult, max_side: int | None
) -> Iterator[tuple[int, NDArray[np.uint8], FloatArray]]:
    """(index, frame, joints in that frame's pixels) of the tracked frames, each frame brought
    to ``max_side`` (None: as decoded)."""
    from .video import iter_frames

    width, height = result.size
    for i, frame in enumerate(iter_frames(video, max_side=max_side)):
        if i >= result.joints.shape[0]:
            return
        scale = np.array(
            [frame.shape[1] / width if width else 1.0, frame.shape[0] / height if height else 1.0]
        )
        yield i, frame, result.joints[i] * scale


def write_overlay(
    video: str | os.PathLike[str],
    result: TrackResult,
    out: str | os.PathLike[str],
    *,
    max_side: int | None = VIDEO_SIZE,
) -> int:
    """The trial's frames with its tracked skeleton drawn, as H.264 MP4, their longer side
    brought to ``max_side`` (None: as decoded); returns the frames."""
    from .overlay import draw_skeleton
    from .video import write_video

    frames = (
        draw_skeleton(frame, joints, result.confidence[i])
        for i, frame, joints in _trial_frames(video, result, max_side)
    )
    return write_video(out, frames, result.fps)


def write_side_by_side(
    video: str | os.PathLike[str],
    result: TrackResult,
    reference_video: str | os.PathLike[str],
    reference_time: FloatArray,
    out: str | os.PathLike[str],
    reference_joints: FloatArray | None = None,
    *,
    max_side: int | None = VIDEO_SIZE,
) -> int:
    """Trial and reference side by side, the reference played at the trial's pace (its frame
    nearest ``reference_time`` for each trial frame), each with its skeleton and captioned, at
    the height of the trial's frames brought to ``max_side`` (None: as decoded). Returns the
    frames written (0 when the reference clip yields none)."""
    from .video import write_video

    pair = _pairing(reference_video, reference_time, reference_joints)
    if pair is None:
        return 0
    frames = (
        pair(i, frame, joints)
        for i, frame, joints in _trial_frames(video, result, max_side)
        if i < reference_time.size
    )
    return write_video(out, frames, result.fps)


def _pairing(
    reference_video: str | os.PathLike[str],
    reference_time: FloatArray,
    reference_joints: FloatArray | None,
) -> Callable[[int, NDArray[np.uint8], FloatArray], NDArray[np.uint8]] | None:
    """What draws trial frame ``i`` (with its joints) beside the reference's frame nearest
    ``reference_time[i]``; None when its clip yields none.

    Where the reference's times only go forward, as an alignment's do, its frames are read
    along with the trial's, one held at a time (past the clip's end, its last frame);
    otherwise those needed are decoded first and held (a full-size frame of a 1080p reference
    is 6 MB; past the end, the last of them).
    """
    from .overlay import side_by_side
    from .video import iter_frames

    wanted = np.clip(np.round(reference_time).astype(int), 0, None)
    if np.all(np.diff(wanted) >= 0):
        stream = enumerate(iter_frames(reference_video))
        current = next(stream, None)
        if current is None:
            return None

        def frame_at(index: int) -> tuple[int, NDArray[np.uint8]]:
            nonlocal current
            assert current is not None
            while current[0] < index:
                ahead = next(stream, None)
                if ahead is None:  # past the clip's end: its last frame
                    break
                current = ahead
            return current

    else:
        needed = sorted(set(wanted.tolist()))
        frames = dict(zip(needed, iter_frames(reference_video, only=needed), strict=False))
        if not frames:
            return None
        last = max(frames)

        def frame_at(index: int) -> tuple[int, NDArray[np.uint8]]:
            at = index if index in frames else last
            return at, frames[at]

    def pair(i: int, frame: NDArray[np.uint8], joints: FloatArray) -> NDArray[np.uint8]:
        at, theirs_frame = frame_at(int(wanted[i]))
        theirs = None
        if reference_joints is not None and at < reference_joints.shape[0]:
            theirs = reference_joints[at]
        return side_by_side(frame, theirs_frame, joints, theirs)

    return pair


#: The events a still is drawn at, in the order shown.
STILL_EVENTS = ("address", "top", "impact")


def write_stills(
    video: str | os.PathLike[str],
    result: TrackResult,
    events: Mapping[str, float],
    out: str | os.PathLike[str],
    *,
    reference_video: str | os.PathLike[str] | None = None,
    reference_joints: FloatArray | None = None,
    reference_events: Mapping[str, float] | None = None,
    height: int = 360,
) -> bool:
    """One picture of the trial at address, top and impact (skeleton drawn, captioned), above
    the reference at its own address, top and impact when those are given. Returns whether
    it was written (False when the clip yields none of the event frames)."""
    import cv2

    from .overlay import caption, draw_skeleton
    from .video import iter_frames

    def row(
        path: str | os.PathLike[str], marks: Mapping[str, float], joints: FloatArray | None,
        who: str,
    ) -> NDArray[np.uint8] | None:  # fmt: skip
        # The frames the trial page gives for the events.
        shown = {name: shown_frame(float(marks[name])) for name in STILL_EVENTS if name in marks}
        wanted = {name: frame for name, frame in shown.items() if frame is not None}
        if len(wanted) < len(STILL_EVENTS):
            return None
        needed = sorted(set(wanted.values()))
        frames = dict(zip(needed, iter_frames(path, only=needed), strict=False))
        panels = []
        for name, frame in wanted.items():
            image = frames.get(frame)
            if image is None:
                return None
            if joints is not None and frame < joints.shape[0]:
                image = draw_skeleton(image, joints[frame])
            scale = height / image.shape[0]
            image = cv2.resize(image, (max(round(image.shape[1] * scale), 1), height),
                               interpolation=cv2.INTER_AREA)  # fmt: skip
            caption(image, f"{who}: {name}")
            panels.append(image)
        return np.hstack(panels)

    rows = [row(video, events, result.joints, "trial")]
    if reference_video is not None and reference_events:
        rows.append(row(reference_video, reference_events, reference_joints, "reference"))
    drawn = [r for r in rows if r is not None]
    if not drawn or rows[0] is None:
        return False
    width = max(r.shape[1] for r in drawn)
    padded = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in drawn]
    return bool(cv2.imwrite(str(out), np.vstack(padded)))


def write_videos(
    video: str | os.PathLike[str],
    result: TrackResult,
    folder: str | os.PathLike[str],
    *,
    reference_video: str | os.PathLike[str] | None = None,
    assessment: Assessment | None = None,
    reference_joints: FloatArray | None = None,
    max_side: int | None = VIDEO_SIZE,
) -> list[str]:
    """``overlay.mp4`` in ``folder`` and, when the assessment aligned the trial with its
    reference, ``side_by_side.mp4``, both at the height of the trial's frames brought to
    ``max_side`` (the side-by-side as wide as its two panels); returns the names written. The
    trial is decoded once for both."""
    from .overlay import draw_skeleton
    from .video import VideoWriter

    out = Path(folder)
    alignment = None if assessment is None else assessment.alignment
    pair, paired = None, 0
    if reference_video is not None and alignment is not None:
        pair = _pairing(reference_video, alignment.reference_time, reference_joints)
        paired = alignment.reference_time.size
    with contextlib.ExitStack() as stack:
        overlay = stack.enter_context(VideoWriter(out / "overlay.mp4", result.fps))
        beside = None
        if pair is not None:
            beside = stack.enter_context(VideoWriter(out / "side_by_side.mp4", result.fps))
        for i, frame, joints in _trial_frames(video, result, max_side):
            overlay.add(draw_skeleton(frame, joints, result.confidence[i]))
            if pair is not None and beside is not None and i < paired:
                beside.add(pair(i, frame, joints))
    return ["overlay"] + (["side_by_side"] if beside is not None and beside.count else [])
