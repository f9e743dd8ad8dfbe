"""Video input: probing metadata, and frames streamed one at a time or read whole in one pass."""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import itertools
import os
import sys
import tempfile
from collections import deque
from collections.abc import Callable, Container, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

# FFmpeg inside OpenCV (its MPEG-4 writer here, and any capture a caller opens) prints every
# complaint to the terminal; what matters reaches the user as this module's errors and warnings
# instead. Read when OpenCV first opens a video, so a user's own setting is kept.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import av
import cv2
import numpy as np
from numpy.typing import NDArray

from .background import CutDetector, thumbnail
from .errors import (
    CorruptVideoError,
    EmptyVideoError,
    InvalidInputError,
    NotAVideoError,
    VideoError,
    VideoTooLargeError,
    VideoTooLongError,
)

# Leading bytes of the containers phones and cameras write; used only to tell a damaged video
# ("corrupt") from a file that never was one ("not a video").
_CONTAINER_SIGNATURES: tuple[tuple[int, bytes], ...] = (
    (4, b"ftyp"),  # MP4, MOV, 3GP
    (0, b"RIFF"),  # AVI
    (0, b"\x1a\x45\xdf\xa3"),  # Matroska, WebM
    (0, b"\x00\x00\x01\xba"),  # MPEG-PS
    (0, b"\x47"),  # MPEG-TS (sync byte)
    (0, b"OggS"),
)


@dataclass(frozen=True)
class VideoInfo:
    """What a video is, as decoded.

    Attributes
    ----------
    path : str
    fps : float
        Frames per second: the container's declared rate, or for a variable-rate clip the mean
        rate of its timestamps.
    width, height : int
        Size in pixels of the decoded (display-oriented) frames.
    n_frames : int
        Frames that actually decode, counted by decoding.
    declared_frames : int
        Frame count the container claims (0 when it claims none).
    rotation : int
        Display rotation in degrees from the container's metadata; frames are delivered upright.
    times : tuple of float
        Presentation time of each decoded frame, seconds from the first one (the stream's own
        timestamps; ``index / fps`` where the stream carries none that can be used).
    variable_rate : bool
        True when the frames are not evenly spaced in time (phones record so in low light).
    warnings : tuple of str
        What was wrong with the file and was worked around (a header's wrong frame count, unusable
        timestamps), in words for the user.
    cuts : tuple of int
        The first frame of each shot after the first, where the clip cuts to another
        (:class:`coach_core.background.CutDetector`); looked for by :func:`probe_and_spool`
        only, empty otherwise.
    """

    path: str
    fps: float
    width: int
    height: int
    n_frames: int
    declared_frames: int
    rotation: int
    times: tuple[float, ...] = ()
    variable_rate: bool = False
    warnings: tuple[str, ...] = ()
    cuts: tuple[int, ...] = ()

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps if self.fps > 0 else 0.0


def frame_times(
    stamps_ms: NDArray[np.float64], fps: float, *, tolerance: float = 0.1,
    stray_share: float = 0.05,
) -> tuple[NDArray[np.float64], bool, str | None]:  # fmt: skip
    """Frame times in seconds from the stream's timestamps, whether they vary, and a warning.

    ``stamps_ms`` are the decoder's presentation times in milliseconds, one per decoded frame.
    They are used when they increase strictly; otherwise (a stream without usable timestamps)
    the times are ``index / fps`` and the warning says so. The rate counts as variable when more
    than ``stray_share`` of the frame intervals stray from their median by more than
    ``tolerance`` of it.
    """
    n = stamps_ms.size
    even = np.arange(n, dtype=np.float64) / fps
    if n < 2:
        return even, False, None
    steps = np.diff(stamps_ms)
    if not np.all(np.isfinite(stamps_ms)) or np.any(steps <= 0):
        return even, False, "the stream's timestamps do not increase; frames are timed at 1/fps"
    times = (stamps_ms - stamps_ms[0]) / 1000.0
    typical = float(np.median(steps))
    stray = np.abs(steps / typical - 1.0) > tolerance
    return times, bool(stray.mean() > stray_share), None


def _looks_like_container(path: Path) -> bool:
    try:
        with path.open("rb") as handle:
            head = handle.read(16)
    except OSError:
        return False
    return any(head[offset : offset + len(sig)] == sig for offset, sig in _CONTAINER_SIGNATURES)


#: Frames of more pixels than this (1440x1280) are converted to colour at the working size in
#: FFmpeg's scaler (area averaging): from about there, the frame converted whole and shrunk
#: (:func:`shrink`) costs more. Measured on real clips (ms a frame, whole and shrunk against
#: the scaler): 1920x1080, 1.76 against 0.81; 962x1710, 0.73 against 0.64 (left whole: too
#: little gain for a change of its pixels, which once moved ``bench/real_clips.py``'s slowed
#: copy from 38 key frames to 35 and its tempo 12% off the original's); 1280x720, 0.33 against
#: 0.44. The two differ by about a grey level on average. The scaler is faster on frames
#: shrunk by less than half too (866x1080: 2.17 against 1.47 ms), but on the 480x1040 screen
#: recording of ``bench/real_clips.py`` its pictures cost 4 to 10 points of agreement with
#: MediaPipe at each count of background samples where that clip tracked well: those stay
#: with OpenCV's area filter.
SCALER_PIXELS = 1440 * 1280

#: Frames a decoding pass hands to its converting thread before it takes the first back.
_CONVERT_AHEAD = 4


class _Decoder:
    """One decoding pass over a file's video stream, with FFmpeg's decoders (PyAV), their frame
    threads on: the same decoder and colour conversion as OpenCV's capture, to the bit, for
    less time a frame on large clips, and the frame size known from the header before any
    decoding.

    Pictures are converted whole and shrunk (:func:`shrink`), or converted straight to the
    working size in FFmpeg's scaler where that costs less (:data:`SCALER_PIXELS`). The
    stream's display rotation is applied after the shrink, so frames come upright.
    """

    def __init__(self, path: Path) -> None:
        if not path.is_file():
            raise NotAVideoError(f"no such file: {path}", field="video")
        if path.stat().st_size == 0:
            raise EmptyVideoError(f"{path.name} is an empty file (0 bytes)", field="video")
        try:
            # A title or comment tag in another encoding than UTF-8 (as some phones and
            # editors write them) is no reason to refuse the video: its bytes are replaced.
            self.container = av.open(str(path), metadata_errors="replace")
        except av.error.FFmpegError as error:
            raise _unopenable(path) from error
        if not self.container.streams.video:
            self.container.close()
            raise _unopenable(path)
        self.stream = self.container.streams.video[0]
        self.stream.thread_type = "AUTO"
        self.fps = float(self.stream.guessed_rate or 0.0)
        self.declared = self._declared_frames()
        context = self.stream.codec_context
        #: The coded size the header states (0 when it states none), before any decoding.
        self.header_size = (int(context.width or 0), int(context.height or 0))

    def _declared_frames(self) -> int:
        if self.stream.frames:
            return int(self.stream.frames)
        # No count in the header: the duration times the rate, as players estimate it.
        if self.container.duration:
            seconds = self.container.duration / av.time_base
        elif self.stream.duration and self.stream.time_base:
            seconds = float(self.stream.duration * self.stream.time_base)
        else:
            return 0
        return int(np.floor(seconds * self.fps + 0.5))

    def frames(self) -> Iterator[Any]:
        """The decoded frames, in order. A packet that fails to decode is passed over, as
        players do; a stream that ends (or breaks off) ends them, after the frames the
        decoder's threads still hold."""
        try:
            for packet in self.container.demux(self.stream):
                try:
                    yield from packet.decode()
                except av.error.InvalidDataError:
                    continue
        except av.error.FFmpegError:  # the file breaks off: what was decoded is still there
            try:
                yield from self.stream.codec_context.decode(None)
            except av.error.FFmpegError:
                return

    def picture(self, frame: Any, max_side: int | None) -> NDArray[np.uint8] | None:
        """``frame`` as an upright BGR image, its longer side brought to ``max_side``
        (:func:`shrink`; in FFmpeg's scaler, for a frame of over :data:`SCALER_PIXELS`);
        None when it carries no picture that converts."""
        width, height = int(frame.width), int(frame.height)
        scale = working_scale(width, height, max_side)
        size = (round(width * scale), round(height * scale))
        try:
            if scale != 1.0 and width * height > SCALER_PIXELS:
                image: NDArray[np.uint8] = frame.reformat(
                    width=size[0], height=size[1], format="bgr24", interpolation="AREA"
                ).to_ndarray()
            else:
                image = frame.to_ndarray(format="bgr24")
                if scale != 1.0:
                    image = shrink(image, size)
        except (av.error.FFmpegError, ValueError):
            return None
        return _upright(image, frame)

    def thumbnail(self, frame: Any, side: int) -> NDArray[np.uint8] | None:
        """``frame`` as a BGR picture whose longer side is ``side`` pixels, upright, scaled by
        area in the decoder (a fraction of a millisecond for a 1080p frame); None where it
        has no picture."""
        width, height = int(frame.width), int(frame.height)
        factor = side / max(width, height)
        try:
            small = frame.reformat(
                width=max(round(width * factor), 1), height=max(round(height * factor), 1),
                format="bgr24", interpolation="AREA",
            ).to_ndarray()  # fmt: skip
        except (av.error.FFmpegError, ValueError):
            return None
        return _upright(small, frame)

    def close(self) -> None:
        self.container.close()


def _quarter_turns(frame: Any) -> int:
    """Quarter turns anticlockwise that bring ``frame`` upright (its display matrix)."""
    return (int(frame.rotation or 0) // 90) % 4


def _upright(image: NDArray[np.uint8], frame: Any) -> NDArray[np.uint8]:
    """``image``, a picture of ``frame``, turned as the frame's display matrix says."""
    turns = _quarter_turns(frame)
    return np.ascontiguousarray(np.rot90(image, turns)) if turns else image


def _unopenable(path: Path) -> VideoError:
    if _looks_like_container(path):
        return CorruptVideoError(
            f"{path.name} has a video container header but cannot be opened: the file is "
            "truncated or corrupt",
            field="video",
        )
    return NotAVideoError(
        f"{path.name} is not a video this service can decode (allowed: MP4/MOV, AVI, "
        "Matroska/WebM, MPEG)",
        field="video",
    )


#: The working size: frames are decoded with their longer side scaled down to it (never up). The
#: engine's tuning (edge thresholds, point counts, tolerances in pixels) is set at this size;
#: the CLI, the pipeline and the service's setting default to it.
WORKING_SIZE = 640


def working_scale(width: int, height: int, max_side: int | None) -> float:
    """Scale factor that brings a ``width`` x ``height`` frame's longer side to ``max_side``.

    Never enlarges: returns 1.0 when ``max_side`` is None or the frame is already small enough.
    """
    if max_side is None or max(width, height) <= max_side:
        return 1.0
    return max_side / max(width, height)


def shrink(image: NDArray[Any], size: tuple[int, int]) -> NDArray[Any]:
    """``image`` reduced to ``size`` (width, height), with the geometry of
    ``cv2.resize(image, size, interpolation=cv2.INTER_AREA)`` and nearly its pixels, faster.

    OpenCV's area filter is fast for whole factors only: at 962x1710 to 360x640 (2.67x) it cost
    5 ms a frame, more than decoding it. So the image is first averaged over whole k x k blocks
    (k the whole part of the factor, the fast path), then brought to ``size`` by a bilinear warp
    of what is left (under 1.5x, where bilinear sampling still reads every pixel), with pixel
    centres mapped exactly as the direct resize maps them: 0.6 ms for that frame, and within a
    grey level of the direct filter on average.
    """
    height, width = image.shape[:2]
    factor = int(min(width / size[0], height / size[1]))
    if factor < 2:
        resized: NDArray[Any] = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        return resized
    rows, cols = height // factor, width // factor
    boxed = cv2.resize(
        image[: rows * factor, : cols * factor], (cols, rows), interpolation=cv2.INTER_AREA
    )
    if (cols * factor, rows * factor) == (width, height) and (cols, rows) == size:
        return np.asarray(boxed)  # a whole factor: the warp below would copy it pixel for pixel
    # Block j covers source pixels factor * j to factor * j + factor - 1 (centre factor * j +
    # (factor - 1) / 2); output pixel x has its centre at (x + 0.5) / scale - 0.5 in the source.
    sx, sy = size[0] / width, size[1] / height
    warp = np.array(
        [[factor * sx, 0.0, 0.5 * factor * sx - 0.5], [0.0, factor * sy, 0.5 * factor * sy - 0.5]]
    )
    warped: NDArray[Any] = cv2.warpAffine(
        boxed, warp, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return warped


def probe_video(
    path: str | os.PathLike[str],
    *,
    max_duration_s: float | None = None,
    max_pixels: int | None = None,
    max_frames: int | None = None,
) -> VideoInfo:
    """Read a video's metadata and count the frames that really decode.

    Parameters
    ----------
    path : path-like
    max_duration_s : float, optional
        Longest accepted clip, in seconds of video time.
    max_pixels : int, optional
        Largest accepted frame, ``width * height``.
    max_frames : int, optional
        Largest accepted number of frames.

    Raises
    ------
    NotAVideoError, CorruptVideoError, EmptyVideoError, VideoTooLongError, VideoTooLargeError
    """
    info, _ = _scan(
        Path(path), max_duration_s=max_duration_s, max_pixels=max_pixels, max_frames=max_frames
    )
    return info


def read_video(
    path: str | os.PathLike[str],
    *,
    max_side: int | None = None,
    max_duration_s: float | None = None,
    max_pixels: int | None = None,
    max_frames: int | None = None,
) -> tuple[VideoInfo, list[NDArray[np.uint8]]]:
    """:func:`probe_video` and every frame, as :func:`iter_frames` gives them, in one decoding
    pass: for a clip that is held in memory whole (a reference). Like :func:`iter_frames`,
    the frames stop at the first that decodes without a picture."""
    info, frames = _scan(
        Path(path), max_duration_s=max_duration_s, max_pixels=max_pixels,
        max_frames=max_frames, keep=lambda _: range(sys.maxsize), max_side=max_side,
    )  # fmt: skip
    return info, [frames[i] for i in sorted(frames)]


def sample_indices(n_frames: int, count: int) -> list[int]:
    """``count`` frame indices spread evenly over a clip of ``n_frames`` (all when it has fewer),
    the first and, for two or more, the last included."""
    if n_frames <= 0 or count <= 0:
        return []
    spread = np.linspace(0, n_frames - 1, min(count, n_frames)).round().astype(int)
    return sorted(set(spread.tolist()))


def probe_and_sample(
    path: str | os.PathLike[str],
    count: int,
    *,
    max_side: int | None = None,
    max_duration_s: float | None = None,
) -> tuple[VideoInfo, list[NDArray[np.uint8]]]:
    """:func:`probe_video` and ``count`` frames spread over the clip (:func:`sample_indices`),
    as :func:`iter_frames` gives them.

    The frames are taken during the probe's own pass where the header's frame count is right
    (the spread then falls on the same frames); where it is wrong, they are read again once the
    true count is known.
    """
    if count < 1:
        raise InvalidInputError(f"count must be at least 1, got {count}", field="count")
    source = Path(path)
    info, frames = _scan(
        source, max_duration_s=max_duration_s, max_side=max_side,
        keep=lambda declared: set(sample_indices(declared, count)),
    )  # fmt: skip
    return info, _samples(source, info, frames, count, max_side)


def _samples(
    source: Path,
    info: VideoInfo,
    frames: dict[int, NDArray[np.uint8]],
    count: int,
    max_side: int | None,
) -> list[NDArray[np.uint8]]:
    """The ``count`` frames spread over the clip, from ``frames`` (taken by the header's
    count) where they are the right ones, else read again."""
    wanted = sample_indices(info.n_frames, count)
    if not set(wanted) <= set(frames):
        again = iter_frames(source, max_side=max_side, only=wanted)
        frames = dict(zip(wanted, again, strict=False))
    return [frames[i] for i in wanted if i in frames]


#: The name a spool's file starts with, in the temporary folder.
SPOOL_PREFIX = "coach-frames-"
#: Most bytes a spool holds (:func:`probe_and_spool`): 51 s of 640x360 frames at 30 fps.
SPOOL_BYTES = 1 << 30
#: The spools this process holds, by path: the descriptor that keeps each one locked.
_HELD: dict[str, int] = {}


def probe_and_spool(
    path: str | os.PathLike[str],
    count: int,
    *,
    max_side: int | None = None,
    max_duration_s: float | None = None,
    max_bytes: int = SPOOL_BYTES,
    directory: str | os.PathLike[str] | None = None,
) -> tuple[VideoInfo, list[NDArray[np.uint8]], SpooledFrames | None]:
    """:func:`probe_and_sample` that also keeps every frame, as :func:`iter_frames` gives
    them, in a file of their raw pixels for one more reading (:class:`SpooledFrames`): a clip
    tracked this way is decoded once, where probing it and then streaming it decodes it twice
    (the larger the source, the more that costs; a 4K frame takes longer to decode than to
    track).

    The file (in ``directory``, the system's temporary folder by default) holds at most
    ``max_bytes``: for a clip whose header declares more frames than that or whose frames
    outgrow it, one whose frames change size or whose first frame has no picture, or where the
    file cannot be written (no such folder, a full disk), None is returned in place of the
    spool, which is removed, and the frames are streamed from the video as before. ``count``
    may be 0 (no samples). The caller removes the spool (:meth:`SpooledFrames.remove`) once
    read. The info's ``cuts`` say where the clip cuts to another shot.
    """
    if count < 0:
        raise InvalidInputError(f"count must be at least 0, got {count}", field="count")
    source = Path(path)
    try:
        spool: FrameSpool | None = FrameSpool(max_bytes, directory)
    except OSError:  # no temporary folder to write to: the clip is streamed again
        spool = None
    cuts = CutDetector()
    try:
        info, frames = _scan(
            source, max_duration_s=max_duration_s, max_side=max_side, spool=spool,
            keep=lambda declared: set(sample_indices(declared, count)), cuts=cuts,
        )  # fmt: skip
        spooled = None if spool is None else spool.finish()
    except BaseException:
        if spool is not None:
            spool.discard()
        raise
    info = dataclasses.replace(info, cuts=tuple(cuts.cuts))
    if spooled is None:
        return info, _samples(source, info, frames, count, max_side), None
    wanted = [i for i in sample_indices(info.n_frames, count) if i < spooled.count]
    try:
        return info, spooled.read(wanted), spooled
    except BaseException:
        spooled.remove()
        raise


def remove_stale_spools(directory: str | os.PathLike[str] | None = None) -> int:
    """Remove the spools (:class:`FrameSpool`) in ``directory`` (the system's temporary folder
    by default) that no process holds any more: those of a process killed while it tracked.
    A spool is locked (``flock``) from its creation until it is removed, so a live one, in this
    process or another, is left alone. Returns how many were removed."""
    folder = Path(directory if directory is not None else tempfile.gettempdir())
    removed = 0
    for path in folder.glob(f"{SPOOL_PREFIX}*.raw"):
        if str(path) in _HELD:
            continue
        try:
            handle = os.open(path, os.O_RDONLY)
        except OSError:  # removed meanwhile, or not ours to read
            continue
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            path.unlink()
            removed += 1
        except OSError:  # held by a live process (or not ours to remove)
            continue
        finally:
            os.close(handle)
    return removed


def _release(path: str) -> None:
    """Remove the spool at ``path`` and let go of its lock."""
    Path(path).unlink(missing_ok=True)
    handle = _HELD.pop(path, None)
    if handle is not None:
        os.close(handle)


class FrameSpool:
    """Frames of one size written one after another to a temporary file, up to
    ``max_bytes`` (:func:`probe_and_spool`); :meth:`finish` gives them for reading."""

    def __init__(self, max_bytes: int, directory: str | os.PathLike[str] | None = None) -> None:
        # Locked before it takes a spool's name, so that no sweep (remove_stale_spools) ever
        # sees it unlocked; the lock lives on in a copy of the descriptor once writing is done.
        handle, partial = tempfile.mkstemp(prefix=".coach-spooling-", suffix=".raw", dir=directory)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX)
            name = os.path.join(os.path.dirname(partial), SPOOL_PREFIX + partial.rsplit("-", 1)[1])
            os.rename(partial, name)
        except OSError:
            os.close(handle)
            Path(partial).unlink(missing_ok=True)
            raise
        _HELD[name] = os.dup(handle)
        self.path = name
        self._file: Any = os.fdopen(handle, "wb")
        self._max_bytes = max_bytes
        self._shape: tuple[int, ...] | None = None
        self._count = 0
        self._usable = True
        self._expected = 0

    def expect(self, frames: int) -> None:
        """The frames the clip's header declares: where they would not fit, nothing is
        written (rather than the limit's worth, then given up)."""
        self._expected = max(int(frames), 0)

    def add(self, image: NDArray[np.uint8]) -> bool:
        """Write ``image``; False (and nothing kept from then on) once the frames would exceed
        the limit (or the frames expected would) or change size."""
        if not self._usable:
            return False
        if self._shape is None:
            self._shape = image.shape
            if self._expected * image.nbytes > self._max_bytes:
                self._usable = False
                return False
        if image.shape != self._shape or (self._count + 1) * image.nbytes > self._max_bytes:
            return self._give_up()
        try:
            self._file.write(np.ascontiguousarray(image, dtype=np.uint8).data)
        except OSError:  # the disk is full: the clip is streamed again instead
            return self._give_up()
        self._count += 1
        return True

    def _give_up(self) -> bool:
        self._usable = False
        try:
            self._file.truncate(0)
        except OSError:
            pass
        return False

    def finish(self) -> SpooledFrames | None:
        """The frames written, to read; None (the file removed) where they could not all be
        kept."""
        try:
            self._file.close()
        except OSError:  # what was buffered could not be written
            self._usable = False
        if not self._usable or self._shape is None:
            self.discard()
            return None
        return SpooledFrames(self.path, self._shape, self._count)

    def discard(self) -> None:
        """Remove the file, whatever it holds (a failed write is no reason to keep it)."""
        with contextlib.suppress(OSError):
            self._file.close()
        _release(self.path)


@dataclass(frozen=True)
class SpooledFrames:
    """Frames kept by a :class:`FrameSpool`: ``count`` images of ``shape`` (uint8) in the file
    at ``path``. Calling it reads them in order; it pickles as its path, so that another
    process can read them too."""

    path: str
    shape: tuple[int, ...]
    count: int

    def __call__(self) -> Iterator[NDArray[np.uint8]]:
        with open(self.path, "rb") as file:
            for index in range(self.count):
                yield self._next(file, index)

    def read(self, indices: list[int]) -> list[NDArray[np.uint8]]:
        """The frames at ``indices`` (each under ``count``)."""
        size = int(np.prod(self.shape))
        out = []
        with open(self.path, "rb") as file:
            for index in indices:
                file.seek(index * size)
                out.append(self._next(file, index))
        return out

    def _next(self, file: Any, index: int) -> NDArray[np.uint8]:
        """The frame at ``file``'s position, frame ``index`` (an error where the file is cut
        short under its reader)."""
        data = bytearray(int(np.prod(self.shape)))
        if file.readinto(data) != len(data):
            raise OSError(f"{self.path} ends before frame {index} of {self.count}")
        return np.frombuffer(data, dtype=np.uint8).reshape(self.shape)

    def remove(self) -> None:
        """Remove the file, once its frames are read."""
        _release(self.path)


def _too_large(source: Path, width: int, height: int, max_pixels: int) -> VideoTooLargeError:
    return VideoTooLargeError(
        f"{source.name} is {width}x{height} ({width * height} pixels); the limit is "
        f"{max_pixels} pixels",
        field="video",
    )


def _stamp_ms(frame: Any) -> float:
    """A decoded frame's presentation time in milliseconds (NaN where it has none)."""
    pts = frame.pts if frame.pts is not None else frame.dts
    if pts is None or frame.time_base is None:
        return float("nan")
    return float(pts * frame.time_base) * 1000.0


#: A frame brought to the working size (None where it has no picture), and its thumbnail for
#: the cuts where they are looked for.
_Converted = tuple[NDArray[np.uint8] | None, NDArray[np.uint8] | None]


def _scan(
    source: Path,
    *,
    max_duration_s: float | None = None,
    max_pixels: int | None = None,
    max_frames: int | None = None,
    keep: Callable[[int], Container[int]] | None = None,
    max_side: int | None = None,
    spool: FrameSpool | None = None,
    cuts: CutDetector | None = None,
) -> tuple[VideoInfo, dict[int, NDArray[np.uint8]]]:
    """One decoding pass over a video: what it is (:class:`VideoInfo`), and the frames whose
    index is in ``keep(the header's frame count)``, brought to ``max_side`` (the others are
    decoded, not converted unless a ``spool`` takes every frame, as :func:`iter_frames` gives
    them). ``cuts`` is handed every frame's thumbnail, in order: made from the picture of a frame
    the spool takes, else by the decoder."""
    decoder = _Decoder(source)
    kept: dict[int, NDArray[np.uint8]] = {}
    try:
        fps, declared = decoder.fps, decoder.declared
        if fps <= 0 or not np.isfinite(fps):
            raise CorruptVideoError(f"{source.name} declares no frame rate", field="video")
        coded = decoder.header_size
        if max_pixels is not None and coded[0] * coded[1] > max_pixels:  # before decoding any
            raise _too_large(source, *coded, max_pixels)
        frames = decoder.frames()
        first = next(frames, None)
        if first is None:
            if _looks_like_container(source):
                raise CorruptVideoError(
                    f"{source.name} opens but no frame decodes: the stream is corrupt",
                    field="video",
                )
            raise EmptyVideoError(f"{source.name} holds no decodable frame", field="video")
        rotation = (-90 * _quarter_turns(first)) % 360  # clockwise, as players state it
        width, height = int(first.width), int(first.height)
        if max_pixels is not None and width * height > max_pixels:
            raise _too_large(source, width, height, max_pixels)
        if rotation in (90, 270):
            width, height = height, width
        wanted: Container[int] = () if keep is None else keep(declared)
        stamps: list[float] = []
        frame_limit = max_frames
        if max_duration_s is not None:
            by_time = int(np.floor(max_duration_s * fps)) + 1
            frame_limit = by_time if frame_limit is None else min(frame_limit, by_time)
        # Counted by decoding, never taken from the header: phones and editors often write a
        # wrong frame count or duration, and the frames that decode are what there is.
        spooling = spool is not None
        if spool is not None:
            spool.expect(declared)

        def take(index: int, converted: Future[_Converted]) -> None:
            nonlocal wanted, spooling
            picture, small = converted.result()
            if cuts is not None and small is not None:
                cuts.add(index, small)
            if not (index in wanted or spooling):
                return
            if picture is None:
                # Counted as the probe counts it; no frame kept after it, as iter_frames.
                wanted, spooling = (), False
                return
            if index in wanted:
                kept[index] = picture
            if spool is not None and spooling:
                spooling = spool.add(picture)

        def convert(frame: Any, small: bool) -> _Converted:
            picture = decoder.picture(frame, max_side)
            if cuts is None or picture is None or not small:
                return picture, None
            return picture, thumbnail(picture, cuts.side)

        def now(frame: Any, small: bool) -> Future[_Converted]:
            done: Future[_Converted] = Future()
            done.set_result(convert(frame, small))
            return done

        # Spooled, every picture is converted and shrunk in a second thread while this one
        # decodes on (the scaler and OpenCV release the interpreter): a 1080p frame costs more
        # to bring to the working size than to decode. The same pixels, taken in the same
        # order; so is the thumbnail the cuts are looked for in. Otherwise (samples, or a clip
        # read whole) each is converted here as it comes.
        pool = ThreadPoolExecutor(1, thread_name_prefix="coach-convert") if spooling else None
        depth = _CONVERT_AHEAD if pool is not None else 0
        try:
            ahead: deque[tuple[int, Future[_Converted]]] = deque()
            for index, frame in enumerate(itertools.chain([first], frames)):
                # A spooled frame's thumbnail comes with its picture; any other frame's is
                # scaled by the decoder itself, after those before it (a spool that gave up
                # takes no more).
                spooled = spooling
                if cuts is not None and not spooled:
                    while ahead:
                        take(*ahead.popleft())
                    small = decoder.thumbnail(frame, cuts.side)
                    if small is not None:
                        cuts.add(index, small)
                if index in wanted or spooling:
                    converted = (
                        now(frame, spooled)
                        if pool is None
                        else pool.submit(convert, frame, spooled)
                    )
                    ahead.append((index, converted))
                    if len(ahead) > depth:
                        take(*ahead.popleft())
                stamps.append(_stamp_ms(frame))
                if frame_limit is not None and len(stamps) > frame_limit:
                    raise VideoTooLongError(
                        f"{source.name} has more than {frame_limit} frames "
                        f"({frame_limit / fps:.1f} s); the limit is "
                        + (f"{max_duration_s:.1f} s" if max_duration_s is not None else "")
                        + (f" / {max_frames} frames" if max_frames is not None else ""),
                        field="video",
                    )
            while ahead:
                take(*ahead.popleft())
        finally:
            if pool is not None:
                pool.shutdown()
    finally:
        decoder.close()
    count = len(stamps)
    warnings = []
    if declared > 0 and abs(count - declared) > max(2, 0.02 * declared):
        warnings.append(
            f"the file's header declares {declared} frames but {count} decode; "
            f"the {count} decoded frames are used"
        )
    times, variable, timing_warning = frame_times(np.asarray(stamps), fps)
    if timing_warning is not None:
        warnings.append(timing_warning)
    if variable and times[-1] > 0:
        rate = (count - 1) / float(times[-1])
        warnings.append(
            f"variable frame rate ({fps:.2f} fps declared, {rate:.2f} on average): frames are "
            "timed by their timestamps"
        )
        fps = rate
    info = VideoInfo(
        path=str(source),
        fps=fps,
        width=width,
        height=height,
        n_frames=count,
        declared_frames=declared,
        rotation=rotation,
        times=tuple(float(t) for t in times),
        variable_rate=variable,
        warnings=tuple(warnings),
    )
    return info, kept


def iter_frames(
    path: str | os.PathLike[str],
    *,
    max_side: int | None = None,
    start: int = 0,
    stop: int | None = None,
    only: list[int] | None = None,
) -> Iterator[NDArray[np.uint8]]:
    """Yield BGR frames of shape ``(height, width, 3)``, one at a time, optionally downscaled.

    Parameters
    ----------
    path : path-like
    max_side : int, optional
        Working resolution: frames whose longer side exceeds it are shrunk to it (area filter).
    start, stop : int
        Half-open range of frame indices to deliver.
    only : list of int, optional
        Deliver just these frame indices (ascending); the others are decoded but not converted
        to colour pictures or shrunk.
    """
    decoder = _Decoder(Path(path))
    wanted = None if only is None else set(only)
    last = None if only is None else max(only, default=-1)
    try:
        for index, frame in enumerate(decoder.frames()):
            if (stop is not None and index >= stop) or (last is not None and index > last):
                return
            if index < start or (wanted is not None and index not in wanted):
                continue
            picture = decoder.picture(frame, max_side)
            if picture is None:
                return
            yield picture
    finally:
        decoder.close()


def write_video(
    path: str | os.PathLike[str],
    frames: Iterator[NDArray[np.uint8]],
    fps: float,
    *,
    codec: str = "h264",
    crf: int = 23,
) -> int:
    """Write BGR frames to an MP4 file; returns the number written.

    ``codec="h264"`` (the default) writes H.264 in yuv420p with the index at the front
    (``faststart``), which every browser and phone plays and can start before the file has
    loaded; frames of odd width or height get one black row or column. ``codec="mp4v"`` writes
    MPEG-4 Part 2 with OpenCV, as many older phones record: browsers do not play it.
    """
    if codec == "mp4v":
        return _write_mp4v(path, frames, fps)
    if codec != "h264":
        raise InvalidInputError(f"codec must be 'h264' or 'mp4v', got {codec!r}", field="codec")
    with VideoWriter(path, fps, crf=crf) as writer:
        for frame in frames:
            writer.add(frame)
    return writer.count


class VideoWriter:
    """BGR frames written one at a time to an H.264 MP4 file, as :func:`write_video` writes
    them: for several videos drawn from one pass over a clip. The file is complete once
    closed (on leaving a ``with`` block); ``count`` is the frames written."""

    def __init__(self, path: str | os.PathLike[str], fps: float, *, crf: int = 23) -> None:
        self.path = Path(path)
        self._container: Any = av.open(str(path), mode="w", options={"movflags": "faststart"})
        self._rate = Fraction(fps).limit_denominator(1001)
        self._crf = crf
        self._stream: Any = None
        self.count = 0

    def add(self, frame: NDArray[np.uint8]) -> None:
        """Encode ``frame`` (BGR; the first one fixes the video's size)."""
        if self._stream is None:
            height, width = frame.shape[:2]
            self._stream = self._container.add_stream("libx264", rate=self._rate)
            self._stream.width, self._stream.height = width + width % 2, height + height % 2
            self._stream.pix_fmt = "yuv420p"
            self._stream.options = {"crf": str(self._crf), "preset": "veryfast"}
        if frame.shape[0] % 2 or frame.shape[1] % 2:
            frame = cv2.copyMakeBorder(
                frame, 0, frame.shape[0] % 2, 0, frame.shape[1] % 2, cv2.BORDER_CONSTANT
            )
        for packet in self._stream.encode(av.VideoFrame.from_ndarray(frame, format="bgr24")):
            self._container.mux(packet)
        self.count += 1

    def close(self) -> None:
        """Flush the encoder and finish the file."""
        try:
            if self._stream is not None:
                for packet in self._stream.encode():
                    self._container.mux(packet)
        finally:
            self._stream = None
            self._container.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _write_mp4v(
    path: str | os.PathLike[str], frames: Iterator[NDArray[np.uint8]], fps: float
) -> int:
    writer: cv2.VideoWriter | None = None
    count = 0
    try:
        for frame in frames:
            if writer is None:
                height, width = frame.shape[:2]
                writer = cv2.VideoWriter(
                    str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (width, height)
                )
                if not writer.isOpened():
                    raise OSError(f"cannot open {path} for writing")
            writer.write(frame)
            count += 1
    finally:
        if writer is not None:
            writer.release()
    return count
