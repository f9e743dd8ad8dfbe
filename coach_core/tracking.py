"""Key-framed silhouette joint tracking (thesis 7.1 and 4.2).

Every frame of a trial is matched, silhouette to silhouette, to its most similar key frame of a
reference, and the joints labelled on that key frame are carried over by local homographies
between matched silhouette points, then fitted to the frame's own edges (:mod:`.articulated`).
A coarse descriptor shortlists the key frames first, so the cost per frame does not grow with the
number of key frames.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from .articulated import bind_points, edge_support, refine_pose
from .errors import InvalidInputError
from .joint_transfer import transfer_joints
from .postprocess import refine_trajectories
from .shape_matching import MatchWeights, SilhouetteDescriptor, match_silhouettes
from .skeleton import N_JOINTS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
T = TypeVar("T")


@dataclass(frozen=True)
class KeyFrame:
    """A labelled key frame.

    Attributes
    ----------
    frame : int
        Frame index in the reference clip.
    descriptor : SilhouetteDescriptor
    joints : ndarray of shape (15, 2)
        Labelled joints, working-resolution pixels; NaN for a joint marked hidden.
    """

    frame: int
    descriptor: SilhouetteDescriptor
    joints: FloatArray


@dataclass(frozen=True)
class FrameTrack:
    """Tracking outcome of one frame: joints (15, 2), confidence (15,), key frame, distance."""

    joints: FloatArray
    confidence: FloatArray
    keyframe: int
    distance: float


@dataclass
class StageTimes:
    """Seconds spent per stage, summed over frames (for benchmarks and progress reports)."""

    seconds: dict[str, float] = field(default_factory=dict)

    def add(self, stage: str, value: float) -> None:
        self.seconds[stage] = self.seconds.get(stage, 0.0) + value

    @contextmanager
    def measure(self, stage: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.add(stage, time.perf_counter() - start)

    def timed(self, stage: str, items: Iterable[T]) -> Iterator[T]:
        """Iterate ``items``, charging the time spent producing each one to ``stage``."""
        iterator = iter(items)
        while True:
            with self.measure(stage):
                item = next(iterator, _END)
            if item is _END:
                return
            yield item  # type: ignore[misc]


_END = object()


def _fields(options: Any) -> dict[str, Any]:
    """A dataclass's fields by name, as they are (not copied, as ``dataclasses.asdict`` would)."""
    return {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}


@dataclass(frozen=True)
class TrackerOptions:
    """How a :class:`KeyFrameTracker` matches and fits; the fields are its keyword parameters,
    documented there, with the same defaults. Passed down whole by
    :func:`coach_core.reference.track_frames` and ``track_video`` (``tracker_options=``), so
    that a bench or a test can tune one run."""

    shortlist: int = 2
    threshold: float = 0.45
    weights: MatchWeights = MatchWeights()
    radius: float = 0.12
    distance_scale: float = 10.0
    refine: bool = True
    fit_iterations: tuple[int, int] = (3, 2)
    full_quality: float = 0.5
    wide_radius: float = 3.0
    wide_trust: float = 0.5

    def tracker(self, keyframes: Sequence[KeyFrame]) -> KeyFrameTracker:
        """A tracker over ``keyframes`` with these options."""
        return KeyFrameTracker(keyframes, **_fields(self))


class KeyFrameTracker:
    """Holds the key frames and their descriptors; tracks one frame at a time.

    Parameters
    ----------
    keyframes : sequence of KeyFrame
    shortlist : int
        Key frames the coarse prefilter passes on to the detailed match.
    threshold : float
        Point-match cost threshold t of the greedy matching.
    weights : MatchWeights
    radius : float
        Neighbourhood of a joint for its homography, share of the athlete's height.
    distance_scale : float
        Silhouette distance (eq. 7.2) at which confidence falls to exp(-1/2) of its value.
    refine : bool
        Fit the transferred skeleton to the frame's own silhouette (:mod:`.articulated`).
    fit_iterations : (int, int)
        ICP rounds of that fit, from the transfer and again from the refined trajectory.
    full_quality : float
        Silhouette quality (:attr:`coach_core.silhouettes.Silhouette.quality`) from which a
        frame's joints get their whole confidence; under it, in proportion.
    wide_radius, wide_trust : float
        A joint with no silhouette point near it (a limb that never moves can merge into the
        estimated background) is carried with its surroundings within ``wide_radius`` times
        ``radius``, at ``wide_trust`` times the confidence.
    """

    def __init__(
        self,
        keyframes: Sequence[KeyFrame],
        *,
        shortlist: int = 2,
        threshold: float = 0.45,
        weights: MatchWeights = MatchWeights(),
        radius: float = 0.12,
        distance_scale: float = 10.0,
        refine: bool = True,
        fit_iterations: tuple[int, int] = (3, 2),
        full_quality: float = 0.5,
        wide_radius: float = 3.0,
        wide_trust: float = 0.5,
    ) -> None:
        usable = [k for k in keyframes if np.isfinite(k.joints).any()]
        if not usable:
            raise InvalidInputError(
                "no key frame has any labelled joint: label the key frames first",
                field="keyframes",
            )
        for k in usable:
            if k.joints.shape != (N_JOINTS, 2):
                raise InvalidInputError(
                    f"key frame {k.frame} joints must have shape ({N_JOINTS}, 2), got "
                    f"{k.joints.shape}",
                    field="keyframes",
                )
        if shortlist < 1:
            raise InvalidInputError("shortlist must be at least 1", field="shortlist")
        self.keyframes = list(usable)
        self.shortlist = shortlist
        self.threshold = threshold
        self.weights = weights
        self.radius = radius
        self.distance_scale = distance_scale
        self._coarse = np.stack([k.descriptor.coarse for k in self.keyframes])
        self.refine = refine
        self.fit_iterations = fit_iterations
        self.full_quality = full_quality
        self.wide_radius = wide_radius
        self.wide_trust = wide_trust
        self._by_frame = {k.frame: i for i, k in enumerate(self.keyframes)}
        self._bindings = [
            bind_points(
                k.joints, *k.descriptor.silhouette.fit_points, k.descriptor.silhouette.scale
            )
            for k in self.keyframes
        ]

    def track(self, frame: SilhouetteDescriptor, also: Iterable[int] = ()) -> FrameTrack:
        """Joints of one frame from its most similar key frame.

        ``also`` names key frames (by frame number) compared in full besides the coarse
        shortlist: the neighbours in time of a frame of the reference clip itself.
        """
        nothing = FrameTrack(np.full((N_JOINTS, 2), np.nan), np.zeros(N_JOINTS), -1, float("inf"))
        if frame.normalised.shape[0] < 8:
            return nothing
        prefilter = np.linalg.norm(self._coarse - frame.coarse, axis=1)
        order = np.argsort(prefilter, kind="stable")[: self.shortlist].tolist()
        order += [self._by_frame[f] for f in also if f in self._by_frame]
        best = None
        for k in dict.fromkeys(order):
            match = match_silhouettes(
                self.keyframes[k].descriptor, frame, threshold=self.threshold, weights=self.weights
            )
            if best is None or match.distance < best[1].distance:
                best = (k, match)
        if best is None or not np.isfinite(best[1].distance):
            return nothing
        k, match = best
        key = self.keyframes[k]
        key_points = key.descriptor.silhouette.points[match.rows]
        frame_points = frame.silhouette.points[match.cols]
        similarity = float(np.exp(-0.5 * (match.distance / self.distance_scale) ** 2))
        quality = min(frame.silhouette.quality / self.full_quality, 1.0)
        scale = key.descriptor.silhouette.scale
        moved = transfer_joints(key.joints, key_points, frame_points, scale, radius=self.radius)
        joints, confidence = moved.positions, moved.confidence
        lost = (moved.model == 0) & np.all(np.isfinite(key.joints), axis=1)
        if lost.any():
            # No silhouette near the joint (a limb that never moves can merge into the
            # estimated background): carry it with its wider surroundings, trusted less.
            wide = transfer_joints(
                key.joints[lost], key_points, frame_points, scale,
                radius=self.wide_radius * self.radius,
            )  # fmt: skip
            joints[lost] = wide.positions
            confidence[lost] = self.wide_trust * wide.confidence
        if self.refine:
            joints = refine_pose(
                joints,
                key.joints,
                self._bindings[k],
                *frame.silhouette.fit_points,
                frame.silhouette.scale,
                iterations=self.fit_iterations[0],
            )
        confidence = confidence * similarity * quality
        return FrameTrack(joints, confidence, key.frame, match.distance)

    def refit(
        self,
        start: FloatArray,
        keyframe: int,
        points: NDArray[np.floating[Any]],
        orientation: NDArray[np.floating[Any]],
        scale: float,
    ) -> tuple[FloatArray, float]:
        """Fit the skeleton of the key frame at reference frame ``keyframe`` to a frame's edges
        again, from ``start`` (joints, 15 x 2).

        Returns the joints and their support (:func:`.articulated.edge_support`, the share of
        the frame's edges the fitted skeleton explains); ``start`` itself and support 0 where no
        key frame matched.
        """
        k = self._by_frame.get(int(keyframe))
        if k is None or points.shape[0] < 8:
            return np.asarray(start, dtype=np.float64).copy(), 0.0
        key, binding = self.keyframes[k], self._bindings[k]
        frame_points = points.astype(np.float64)
        pose = refine_pose(
            np.asarray(start, dtype=np.float64),
            key.joints,
            binding,
            frame_points,
            orientation.astype(np.float64),
            scale,
            iterations=self.fit_iterations[1],
        )
        return pose, edge_support(pose, binding, frame_points, scale)


@dataclass(frozen=True)
class TrackResult:
    """Joints of a whole trial.

    Attributes
    ----------
    joints : ndarray of shape (n_frames, 15, 2)
        Pixel ``(x, y)`` in the trial's own (full-resolution) frames, complete (gaps filled).
    confidence : ndarray of shape (n_frames, 15)
        In ``[0, 1]``; 0 where the joint was undecidable and filled.
    undecidable : ndarray of shape (n_frames, 15), bool
        Joints whose position was interpolated rather than measured (2.5).
    keyframe : ndarray of shape (n_frames,)
        Reference frame index of the assigned key frame, -1 where none matched.
    keyframe_distance : ndarray of shape (n_frames,)
        Eq. 7.2 distance to the assigned key frame.
    quality : ndarray of shape (n_frames,)
        Silhouette quality per frame.
    fps : float
    size : (width, height)
    times : ndarray of shape (n_frames,), optional
        Each frame's time in seconds from the first, from the video's timestamps (None: evenly
        spaced at ``fps``).
    warnings : tuple of str
        What was wrong with the input and was worked around, in words for the user.
    camera_shift : ndarray of shape (n_frames, 2), optional
        The camera's drift in each frame against the background, ``(dx, dy)`` pixels.
    repeated : ndarray of shape (n_frames,), bool, optional
        Frames that repeat the one before while the athlete moves (slowed playback, rate
        conversion): :func:`coach_core.motion.repeated_frames`.
    motion, club_motion : ndarray of shape (n_frames,), optional
        Share of pixels changed from the previous frame around the athlete, and outside the
        body's box (:mod:`coach_core.motion`): image evidence for the swing's events.
    lagged_motion : dict of int to ndarray of shape (n_frames,), optional
        The change around the athlete from the frame that many frames before, per lag (the
        evidence of a slow-motion clip, whose club creeps too slowly to change a pixel from one
        frame to the next).
    """

    joints: FloatArray
    confidence: FloatArray
    undecidable: NDArray[np.bool_]
    keyframe: IntArray
    keyframe_distance: FloatArray
    quality: FloatArray
    fps: float
    size: tuple[int, int]
    times: FloatArray | None = None
    warnings: tuple[str, ...] = ()
    camera_shift: FloatArray | None = None
    repeated: NDArray[np.bool_] | None = None
    motion: FloatArray | None = None
    club_motion: FloatArray | None = None
    lagged_motion: dict[int, FloatArray] | None = None


def _relative_match(distances: FloatArray, factor: float) -> FloatArray:
    """Per-frame trust in the key-frame match, against the trial's own typical match.

    A frame whose silhouette distance to its best key frame is several times the trial's median
    (a pose between key frames, an impact that looks like the address to its silhouette) is
    likelier to be wrong than its neighbours; ``exp(-(d / (factor * median))^2 / 2)``.
    """
    finite = distances[np.isfinite(distances)]
    if finite.size == 0 or factor <= 0:
        return np.ones((distances.size, 1))
    typical = max(float(np.median(finite)), 1e-9)
    ratio = np.where(np.isfinite(distances), distances / (factor * typical), np.inf)
    weights: FloatArray = np.exp(-0.5 * ratio**2)[:, None]
    return weights


def _supported(
    support: FloatArray,
    low: float,
    motion: FloatArray | None = None,
    *,
    window: int = 1,
    knee: float = 0.9,
    floor: float = 0.75,
    fast: float = 0.5,
) -> FloatArray:
    """Per-frame trust in a fit from its support, against the trial's own median support.

    1 at the median support and above, falling as a square to 0 at ``low`` times the median;
    frames without a fit (support 0) are left out of the median.

    A frame of fast motion is judged against the frames around it as well: motion blur smears
    the edges of a swinging arm and club, and a right fit explains less of them, as its
    neighbours' fits do. Where the median support of the ``window`` frames around is under
    ``knee`` times the trial's (a run of such frames, not one fit that went wrong among good
    ones), the bar is lowered with it, to ``floor`` times at most: in full where the picture
    around the athlete changes (``motion``, the share of its pixels changed from the frame
    before) by ``fast`` times the trial's 95th percentile of change or more, in proportion
    below, not at all where it is still. The picture, not the fitted joints, tells the speed:
    a wrong fit jumps where the athlete moves slowly.
    """
    fitted = support > 0
    typical = float(np.median(support[fitted])) if fitted.any() else 0.0
    if typical <= 0:
        return np.zeros((support.size, 1))
    ratio = support / typical
    level = np.ones(support.size)
    changing = motion[np.isfinite(motion)] if motion is not None else np.empty(0)
    peak = float(np.percentile(changing, 95)) if changing.size else 0.0
    if motion is not None and window > 1 and peak > 0:
        half = window // 2
        padded = np.pad(np.where(fitted, ratio, np.nan), half, constant_values=np.nan)
        around = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
        seen = np.isfinite(around).any(axis=1)
        local = np.ones(support.size)
        local[seen] = np.nanmedian(around[seen], axis=1)
        blurred = np.clip((np.nan_to_num(motion) / peak - fast) / (1.0 - fast), 0.0, 1.0)
        level = 1.0 - blurred * (1.0 - np.clip(local / knee, floor, 1.0))
    share = np.clip((ratio / level - low) / (1.0 - low), 0.0, 1.0)
    return (share**2)[:, None]


#: One frame's second fit: the arguments of :meth:`KeyFrameTracker.refit`.
RefitJob = tuple[FloatArray, int, NDArray[np.float32], NDArray[np.float16], float]
#: Runs the second fits of a trial's frames: ``(tracker, jobs)`` to each job's joints and support.
Refitter = Callable[[KeyFrameTracker, list[RefitJob]], list[tuple[FloatArray, float]]]


def _shots(
    cuts: Sequence[int], joints: FloatArray, confidence: FloatArray, min_frames: int
) -> list[tuple[int, int]]:
    """The ``(start, end)`` frames of each shot of a clip that ``cuts`` at those frames; a
    shot with fewer than ``min_frames`` frames with a joint tracked joins the one before it
    (the first, the one after it)."""
    n = joints.shape[0]
    tracked: NDArray[np.bool_] = np.asarray(
        (np.isfinite(joints).all(axis=2) & (confidence > 0)).any(axis=1)
    )
    bounds = [0, *sorted(c for c in set(cuts) if 0 < c < n), n]
    shots: list[tuple[int, int]] = []
    for start, end in itertools.pairwise(bounds):
        if shots and min(tracked[start:end].sum(), tracked[slice(*shots[-1])].sum()) < min_frames:
            shots[-1] = (shots[-1][0], end)
        else:
            shots.append((start, end))
    return shots


def track_descriptors(
    tracker: KeyFrameTracker,
    descriptors: Iterable[SilhouetteDescriptor],
    *,
    fps: float,
    size: tuple[int, int],
    to_output: float = 1.0,
    smooth_window: int = 5,
    relative_distance: float = 2.0,
    refit: bool = True,
    min_support: float = 0.7,
    blur_window: float = 0.3,
    motion_of: Callable[[FloatArray], FloatArray] | None = None,
    scale_quality: float = 0.2,
    progress: Callable[[int], None] | None = None,
    timings: StageTimes | None = None,
    refitter: Refitter | None = None,
    cuts: Sequence[int] = (),
    min_shot_frames: int = 10,
    min_shot_tracked: float = 0.5,
) -> TrackResult:
    """Track a stream of frame descriptors and refine the trajectories.

    ``to_output`` scales working-resolution pixels to output pixels (1 / working scale). With
    ``refit`` (and a tracker that fits the skeleton), every frame is fitted a second time from
    the refined trajectory, which keeps each frame's edge points until the end (about 3 kB a
    frame); a second fit whose support is under ``min_support`` times the trial's median
    support is not trusted, and the joints there are filled from the frames around; with
    ``motion_of`` (the change of the picture around the athlete per frame, from the joints in
    output pixels: :func:`coach_core.motion.athlete_motion`), a frame of fast motion is judged
    against the frames of a ``blur_window`` seconds window centred on it too, where motion blur
    lowers the support of all of them (:func:`_supported`); ``motion_of`` gives one value a
    frame, counted afresh in each shot (none at a cut, as the change counter that is told the
    cuts counts it: :class:`coach_core.motion.ChangeCounter`). The athlete's size in the trial
    (which bounds the trajectories' outliers) is the median silhouette height of the frames
    whose silhouette quality is over ``scale_quality``.
    ``refitter`` runs the second fits (:meth:`KeyFrameTracker.refit` of each job, in order) where
    the caller has a better place for them than this thread (a process that is idle by then).
    A clip that ``cuts`` to other shots (the first frame of each) is judged and refined shot by
    shot: the matches and fits against each shot's own typical ones, the trajectories with the
    athlete's size in that shot, none smoothed or filled across a cut, nor bounded by the limbs
    of another shot's zoom. A shot with fewer than ``min_shot_frames`` frames tracked (a black
    frame, a close-up of the ball) is refined with the one before it (the first shot, with the
    one after it); of a shot with a joint tracked in under ``min_shot_tracked`` of its frames,
    none is.
    """
    joints, confidence, keys, distances, quality, scales = [], [], [], [], [], []
    shifts: list[tuple[float, float]] = []
    edges: list[tuple[NDArray[np.float32], NDArray[np.float16], float]] = []
    clock = timings if timings is not None else StageTimes()
    for i, descriptor in enumerate(descriptors):
        with clock.measure("match and transfer"):
            result = tracker.track(descriptor)
        if tracker.refine and refit:
            # Kept compactly for the second fit (edge pixels are whole numbers).
            points, orientation = descriptor.silhouette.fit_points
            edges.append(
                (
                    points.astype(np.float32),
                    orientation.astype(np.float16),
                    descriptor.silhouette.scale,
                )
            )
        joints.append(result.joints)
        confidence.append(result.confidence)
        keys.append(result.keyframe)
        distances.append(result.distance)
        quality.append(descriptor.silhouette.quality)
        shifts.append(descriptor.silhouette.shift)
        scales.append(
            descriptor.silhouette.scale
            if descriptor.silhouette.quality > scale_quality
            else float("nan")
        )
        if progress is not None:
            progress(i + 1)
    if not joints:
        raise InvalidInputError("the trial has no frame to track", field="video")
    raw = np.stack(joints)
    matched = np.stack(confidence)
    shots = _shots(cuts, raw, matched, min_shot_frames)

    def by_shot(trust: Callable[[FloatArray], FloatArray], values: FloatArray) -> FloatArray:
        """``trust`` of each shot's ``values`` against that shot's own (the trial's, with no
        cut)."""
        return np.concatenate([trust(values[start:end]) for start, end in shots])

    conf = matched * by_shot(lambda d: _relative_match(d, relative_distance), np.asarray(distances))
    sizes = np.asarray(scales)
    whole = float(np.nanmedian(sizes)) if np.isfinite(sizes).any() else float(size[1])

    def refined_by_shot(
        poses: FloatArray, weights: FloatArray
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        out, filled = np.empty_like(poses), np.zeros(weights.shape, bool)
        for start, end in shots:
            part = sizes[start:end]
            scale = float(np.nanmedian(part)) if np.isfinite(part).any() else whole
            out[start:end], filled[start:end] = refine_trajectories(
                poses[start:end], weights[start:end], scale, smooth_window=smooth_window
            )
        return out, filled

    with clock.measure("refine trajectories"):
        refined, filled = refined_by_shot(raw, conf)
    if edges:
        # Fit every frame again, now starting from the trajectory its neighbours agree on: a
        # frame whose own start fell into the wrong pose comes back to its edges from there.
        with clock.measure("second fit"):
            jobs = [
                (start, key, points, orientation, frame_scale)
                for start, key, (points, orientation, frame_scale) in zip(
                    refined, keys, edges, strict=True
                )
            ]
            fits = (
                [tracker.refit(*job) for job in jobs]
                if refitter is None
                else refitter(tracker, jobs)
            )
            again = np.stack([pose for pose, _ in fits])
        # The second fit is judged by how well it explains its own frame, no longer by how far
        # the frame's silhouette was from its key frame's: an impact between two key frames that
        # the fit has found is kept; one the fit could not explain is filled from its neighbours.
        # Without ``motion_of`` the picture counts as still: no bar is lowered for blur.
        supports = np.asarray([s for _, s in fits])
        change = np.zeros(supports.size)
        if motion_of is not None:
            seen = np.asarray(motion_of(refined * to_output), dtype=np.float64)
            if seen.shape != supports.shape:
                raise ValueError(
                    f"motion_of gave {seen.size} values for {supports.size} frames: "
                    "it must give one a frame"
                )
            change = seen
        window = 2 * round(blur_window * fps / 2) + 1

        def trusted(both: FloatArray) -> FloatArray:
            return _supported(both[:, 0], min_support, both[:, 1], window=window)

        conf = matched * by_shot(trusted, np.column_stack([supports, change]))
        with clock.measure("refine trajectories"):
            refined, filled = refined_by_shot(again, conf)
    for start, end in shots if len(shots) > 1 else ():
        if (~filled[start:end]).any(axis=1).mean() < min_shot_tracked:
            # Another scene, with no athlete to be seen (a phone's control centre over a
            # screen recording): not tracked, as a shot cut against the wrong plate is not.
            filled[start:end] = True
    conf = np.where(filled, 0.0, conf)
    return TrackResult(
        joints=refined * to_output,
        confidence=conf,
        undecidable=filled,
        keyframe=np.asarray(keys, dtype=np.intp),
        keyframe_distance=np.asarray(distances),
        quality=np.asarray(quality),
        fps=fps,
        size=size,
        camera_shift=np.asarray(shifts, dtype=np.float64).reshape(-1, 2) * to_output,
    )
