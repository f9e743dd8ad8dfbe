"""A trial's silhouettes cut in a process of their own, ahead of the matching that reads them.

Tracking a frame has two halves of about the same cost: decoding it and cutting its silhouette
and descriptors, which need nothing but the frame and the background; then matching it to the
key frames and fitting the skeleton, which need the tracker. A second *thread* for the first
half (:func:`coach_core.reference.prefetch`) gains little in CPython, since most of the work is
small NumPy operations that hold the interpreter lock. A second *process* runs the first half
truly alongside: it opens the clip itself (:class:`FrameSource`), so that only the descriptors
cross between the two, pickled through a bounded queue. The results are the same as on one
thread, to the bit (``tests/test_tracking.py``).

The process is not forked from the caller: OpenCV's and BLAS's thread pools do not survive a fork,
and the caller (a service's worker) may hold threads of its own. It is forked from a server
process instead, which does nothing else (:func:`_context`).
"""

from __future__ import annotations

import multiprocessing
import queue
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from multiprocessing import forkserver
from multiprocessing.connection import Connection
from multiprocessing.context import ForkServerContext, SpawnContext
from multiprocessing.process import BaseProcess
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .motion import ChangeCounter
from .shape_matching import SilhouetteDescriptor
from .silhouettes import BackgroundModel, ShotModel
from .tracking import KeyFrameTracker, RefitJob, StageTimes
from .video import SpooledFrames, iter_frames

Image = NDArray[np.uint8]


@dataclass(frozen=True)
class FrameSource:
    """A clip's frames as :func:`coach_core.video.iter_frames` decodes them, read afresh at
    each call: what another process can open by itself. With ``spooled``, the same frames
    kept when the clip was probed (:func:`coach_core.video.probe_and_spool`), read from there
    instead of decoded again."""

    path: str
    max_side: int | None = None
    spooled: SpooledFrames | None = None

    def __call__(self) -> Iterator[Image]:
        if self.spooled is not None:
            return self.spooled()
        return iter_frames(self.path, max_side=self.max_side)


@dataclass(frozen=True)
class Plate:
    """A background plate, fitted to the frames' size once the first is decoded."""

    image: Image


@dataclass(frozen=True)
class Estimated:
    """A background model estimated from samples of the clip, and its static-scene mask; and,
    in a clip that cuts between shots, those of its other shots (:class:`Shots`)."""

    model: BackgroundModel
    static: NDArray[np.bool_] | None
    others: tuple[ShotModel, ...] = ()


def _describe(
    source: FrameSource, channel: Connection, n_points: int, cuts: tuple[int, ...]
) -> None:  # pragma: no cover - runs in the second process, checked through its results
    """The producing process: receives the background, sends the frames' descriptors."""
    from threadpoolctl import threadpool_limits

    from .reference import background_model, describe_frames

    try:
        with threadpool_limits(limits=1, user_api="blas"):
            background = channel.recv()
            clock = StageTimes()
            changes = ChangeCounter(cuts=cuts)
            model, static, stream = background_model(background, clock.timed("decode", source()))
            for descriptor in describe_frames(
                stream, model, static, n_points=n_points, timings=clock, changes=changes,
                workers=2,
            ):  # fmt: skip
                channel.send(("frame", descriptor))
            channel.send(("done", changes, clock.seconds))
            # Idle now, while the caller fits the frames a second time: a share of those fits
            # (DescribingProcess.refit), until the caller closes the pipe.
            while True:
                tracker, jobs = channel.recv()
                channel.send(("fits", [tracker.refit(*job) for job in jobs]))
    except (BrokenPipeError, EOFError):
        return  # the consumer is gone
    except BaseException as error:  # handed to the consumer, raised there
        channel.send(("error", error))
    finally:
        channel.close()


def _context() -> ForkServerContext | SpawnContext:
    """Processes forked from a server process that has this module loaded: a fork of a
    single-threaded process, safe for OpenCV and BLAS, and quick (the server is started, and
    imports NumPy, OpenCV and SciPy, once per process that tracks; each trial's process then
    starts in milliseconds, where a spawned one would import them again, for about a second).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return SpawnContext()
    context = ForkServerContext()
    context.set_forkserver_preload([__name__])
    return context


def warm_up() -> None:
    """Start the server process now, so that it has its modules loaded by the first trial
    (for a worker process, at its start)."""
    if isinstance(_context(), ForkServerContext):
        forkserver.ensure_running()


@dataclass
class DescribingProcess:
    """Cuts the silhouettes of ``source``'s frames in a process of its own.

    Started at once, so that the process is ready while the caller estimates the background;
    :meth:`descriptors` then hands it the background and yields the descriptors in order. A
    thread of the caller's receives them from a pipe, at most ``depth`` ahead of the consumer
    (the process waits beyond that). A pipe rather than a multiprocessing queue: it needs no
    named semaphores, which a killed worker would leave for the system to sweep. Once all are
    yielded, ``changes`` holds the frames' change counts
    (:class:`coach_core.motion.ChangeCounter`) and the stage times are added to the caller's
    clock. The process then stays, to take a share of the frames' second fits (:meth:`refit`),
    until :meth:`close`.
    """

    source: FrameSource
    n_points: int = 200
    depth: int = 16
    #: The clip's cuts (the first frame of each shot after the first), for the change counts.
    cuts: tuple[int, ...] = ()
    changes: ChangeCounter | None = None
    _process: BaseProcess | None = field(default=None, repr=False)
    _channel: Connection | None = field(default=None, repr=False)
    _finished: bool = field(default=False, repr=False)
    _stop: threading.Event = field(default_factory=threading.Event, repr=False)

    def start(self) -> DescribingProcess:
        context = _context()
        ours, theirs = context.Pipe()
        self._channel = ours
        self._process = context.Process(
            target=_describe, args=(self.source, theirs, self.n_points, self.cuts),
            name="coach-silhouettes", daemon=True,
        )  # fmt: skip
        try:
            self._process.start()
        finally:
            theirs.close()  # the child holds its own end: its exit ends our reads
        return self

    def _receive(self, channel: Connection, buffer: queue.Queue[Any]) -> None:
        """The reader thread: messages from the pipe into ``buffer``, then an end mark."""
        try:
            while not self._stop.is_set():
                message = channel.recv()
                while not self._stop.is_set():
                    try:
                        buffer.put(message, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if message[0] != "frame":
                    return
        except (EOFError, OSError):
            buffer.put(("ended",))

    def descriptors(
        self, background: Plate | Estimated, timings: StageTimes
    ) -> Iterator[SilhouetteDescriptor]:
        """The frames' descriptors, in order (the process's errors raised here)."""
        process, channel = self._process, self._channel
        if process is None or channel is None:
            raise RuntimeError("the silhouettes' process was not started")
        buffer: queue.Queue[Any] = queue.Queue(maxsize=self.depth)
        reader = threading.Thread(
            target=self._receive, args=(channel, buffer), name="coach-silhouettes-reader",
            daemon=True,
        )  # fmt: skip
        try:
            try:
                channel.send(background)
            except OSError:  # the pipe is closed: the process is gone already
                try:  # its own error, if it sent one before it went
                    message = channel.recv() if channel.poll(1.0) else None
                except (EOFError, OSError):
                    message = None
                if message is not None and message[0] == "error":
                    raise message[1] from None
                process.join(timeout=5.0)
                raise RuntimeError(
                    f"the process cutting the silhouettes ended (exit code {process.exitcode}) "
                    "before the clip's first frame"
                ) from None
            reader.start()
            while True:
                message = buffer.get()
                kind = message[0]
                if kind == "frame":
                    yield message[1]
                elif kind == "error":
                    raise message[1]
                elif kind == "done":
                    self.changes = message[1]
                    self._finished = True
                    for stage, seconds in message[2].items():
                        timings.add(stage, seconds)
                    return
                else:
                    process.join(timeout=5.0)
                    raise RuntimeError(
                        f"the process cutting the silhouettes ended (exit code "
                        f"{process.exitcode}) before the clip's last frame"
                    )
        finally:
            if not self._finished:
                self.close()
            if reader.is_alive():
                reader.join(timeout=5.0)

    def refit(
        self, tracker: KeyFrameTracker, jobs: list[RefitJob]
    ) -> list[tuple[NDArray[np.float64], float]]:
        """The second fits of ``jobs`` (:meth:`KeyFrameTracker.refit`, in order): the later
        half in the process, which has cut every silhouette by then, the rest here meanwhile.
        Where the process is gone, all are fitted here."""

        def here(share: list[RefitJob]) -> list[tuple[NDArray[np.float64], float]]:
            return [tracker.refit(*job) for job in share]

        channel = self._channel
        half = len(jobs) // 2
        if not self._finished or channel is None or half == 0:
            return here(jobs)
        try:
            channel.send((tracker, jobs[half:]))
        except OSError:
            return here(jobs)
        ours = here(jobs[:half])
        try:
            kind, theirs = channel.recv()
        except (EOFError, OSError):
            return ours + here(jobs[half:])
        if kind == "error":
            raise theirs
        fits: list[tuple[NDArray[np.float64], float]] = theirs
        return ours + fits

    def close(self) -> None:
        """Stop the process: let it end once it has sent everything, else at once (the consumer
        gave up early, or the caller failed before reading)."""
        self._stop.set()
        process, self._process = self._process, None
        if process is None:
            return
        if self._channel is not None:
            # A process that has sent everything waits for work: the pipe's end is its end.
            self._channel.close()
        if self._finished:
            process.join(timeout=5.0)
        if process.is_alive():
            process.terminate()
            process.join(timeout=5.0)
