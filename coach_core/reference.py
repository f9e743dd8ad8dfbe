"""References (a clip's key frames, their silhouettes and labels) and tracking trials against them.

Everything here works on frame iterables; the ``*_video`` functions stream frames from a file.
Coordinates convert at one boundary: labels and returned joints are in the clip's full-resolution
pixels; internally the clip may be processed at a smaller working resolution.
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import json
import logging
import os
import queue
import threading
import time
import zipfile
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from .background import abs_diff_max, estimate_scene, plate_like, shot_groups, shot_of
from .errors import InvalidInputError, LabelError
from .flow import FlowClip
from .keyframes import KeyFrameOptions, KeyFrameSet, association_strength
from .motion import (
    ChangeCounter,
    athlete_motion,
    club_motion,
    lagged_athlete_motion,
    repeated_frames,
)
from .producer import DescribingProcess, Estimated, FrameSource, Plate
from .shape_matching import SilhouetteDescriptor
from .silhouettes import BackgroundModel, Shots, Silhouette, extract_silhouette
from .skeleton import JOINT_INDEX, JOINT_NAMES, N_JOINTS
from .tracking import (
    KeyFrame,
    KeyFrameTracker,
    StageTimes,
    TrackerOptions,
    TrackResult,
    track_descriptors,
)
from .video import (
    SPOOL_BYTES,
    WORKING_SIZE,
    VideoInfo,
    iter_frames,
    probe_and_spool,
    read_video,
    remove_stale_spools,
    sample_indices,
    working_scale,
)

FloatArray = NDArray[np.float64]
Image = NDArray[np.uint8]

FORMAT_VERSION = 1
T = TypeVar("T")
#: How :func:`track_frames` splits its work: on one thread (False), decoding and silhouettes in
#: a second thread (True or "thread") or in a second process ("process").
Pipeline = bool | Literal["thread", "process"]
logger = logging.getLogger(__name__)


def _one_blas_thread() -> AbstractContextManager[object]:
    """Matrix products on one thread while a clip is processed.

    The engine's products are small (a few hundred points a side), too small for a second BLAS
    thread to pay, and BLAS threads waiting for work compete for the cores with OpenCV's:
    on the sample clip this alone makes tracking about a tenth faster on two cores, and lets a
    second pipeline thread pay (``bench/mediapipe_compare.py``).
    """
    limits: AbstractContextManager[object] = threadpool_limits(limits=1, user_api="blas")
    return limits


@dataclass
class Reference:
    """A reference clip reduced to what tracking needs.

    Attributes
    ----------
    fps : float
    size : (width, height)
        Full-resolution frame size.
    scale : float
        Working resolution / full resolution.
    background : ndarray of shape (h, w, 3)
        Working-resolution background plate.
    keyframes : KeyFrameSet
    descriptors : dict of int to SilhouetteDescriptor
        Working-resolution silhouettes of the key frames.
    labels : dict of int to ndarray of shape (15, 2)
        Labelled joints per key frame, full-resolution pixels, NaN where hidden.
    flow : FlowClip, optional
        The clip's frames, small and grey, that labels are carried through between key frames
        (:mod:`coach_core.labelling`); absent from folders written before it was kept.
    median : ndarray of shape (h, w, 3), optional
        The temporal median the plate was made from, with the athlete that stood still in it
        (:func:`coach_core.background.estimate_scene`); a trial's plate takes the reference's
        wherever the trial's median shows the same (:func:`coach_core.background.plate_like`).
        None for a plate given whole, and in folders written before it was kept, where the
        plate stands for it.
    """

    fps: float
    size: tuple[int, int]
    scale: float
    background: Image
    keyframes: KeyFrameSet
    descriptors: dict[int, SilhouetteDescriptor]
    labels: dict[int, FloatArray]
    flow: FlowClip | None = None
    median: Image | None = None

    @property
    def scene(self) -> tuple[Image, Image]:
        """The plate and the median it was made from (the plate itself, where none is kept):
        what a trial's estimated plate is made consistent with, where the trial's median
        shows the same (:func:`coach_core.background.plate_like`)."""
        return self.background, self.background if self.median is None else self.median

    def tracker(self, options: TrackerOptions | None = None) -> KeyFrameTracker:
        """A tracker over the labelled key frames, tuned by ``options`` (the defaults when
        not given)."""
        missing = [int(k) for k in self.keyframes.indices if int(k) not in self.labels]
        if len(missing) == len(self.keyframes.indices):
            raise LabelError("no key frame is labelled yet", field="labels")
        keyframes = [
            KeyFrame(frame, self.descriptors[frame], self.labels[frame] * self.scale)
            for frame in sorted(self.labels)
        ]
        return (options or TrackerOptions()).tracker(keyframes)


def background_from_frames(
    frames: Sequence[Image],
    *,
    change: int = 30,
    max_changed: int = 2,
    like: tuple[Image, Image] | None = None,
) -> tuple[BackgroundModel, NDArray[np.bool_]]:
    """Background model estimated from sampled frames, and the mask of the static scene: the
    pixels that differ from the model by more than ``change`` grey levels (0-255, in any
    channel) in fewer than ``max_changed`` of the frames. With ``like``, the plate and the
    median of a reference of the same scene, the plate is made consistent with that one
    (:func:`coach_core.background.plate_like`)."""
    model, static, _ = _scene_model(frames, change=change, max_changed=max_changed, like=like)
    return model, static


def _scene_model(
    frames: Sequence[Image],
    *,
    change: int = 30,
    max_changed: int = 2,
    like: tuple[Image, Image] | None = None,
) -> tuple[BackgroundModel, NDArray[np.bool_], Image]:
    """:func:`background_from_frames`'s model and static mask, and the median the plate was
    made from (which a reference keeps)."""
    estimate = estimate_scene(frames)
    plate = estimate.plate if like is None else plate_like(estimate, *like)
    diff = abs_diff_max(np.asarray(frames), plate)
    static = (diff > change).sum(axis=0) < max_changed
    return BackgroundModel(plate), static, estimate.median


#: A frame's silhouette and descriptor, and the seconds each took.
_Cut = tuple[Silhouette, SilhouetteDescriptor, float, float]


def describe_frames(
    frames: Iterable[Image],
    background: BackgroundModel | Shots,
    static_mask: NDArray[np.bool_] | None = None,
    *,
    n_points: int = 200,
    timings: StageTimes | None = None,
    changes: ChangeCounter | None = None,
    workers: int = 1,
) -> Iterator[SilhouetteDescriptor]:
    """Silhouette descriptors of a stream of frames, one at a time; ``changes``, when given,
    also counts each frame's change from the one before, with the camera's drift undone.

    With ``workers`` over 1, that many threads cut the silhouettes and their descriptors, a
    few frames ahead of the one yielded (OpenCV's kernels let go of the interpreter, so the
    threads take what the caller leaves of the cores); the change counts stay in this thread,
    in order. The descriptors are the same, in the same order. With :class:`Shots` for
    ``background``, each frame is cut against its own shot's model and static mask
    (``static_mask`` is not used).
    """
    clock = timings if timings is not None else StageTimes()
    shots = background if isinstance(background, Shots) else Shots([(background, static_mask)])

    def cut(frame: Image) -> _Cut:
        start = time.perf_counter()
        model, mask = shots(frame)
        silhouette = extract_silhouette(frame, model, n_points=n_points, static_mask=mask)
        middle = time.perf_counter()
        descriptor = SilhouetteDescriptor.of(silhouette)
        return silhouette, descriptor, middle - start, time.perf_counter() - middle

    def counted(frame: Image, done: _Cut) -> SilhouetteDescriptor:
        silhouette, descriptor, cutting, describing = done
        clock.add("silhouette", cutting)
        if changes is not None:
            with clock.measure("motion"):
                changes.add(frame, silhouette.shift)
        clock.add("descriptors", describing)
        return descriptor

    if workers <= 1:
        for frame in frames:
            yield counted(frame, cut(frame))
        return
    for model, mask in shots.plates:
        model.shift_estimator(mask)  # made once, before the threads read it
    pool = ThreadPoolExecutor(workers)
    ahead: collections.deque[tuple[Image, Future[_Cut]]] = collections.deque()
    stream, ended = iter(frames), None
    try:
        while True:
            try:
                frame = next(stream)
            except StopIteration:
                break
            except Exception as error:  # the frames cut before it come out first
                ended = error
                break
            ahead.append((frame, pool.submit(cut, frame)))
            if len(ahead) > 2 * workers:
                first, job = ahead.popleft()
                yield counted(first, job.result())
        # In order, as one at a time: the first error of a cut before whatever ended the stream.
        while ahead:
            first, job = ahead.popleft()
            yield counted(first, job.result())
        if ended is not None:
            raise ended
    finally:
        # A consumer that stops early does not wait for the frames cut ahead of it.
        pool.shutdown(wait=False, cancel_futures=True)


def _plate(image: Image | None, shape: tuple[int, ...]) -> Image | None:
    """A background plate fitted to frames of ``shape`` (:func:`_fitted_plate`), if any."""
    return None if image is None else _fitted_plate(image, shape)


def _fitted_plate(image: Image, shape: tuple[int, ...]) -> Image:
    """A colour background plate at the frames' size (``shape``)."""
    if image.ndim != 3 or image.shape[2] != 3:
        raise InvalidInputError("background must be a colour image", field="background")
    if image.shape[:2] != shape[:2]:
        image = cv2.resize(image, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
    return image


def build_reference(
    frames: Sequence[Image],
    *,
    fps: float,
    scale: float = 1.0,
    background: Image | None = None,
    n_points: int = 200,
    progress: Callable[[int, int], None] | None = None,
    keyframe_options: KeyFrameOptions | None = None,
) -> tuple[Reference, list[SilhouetteDescriptor]]:
    """Propose key frames for a reference held in memory (``frames`` at working resolution).

    ``progress(done, total)`` is called as the frames' silhouettes are cut; ``keyframe_options``
    choose how the key frames are proposed (the thesis's rule by default, or a budget)."""
    if len(frames) < 3:
        raise InvalidInputError("a reference needs at least 3 frames", field="video")
    plate = _plate(background, frames[0].shape)
    with _one_blas_thread():
        median = None
        if plate is None:
            step = max(len(frames) // 40, 1)
            model, static, median = _scene_model(list(frames[::step]))
        else:
            model, static = BackgroundModel(plate), None
        descriptors = []
        # Each frame's silhouette is its own: cut on every core, in order.
        workers = max(min(os.cpu_count() or 1, 4), 1)
        for descriptor in describe_frames(
            frames, model, static, n_points=n_points, workers=workers
        ):
            descriptors.append(descriptor)
            if progress is not None and (
                len(descriptors) % 10 == 0 or len(descriptors) == len(frames)
            ):
                progress(len(descriptors), len(frames))
        keys = (keyframe_options or KeyFrameOptions()).propose(descriptors)
    height, width = frames[0].shape[:2]
    reference = Reference(
        fps=fps,
        size=(round(width / scale), round(height / scale)),
        scale=scale,
        background=model.image,
        keyframes=keys,
        descriptors={int(k): descriptors[int(k)] for k in keys.indices},
        labels={},
        flow=FlowClip.of(frames, len(frames), round(width / scale)),
        median=median,
    )
    return reference, descriptors


def build_reference_video(
    path: str | os.PathLike[str],
    *,
    background: Image | None = None,
    max_side: int | None = WORKING_SIZE,
    progress: Callable[[int, int], None] | None = None,
    keyframe_options: KeyFrameOptions | None = None,
) -> Reference:
    """Probe a reference video and propose its key frames (``progress`` and ``keyframe_options`` as
    :func:`build_reference`)."""
    info, frames = read_video(path, max_side=max_side)
    scale = working_scale(info.width, info.height, max_side)
    reference, _ = build_reference(
        frames, fps=info.fps, scale=scale, background=background, progress=progress,
        keyframe_options=keyframe_options,
    )  # fmt: skip
    reference.size = (info.width, info.height)
    return reference


def track_frames(
    reference: Reference,
    frames: Iterable[Image] | FrameSource,
    *,
    fps: float,
    size: tuple[int, int],
    scale: float = 1.0,
    background: Image | None = None,
    background_samples: Sequence[Image] | Callable[[], Sequence[Image]] | None = None,
    progress: Callable[[int], None] | None = None,
    timings: StageTimes | None = None,
    pipeline: Pipeline = False,
    tracker_options: TrackerOptions | None = None,
    sample_shots: Sequence[int] | None = None,
    cuts: Sequence[int] = (),
) -> TrackResult:
    """Track frames (working resolution ``scale``) against a labelled reference, with the
    tracker tuned by ``tracker_options`` (:class:`coach_core.tracking.TrackerOptions`).

    The trial's background comes from ``background`` (a plate), else is estimated from
    ``background_samples`` (frames spread over the trial, or a function that reads them).
    ``sample_shots``, where the trial's cuts are known, gives the shot each sample is from
    (:func:`coach_core.background.shot_of`): a clip that cuts between scenes gets a background
    for each (:func:`estimate_shots`). ``cuts``, the first frame of each shot after the first,
    has the trajectories refined shot by shot (:func:`coach_core.tracking.track_descriptors`).
    ``timings``, when given, receives the seconds spent per stage. With ``pipeline`` (``True``
    or ``"thread"``), decoding and silhouette extraction run in a second thread, ahead of
    matching and transfer: on two cores about a fifth faster on the sample clip, once matrix
    products keep to one thread (``bench/mediapipe_compare.py``). With ``"process"`` they run
    in a second process (:mod:`coach_core.producer`), which reads the frames itself: ``frames``
    is then a :class:`coach_core.producer.FrameSource`; where no process can be started, the
    thread is used; the process also takes half the frames' second fits. As with any
    :mod:`multiprocessing` start but a fork, a script that asks for ``"process"`` guards its
    top level with ``if __name__ == "__main__":`` (the new process imports the script's module).
    Off by default, for callers that already run one tracking process per core.
    """
    producer = _start_producer(frames, cuts) if pipeline == "process" else None
    try:
        with _one_blas_thread():
            return _track_frames(
                reference, frames, producer, fps=fps, size=size, scale=scale,
                background=background, background_samples=background_samples,
                progress=progress, timings=timings, pipeline=bool(pipeline),
                tracker_options=tracker_options, sample_shots=sample_shots, cuts=cuts,
            )  # fmt: skip
    finally:
        if producer is not None:
            producer.close()


def _start_producer(
    frames: Iterable[Image] | FrameSource, cuts: Sequence[int] = ()
) -> DescribingProcess | None:
    """The process that cuts ``frames``' silhouettes, started; None where none can be."""
    if not isinstance(frames, FrameSource):
        raise InvalidInputError(
            "pipeline='process' reads the frames itself: give them as a FrameSource",
            field="frames",
        )
    try:
        return DescribingProcess(frames, cuts=tuple(cuts)).start()
    except (AssertionError, OSError) as error:
        # A daemonic process (some job runners' pools) may not start one of its own.
        logger.warning("silhouettes cut in a thread: no second process (%s)", error)
        return None


def _track_frames(
    reference: Reference,
    frames: Iterable[Image] | FrameSource,
    producer: DescribingProcess | None,
    *,
    fps: float,
    size: tuple[int, int],
    scale: float,
    background: Image | None,
    background_samples: Sequence[Image] | Callable[[], Sequence[Image]] | None,
    progress: Callable[[int], None] | None,
    timings: StageTimes | None,
    pipeline: bool,
    tracker_options: TrackerOptions | None,
    sample_shots: Sequence[int] | None,
    cuts: Sequence[int],
) -> TrackResult:
    """:func:`track_frames`, its silhouettes cut by ``producer`` when there is one."""
    clock = timings if timings is not None else StageTimes()
    tracker = reference.tracker(tracker_options)
    changes = ChangeCounter(cuts=cuts)

    def counted() -> ChangeCounter:
        """The frames' change counts: the process's, where it cut the silhouettes."""
        if producer is not None and producer.changes is not None:
            return producer.changes
        return changes

    setup = _background_setup(
        background, background_samples, clock, sample_shots, like=reference.scene
    )
    descriptors = (
        _described(
            frames() if isinstance(frames, FrameSource) else frames, setup, clock, changes,
            pipeline,
        )
        if producer is None
        else producer.descriptors(setup, clock)
    )  # fmt: skip
    result = track_descriptors(
        tracker,
        descriptors,
        fps=fps,
        size=size,
        to_output=1.0 / scale,
        progress=progress,
        timings=clock,
        # The process, done with the silhouettes, takes half the second fits.
        refitter=None if producer is None else producer.refit,
        cuts=cuts,
        motion_of=lambda joints: athlete_motion(counted().grids, joints, size),
    )
    changes = counted()
    with clock.measure("motion"):
        grids = changes.grids
        motion = athlete_motion(grids, result.joints, size)
        club = club_motion(grids, result.joints, size)
        repeated = repeated_frames(changes.raw)
        lagged = lagged_athlete_motion(changes, result.joints, size)
    return dataclasses.replace(
        result, motion=motion, club_motion=club, repeated=repeated, lagged_motion=lagged
    )


def _background_setup(
    background: Image | None,
    background_samples: Sequence[Image] | Callable[[], Sequence[Image]] | None,
    clock: StageTimes,
    sample_shots: Sequence[int] | None = None,
    like: tuple[Image, Image] | None = None,
) -> Plate | Estimated:
    """The trial's background: the plate given, or a model estimated from the samples (one
    per scene, where ``sample_shots`` says which shot each is from), each made consistent
    with the reference's plate and median, ``like``, where it is of the same scene."""
    if background is not None:
        return Plate(background)
    if background_samples is None:
        raise InvalidInputError("give a background plate or background samples", field="background")
    with clock.measure("background"):
        samples = background_samples() if callable(background_samples) else background_samples
        return estimate_shots(list(samples), sample_shots, like=like)


def estimate_shots(
    samples: Sequence[Image],
    shots: Sequence[int] | None = None,
    *,
    like: tuple[Image, Image] | None = None,
) -> Estimated:
    """The background of a trial, from samples spread over it: one model
    (:func:`background_from_frames`) or, in a clip that cuts between scenes, one per scene
    (:func:`coach_core.background.shot_groups`; ``shots`` gives each sample's shot, and
    without it the clip is taken for one shot); each made consistent with a reference's
    plate and median, ``like``, where it shows the same scene."""
    if not shots or len(set(shots)) < 2:
        return Estimated(*background_from_frames(samples, like=like))
    groups = shot_groups(samples, shots)
    plates = [background_from_frames([samples[i] for i in group], like=like) for group in groups]
    return Estimated(*plates[0], others=tuple(plates[1:]))


def background_model(
    setup: Plate | Estimated, stream: Iterator[Image]
) -> tuple[BackgroundModel | Shots, NDArray[np.bool_] | None, Iterator[Image]]:
    """The model ``stream``'s frames are cut against (a model per shot, for a clip that cuts
    between them), its static-scene mask, and the frames (all of them): a plate is fitted to
    the size of the first frame, read here."""
    if isinstance(setup, Estimated):
        if setup.others:
            return Shots([(setup.model, setup.static), *setup.others]), None, stream
        return setup.model, setup.static, stream
    first = next(stream, None)
    if first is None:
        raise InvalidInputError("the trial has no frame", field="video")
    model = BackgroundModel(_fitted_plate(setup.image, first.shape))
    return model, None, itertools.chain([first], stream)


def _described(
    frames: Iterable[Image],
    setup: Plate | Estimated,
    clock: StageTimes,
    changes: ChangeCounter,
    pipeline: bool,
) -> Iterator[SilhouetteDescriptor]:
    """The frames' descriptors cut here (in a second thread with ``pipeline``)."""
    model, static, stream = background_model(setup, clock.timed("decode", frames))
    descriptors = describe_frames(stream, model, static, timings=clock, changes=changes)
    return prefetch(descriptors) if pipeline else descriptors


_DONE = object()


def prefetch(items: Iterator[T], depth: int = 8) -> Iterator[T]:
    """Produce ``items`` in a background thread, up to ``depth`` ahead of the consumer.

    An exception in the producer is raised in the consumer, at the item where it happened.
    Abandoning the iterator stops the producer at its next item.
    """
    buffer: queue.Queue[Any] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def produce() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        buffer.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            buffer.put(_DONE)
        except BaseException as error:  # handed to the consumer, re-raised there
            buffer.put(error)

    worker = threading.Thread(target=produce, name="coach-prefetch", daemon=True)
    worker.start()
    try:
        while True:
            item = buffer.get()
            if item is _DONE:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        worker.join(timeout=5.0)


def track_video(
    path: str | os.PathLike[str],
    reference: Reference,
    *,
    background: Image | None = None,
    max_side: int | None = WORKING_SIZE,
    max_duration_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    timings: StageTimes | None = None,
    background_frames: int = 24,
    pipeline: Pipeline = False,
    tracker_options: TrackerOptions | None = None,
    spool_bytes: int = SPOOL_BYTES,
) -> TrackResult:
    """Track a trial video, streaming its frames (``tracker_options`` as :func:`track_frames`).

    The video is decoded once: probed, with every frame kept at the working size in a
    temporary file of at most ``spool_bytes`` (:func:`coach_core.video.probe_and_spool`) and,
    without a background plate, ``background_frames`` frames spread over the clip taken for the
    background estimate; the frames are then tracked from that file, which is removed after.
    A clip too long for the file is decoded again for tracking (and a third time for the
    samples, when its header's frame count is wrong). The spools of processes killed while
    they tracked are removed first. ``timings`` gets the first pass as ``probe``.
    """
    clock = timings if timings is not None else StageTimes()
    remove_stale_spools()  # those of a process killed while it tracked
    with clock.measure("probe"):
        info, samples, spooled = probe_and_spool(
            path, background_frames if background is None else 0, max_side=max_side,
            max_duration_s=max_duration_s, max_bytes=spool_bytes,
        )  # fmt: skip
    try:
        scale = working_scale(info.width, info.height, max_side)
        report = None if progress is None else (lambda done: progress(done, info.n_frames))
        source = FrameSource(os.fspath(path), max_side, spooled)
        shots = [shot_of(i, info.cuts) for i in sample_indices(info.n_frames, background_frames)]
        shots = shots[: len(samples)]
        if background is None and info.cuts:
            with clock.measure("background"):
                samples, shots = _samples_per_shot(source, info, samples, shots, background_frames)
        result = track_frames(
            reference,
            source if pipeline == "process" else source(),
            fps=info.fps,
            size=(info.width, info.height),
            scale=scale,
            background=background,
            background_samples=None if background is not None else samples,
            progress=report,
            timings=clock,
            pipeline=pipeline,
            tracker_options=tracker_options,
            sample_shots=shots,
            cuts=info.cuts,
        )
    finally:
        if spooled is not None:
            spooled.remove()
    n = result.joints.shape[0]
    times = np.asarray(info.times[:n], dtype=np.float64) if info.variable_rate else None
    return dataclasses.replace(result, times=times, warnings=info.warnings)


def _samples_per_shot(
    source: FrameSource,
    info: VideoInfo,
    samples: list[Image],
    shots: list[int],
    count: int,
    min_samples: int = 3,
) -> tuple[list[Image], list[int]]:
    """Background samples for a clip that cuts between shots, and the shot of each. Where two
    shots or more hold ``min_samples`` of the ``samples`` spread over the whole clip (an eighth
    of it, for 24), each of those keeps its own; one with fewer than half of ``count`` gets
    half of ``count`` spread over its own frames instead (a shot's few samples make a poorer
    plate). Otherwise the samples are as they are."""
    spread = sample_indices(info.n_frames, count)[: len(samples)]
    taken = dict(zip(spread, samples, strict=True))
    least = max(count // 2, min_samples)
    wanted: list[int] = []
    of_shot: list[int] = []
    for shot, (start, end) in enumerate(itertools.pairwise([0, *info.cuts, info.n_frames])):
        held = shots.count(shot)
        if held < min_samples:
            continue
        own = (
            [i for i, s in zip(spread, shots, strict=True) if s == shot]
            if held >= least
            else [start + i for i in sample_indices(end - start, least)]
        )
        wanted += own
        of_shot += [shot] * len(own)
    if len(set(of_shot)) < 2:
        return samples, shots
    missing = [i for i in wanted if i not in taken]
    if source.spooled is not None:
        missing = [i for i in missing if i < source.spooled.count]
        taken.update(zip(missing, source.spooled.read(missing), strict=True))
    else:
        again = iter_frames(source.path, max_side=source.max_side, only=missing)
        taken.update(zip(missing, again, strict=False))
    kept = [(taken[i], shot) for i, shot in zip(wanted, of_shot, strict=True) if i in taken]
    return [image for image, _ in kept], [shot for _, shot in kept]


def add_keyframe(reference: Reference, frame: int, image: Image) -> Reference:
    """``reference`` with frame ``frame`` made a key frame (unlabelled).

    ``image`` is that frame at full resolution, as decoded; it is brought to the working
    resolution as :func:`.video.iter_frames` brings every frame, and its silhouette is cut
    against the reference's own background plate, as its other key frames' were. Adding a
    frame that already is a key frame changes nothing.

    Raises
    ------
    InvalidInputError
        When ``frame`` is outside the clip, or shows no silhouette.
    """
    n_frames = reference.keyframes.association.size
    if not 0 <= frame < n_frames:
        raise InvalidInputError(
            f"frame {frame} is not in the clip (frames 0 to {n_frames - 1})", field="frame"
        )
    if frame in reference.descriptors:
        return reference
    height, width = reference.background.shape[:2]
    if image.shape[:2] != (height, width):
        image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    plate = _fitted_plate(reference.background, image.shape)
    with _one_blas_thread():
        silhouette = extract_silhouette(image, BackgroundModel(plate))
    if silhouette.points.shape[0] < 8:
        raise InvalidInputError(
            f"frame {frame} shows no athlete against the reference's background", field="frame"
        )
    keys = reference.keyframes
    indices = np.asarray(sorted({*keys.indices.tolist(), frame}), dtype=np.intp)
    association, distance = keys.association.copy(), keys.distance.copy()
    association[frame], distance[frame] = frame, 0.0
    keyframes = dataclasses.replace(
        keys,
        indices=indices,
        association=association,
        distance=distance,
        strength=association_strength(association >= 0),
    )
    descriptors = {**reference.descriptors, frame: SilhouetteDescriptor.of(silhouette)}
    return dataclasses.replace(reference, keyframes=keyframes, descriptors=descriptors)


def remove_keyframe(reference: Reference, frame: int) -> Reference:
    """``reference`` without key frame ``frame`` (and its labels).

    Frames it represented keep no association (-1) until the reference is proposed again.

    Raises
    ------
    InvalidInputError
        When ``frame`` is not a key frame, or is the last one.
    """
    keys = reference.keyframes
    if frame not in keys.indices.tolist():
        raise InvalidInputError(
            f"frame {frame} is not a key frame (key frames: {keys.indices.tolist()})",
            field="frame",
        )
    if keys.indices.size == 1:
        raise InvalidInputError("a reference keeps at least one key frame", field="frame")
    association = np.where(keys.association == frame, -1, keys.association)
    distance = np.where(keys.association == frame, np.inf, keys.distance)
    keyframes = dataclasses.replace(
        keys,
        indices=keys.indices[keys.indices != frame],
        association=association,
        distance=distance,
        strength=association_strength(association >= 0),
    )
    descriptors = {k: d for k, d in reference.descriptors.items() if k != frame}
    labels = {k: j for k, j in reference.labels.items() if k != frame}
    return dataclasses.replace(
        reference, keyframes=keyframes, descriptors=descriptors, labels=labels
    )


# --- labels -------------------------------------------------------------------------------


def keyframe_of(key: str, keyframes: Collection[int]) -> int:
    """The frame number a labels document's key ``key`` names ("12" or "012": 12).

    Raises
    ------
    LabelError
        If ``key`` is not a frame number, or not one of the ``keyframes`` (field
        ``keyframes.<key>``).
    """
    try:
        frame = int(key)
    except (TypeError, ValueError):
        raise LabelError(
            f"key frame id {key!r} is not a frame number", field=f"keyframes.{key}"
        ) from None
    if frame not in keyframes:
        raise LabelError(
            f"frame {frame} is not a key frame (key frames: {sorted(keyframes)})",
            field=f"keyframes.{key}",
        )
    return frame


def parse_labels(
    document: Mapping[str, Any], *, size: tuple[int, int], keyframes: Iterable[int]
) -> dict[int, FloatArray]:
    """Validate joint labels and return them as arrays.

    ``document`` is ``{"keyframes": {"<frame>": {"<joint name>": [x, y] or null, ...}, ...}}``;
    a joint left out or null is hidden in that key frame. Coordinates are full-resolution pixels
    and must lie inside the frame.

    Raises
    ------
    LabelError
        Naming the key frame and joint at fault.
    """
    if not isinstance(document, Mapping) or not isinstance(document.get("keyframes"), Mapping):
        raise LabelError('labels must be an object with a "keyframes" object', field="keyframes")
    allowed = {int(k) for k in keyframes}
    width, height = size
    out: dict[int, FloatArray] = {}
    for key, joints in document["keyframes"].items():
        frame = keyframe_of(key, allowed)
        if not isinstance(joints, Mapping):
            raise LabelError(
                f"key frame {frame}: joints must be an object", field=f"keyframes.{key}"
            )
        array = np.full((N_JOINTS, 2), np.nan)
        for name, point in joints.items():
            where = f"keyframes.{key}.{name}"
            if name not in JOINT_INDEX:
                raise LabelError(
                    f"unknown joint {name!r} (joints are: {', '.join(JOINT_NAMES)})", field=where
                )
            if point is None:
                continue
            if (
                not isinstance(point, list | tuple)
                or len(point) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in point)
            ):
                raise LabelError(f"{name} must be [x, y] or null, got {point!r}", field=where)
            x, y = float(point[0]), float(point[1])
            if not (0 <= x <= width - 1 and 0 <= y <= height - 1):
                raise LabelError(
                    f"{name} at ({x:g}, {y:g}) is outside the {width}x{height} frame", field=where
                )
            array[JOINT_INDEX[name]] = (x, y)
        out[frame] = array
    return out


def labels_document(labels: Mapping[int, FloatArray]) -> dict[str, Any]:
    """The JSON document of ``labels`` (inverse of parse_labels)."""
    return {
        "keyframes": {
            str(frame): {
                name: (
                    None
                    if not np.all(np.isfinite(joints[i]))
                    else [round(float(v), 2) for v in joints[i]]
                )
                for i, name in enumerate(JOINT_NAMES)
            }
            for frame, joints in sorted(labels.items())
        }
    }


# --- storage ------------------------------------------------------------------------------


def save_reference(reference: Reference, directory: str | os.PathLike[str]) -> Path:
    """Write a reference to a folder: reference.json, keyframes.npz, background.png, and
    flow.npy (the clip's frames for carrying labels) and median.png (the median its plate
    was made from) when the reference keeps them."""
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    keys = reference.keyframes
    meta = {
        "format": FORMAT_VERSION,
        "fps": reference.fps,
        "size": list(reference.size),
        "scale": reference.scale,
        "gamma": keys.gamma,
        "keyframes": [int(k) for k in keys.indices],
        "association": keys.association.tolist(),
        "strength": keys.strength.tolist(),
        "distance": [None if not np.isfinite(d) else round(float(d), 5) for d in keys.distance],
    }
    (folder / "reference.json").write_text(json.dumps(meta, indent=1))
    arrays: dict[str, NDArray[Any]] = {}
    for frame, descriptor in reference.descriptors.items():
        s = descriptor.silhouette
        arrays[f"{frame}_points"] = s.points
        arrays[f"{frame}_orientation"] = s.orientation
        arrays[f"{frame}_frame"] = np.array([*s.centre, s.scale, s.quality, *s.shift])
        if s.dense_points is not None and s.dense_orientation is not None:
            arrays[f"{frame}_dense_points"] = s.dense_points
            arrays[f"{frame}_dense_orientation"] = s.dense_orientation
    np.savez_compressed(folder / "keyframes.npz", allow_pickle=False, **arrays)
    cv2.imwrite(str(folder / "background.png"), reference.background)
    if reference.median is not None:
        cv2.imwrite(str(folder / "median.png"), reference.median)
    if reference.flow is not None:
        _save_flow(reference.flow, folder / "flow.npy")
    if reference.labels:
        (folder / "labels.json").write_text(json.dumps(labels_document(reference.labels), indent=1))
    return folder


def _save_flow(flow: FlowClip, path: Path) -> None:
    """Write the flow frames, unless they are read from ``path`` already. A new file replaces
    the old whole (a reader's memory map of the old one stays valid)."""
    frames = flow.frames
    if isinstance(frames, np.memmap) and frames.filename is not None:
        if path.exists() and Path(frames.filename).resolve() == path.resolve():
            return
    partial = path.with_name(f".{path.name}.partial")
    with partial.open("wb") as handle:
        np.save(handle, np.asarray(frames), allow_pickle=False)
    os.replace(partial, path)


def load_reference(
    directory: str | os.PathLike[str], *, labels: Mapping[str, Any] | None = None
) -> Reference:
    """Read a reference folder; labels from ``labels`` or else the folder's labels.json."""
    folder = Path(directory)
    meta_path = folder / "reference.json"
    if not meta_path.is_file():
        raise InvalidInputError(
            f"{folder} is not a reference folder (no reference.json)", field="reference"
        )
    meta = _json_file(meta_path, "reference")
    if not isinstance(meta, dict):
        raise InvalidInputError(
            f"{meta_path} is not a reference's description: it must be a JSON object",
            field="reference",
        )
    if meta.get("format") != FORMAT_VERSION:
        raise InvalidInputError(
            f"{meta_path} has unsupported format {meta.get('format')!r}", field="reference"
        )
    try:
        keys, descriptors, size, fps, scale = _reference_files(folder, meta)
    except (KeyError, IndexError, TypeError, ValueError, OSError, zipfile.BadZipFile) as error:
        # The folder's files are written by save_reference: what does not read is damaged.
        what = f"{error.args[0]} is missing" if isinstance(error, KeyError) else str(error)
        raise InvalidInputError(
            f"{folder} holds a damaged reference ({what}); propose its key frames again",
            field="reference",
        ) from None
    background = cv2.imread(str(folder / "background.png"), cv2.IMREAD_COLOR)
    if background is None:
        raise InvalidInputError(f"{folder} has no readable background.png", field="reference")
    median = None
    if (folder / "median.png").is_file():
        median = cv2.imread(str(folder / "median.png"), cv2.IMREAD_COLOR)
        if median is None or median.shape != background.shape:
            raise InvalidInputError(
                f"{folder}/median.png is damaged (not the size of background.png); propose the "
                "key frames again",
                field="reference",
            )
    if labels is None and (folder / "labels.json").is_file():
        labels = _json_file(folder / "labels.json", "labels")
    parsed = parse_labels(labels, size=size, keyframes=keys.indices) if labels is not None else {}
    flow = None
    if (folder / "flow.npy").is_file():
        try:
            frames = np.load(folder / "flow.npy", mmap_mode="r", allow_pickle=False)
            flow = FlowClip(frames, frames.shape[2] / size[0])
        except (IndexError, ValueError, OSError):
            raise InvalidInputError(
                f"{folder}/flow.npy is damaged (not the frames this reference was saved with); "
                "propose the key frames again",
                field="reference",
            ) from None
    return Reference(
        fps=fps,
        size=size,
        scale=scale,
        background=background,
        keyframes=keys,
        descriptors=descriptors,
        labels=parsed,
        flow=flow,
        median=median,
    )


def _reference_files(
    folder: Path, meta: dict[str, Any]
) -> tuple[KeyFrameSet, dict[int, SilhouetteDescriptor], tuple[int, int], float, float]:
    """What a reference folder's reference.json and keyframes.npz hold: its key frames with
    their descriptors, size, frame rate and working scale."""
    keys = KeyFrameSet(
        indices=np.asarray(meta["keyframes"], dtype=np.intp),
        association=np.asarray(meta["association"], dtype=np.intp),
        strength=np.asarray(meta["strength"], dtype=np.intp),
        distance=np.asarray([np.inf if d is None else d for d in meta["distance"]], dtype=float),
        gamma=float(meta["gamma"]),
    )
    n_frames = keys.association.size
    if not (keys.strength.size == keys.distance.size == n_frames) or keys.association.ndim != 1:
        raise ValueError("association, strength and distance must give one value per frame")
    if keys.indices.size == 0 or keys.indices.min() < 0 or keys.indices.max() >= n_frames:
        raise ValueError(f"keyframes must be frames of the clip (0 to {n_frames - 1})")
    if len(meta["size"]) != 2:
        raise ValueError(f"size must be [width, height], got {meta['size']!r}")
    size = (int(meta["size"][0]), int(meta["size"][1]))
    fps, scale = float(meta["fps"]), float(meta["scale"])
    if min(size) < 1 or not (0 < fps < np.inf and 0 < scale < np.inf):
        raise ValueError(f"size {size}, fps {fps} and scale {scale} must be positive and finite")
    archive = folder / "keyframes.npz"
    if not zipfile.is_zipfile(archive):
        raise ValueError("keyframes.npz is not a NumPy archive")
    with np.load(archive, allow_pickle=False) as data:
        descriptors = {}
        for frame in keys.indices.tolist():
            if f"{frame}_frame" not in data:
                raise ValueError(f"keyframes.npz holds nothing of key frame {frame}")
            values = data[f"{frame}_frame"]
            silhouette = Silhouette(
                points=data[f"{frame}_points"],
                orientation=data[f"{frame}_orientation"],
                centre=values[:2].copy(),
                scale=float(values[2]),
                quality=float(values[3]),
                shift=(float(values[4]), float(values[5])),
                # Folders written before the dense sample existed fit on the matching sample.
                dense_points=data[f"{frame}_dense_points"]
                if f"{frame}_dense_points" in data
                else None,
                dense_orientation=(
                    data[f"{frame}_dense_orientation"]
                    if f"{frame}_dense_orientation" in data
                    else None
                ),
            )
            descriptors[frame] = SilhouetteDescriptor.of(silhouette)
    return keys, descriptors, size, fps, scale


def _json_file(path: Path, field: str) -> Any:
    try:
        return json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InvalidInputError(f"{path} is not valid JSON ({error})", field=field) from None
