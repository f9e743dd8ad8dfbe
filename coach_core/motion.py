"""How much of the picture changes from frame to frame around the athlete: image evidence of
when a swing starts, turns and stops, beyond the tracked joints.

A golf club is the fastest and longest thing in the picture, and thin: the tracked hands turn
at the top before the club does (the shaft keeps loading), leave their rest after the club head
has, and settle into the finish at their own time. The share of pixels that change between two
frames, counted in a region around the athlete that is large enough to hold the club, falls to
the still scene's level at address, reaches a minimum where the club reverses at the top, and
settles again once the finish is held.

Counts are kept per cell of a coarse grid while frames stream past, so that the region, known
only once the joints are tracked, can be chosen afterwards without a second decode. They are
kept too for the change over a few frames (``lags``): in slow motion a club creeping away from
address changes no pixel from one frame to the next, but does over several.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from .background import shift_image
from .body import body_height
from .skeleton import JOINT_INDEX

FloatArray = NDArray[np.float64]
Image = NDArray[np.uint8]


class ChangeCounter:
    """Per-cell share of changed pixels between consecutive frames, fed one frame at a time.

    Parameters
    ----------
    width : int
        Frames are reduced to this width (grey, lightly blurred) before differencing: the club's
        motion shows at that size, compression noise and sensor grain mostly do not.
    threshold : int
        Grey-level change (0-255) over which a pixel counts as changed.
    cells : int
        Grid cells along the frame's longer side.
    lags : tuple of int
        Also counted: the change from the frame this many frames before (from the first frame,
        for the frames before that), per lag (:meth:`lagged_grids`); lags under 2 are the
        frame-to-frame change itself, counted anyway, and left out here.
    cuts : sequence of int
        Frames that start another shot (:attr:`coach_core.video.VideoInfo.cuts`): the change
        into one is the cut's, not the athlete's, so each is counted as a clip's first frame
        (none), and the lags after it reach back no further than it. The change of the whole
        frame (:attr:`raw`) is counted across it, as it is: a cut is no repeated frame.
    """

    def __init__(
        self,
        width: int = 160,
        threshold: int = 12,
        cells: int = 32,
        lags: tuple[int, ...] = (2, 4, 8, 16),
        cuts: Sequence[int] = (),
    ) -> None:
        self.width = width
        self.cuts = frozenset(int(c) for c in cuts if c > 0)
        self.threshold = threshold
        self.cells = cells
        self.lags = tuple(sorted({int(lag) for lag in lags if lag > 1}))
        self._lagged: dict[int, list[NDArray[np.float32]]] = {lag: [] for lag in self.lags}
        self._recent: deque[NDArray[np.int16]] = deque(maxlen=max(self.lags, default=1) + 1)
        self._previous_raw: NDArray[np.int16] | None = None
        self._grids: list[NDArray[np.float32]] = []
        self._raw: list[float] = []
        self._shape: tuple[int, int] | None = None

    def add(self, frame: Image, shift: tuple[float, float] = (0.0, 0.0)) -> None:
        """Count the change from the previous frame (none for the first).

        ``shift`` is the camera's drift in this frame, ``(dx, dy)`` in its pixels (as
        :func:`coach_core.background.estimate_shift` measures it); it is undone first, so that
        a shaking camera does not count as motion.
        """
        height, width = frame.shape[:2]
        ratio = self.width / width
        size = (self.width, max(round(height * ratio), 1))
        small = cv2.resize(frame, size, interpolation=cv2.INTER_AREA)
        # As decoded, for telling a repeated frame (nothing changed at all), whose drift
        # estimate may differ from its original's by a little.
        raw = cv2.GaussianBlur(cv2.cvtColor(small, cv2.COLOR_BGR2GRAY), (3, 3), 0)
        raw = raw.astype(np.int16)
        if self._previous_raw is None or self._previous_raw.shape != raw.shape:
            self._raw.append(0.0)
        else:
            self._raw.append(float((np.abs(raw - self._previous_raw) > self.threshold).mean()))
        self._previous_raw = raw
        steady = shift_image(small, -shift[0] * ratio, -shift[1] * ratio)
        grey = cv2.GaussianBlur(cv2.cvtColor(steady, cv2.COLOR_BGR2GRAY), (3, 3), 0)
        grey = grey.astype(np.int16)
        if self._shape is None:
            longer = max(size)
            self._shape = (
                max(round(self.cells * size[1] / longer), 1),
                max(round(self.cells * size[0] / longer), 1),
            )
        # The recent frames, this one last: the one before it for the change frame to frame,
        # and those the lags reach back to; forgotten at a change of size and at a cut.
        if self._recent and (self._recent[-1].shape != grey.shape or len(self._grids) in self.cuts):
            self._recent.clear()
        self._recent.append(grey)
        for lag in (1, *self.lags):
            past = self._recent[max(len(self._recent) - 1 - lag, 0)]
            before = None if past is grey else past
            counted = self._grids if lag == 1 else self._lagged[lag]
            counted.append(self._changed(before, grey, self._shape))

    def _changed(
        self,
        before: NDArray[np.int16] | None,
        grey: NDArray[np.int16],
        shape: tuple[int, int],
    ) -> NDArray[np.float32]:
        """Per-cell share (``shape`` cells) of the pixels that changed from ``before`` (of the
        same size: :meth:`add` forgets the frames before a change of size) to ``grey``; none
        without a ``before``."""
        rows, cols = shape
        if before is None:
            return np.zeros(shape, dtype=np.float32)
        changed = (np.abs(grey - before) > self.threshold).astype(np.float32)
        cells: NDArray[np.float32] = cv2.resize(
            changed, (cols, rows), interpolation=cv2.INTER_AREA
        ).astype(np.float32)
        return cells

    @property
    def raw(self) -> FloatArray:
        """Array of shape (n_frames,): share of the whole frame changed, drift not undone."""
        return np.asarray(self._raw, dtype=np.float64)

    @property
    def grids(self) -> NDArray[np.float32]:
        """Array of shape (n_frames, rows, cols): share of changed pixels per cell."""
        return _stacked(self._grids)

    def lagged_grids(self, lag: int) -> NDArray[np.float32]:
        """As :attr:`grids`, for the change from ``lag`` frames before (one of :attr:`lags`)."""
        if lag not in self._lagged:
            raise KeyError(f"lag {lag} is not counted; the lags counted are {self.lags}")
        return _stacked(self._lagged[lag])

    def __getstate__(self) -> dict[str, object]:
        # Sent between processes once the frames are counted: the recent frames stay behind.
        state = dict(self.__dict__)
        state["_recent"] = deque(maxlen=self._recent.maxlen)
        return state


def _stacked(grids: list[NDArray[np.float32]]) -> NDArray[np.float32]:
    if not grids:
        return np.zeros((0, 1, 1), dtype=np.float32)
    return np.stack(grids)


def athlete_motion(
    grids: NDArray[np.float32],
    joints: FloatArray,
    size: tuple[int, int],
    *,
    reach: float = 0.9,
) -> FloatArray:
    """Share of changed pixels per frame in the region that holds the athlete and the club.

    Parameters
    ----------
    grids : ndarray of shape (n_frames, rows, cols)
        From :class:`ChangeCounter`.
    joints : ndarray of shape (n_frames, 15, 2)
        Tracked joints, pixels of a ``size`` frame.
    size : (width, height)
    reach : float
        How far beyond the joints the region reaches, in body heights (a driver held at the top
        reaches about one body height above and behind the hands).

    Returns
    -------
    ndarray of shape (n_frames,)
        Share in ``[0, 1]``; 0 for the first frame, and for a frame that repeats the one
        before it (:func:`repeated_frames`).
    """
    n = min(grids.shape[0], joints.shape[0])
    if n == 0:
        return np.zeros(0)
    rows, cols = grids.shape[1:]
    region = _region(joints[:n], size, rows, cols, reach)
    if region is None:
        return np.asarray(grids[:n].mean(axis=(1, 2)), dtype=np.float64)
    x0, x1, y0, y1 = region
    return np.asarray(grids[:n, y0:y1, x0:x1].mean(axis=(1, 2)), dtype=np.float64)


def lagged_athlete_motion(
    counts: ChangeCounter, joints: FloatArray, size: tuple[int, int]
) -> dict[int, FloatArray]:
    """:func:`athlete_motion` of each lag that ``counts`` counted
    (:meth:`ChangeCounter.lagged_grids`)."""
    return {lag: athlete_motion(counts.lagged_grids(lag), joints, size) for lag in counts.lags}


def repeated_frames(
    motion: FloatArray, still: float = 1e-5, moving: float = 1e-4
) -> NDArray[np.bool_]:
    """Frames that repeat the frame before them while the athlete is moving.

    Playback slowed by doubling frames, and frame-rate conversion (25 to 30 fps repeats every
    sixth frame), put copies between real frames: nothing changes from the frame before, while
    the frames around it move. A copy carries no time of its own, and left in it reads as a stop.
    A still stretch (its neighbours still too) is a real rest and is kept.
    """
    m = np.asarray(motion, dtype=np.float64)
    out = np.zeros(m.size, dtype=bool)
    if m.size < 3:
        return out
    out[1:-1] = (m[1:-1] <= still) & (m[:-2] > moving) & (m[2:] > moving)
    return out


#: Joints of the body without the arms: at the top of the backswing the club is outside their box.
_BODY = [
    JOINT_INDEX[name]
    for name in (
        "head", "neck", "right_shoulder", "left_shoulder", "pelvis", "right_hip", "left_hip",
        "right_knee", "left_knee", "right_ankle", "left_ankle",
    )
]  # fmt: skip


def club_motion(
    grids: NDArray[np.float32],
    joints: FloatArray,
    size: tuple[int, int],
    *,
    reach: float = 0.9,
    margin: float = 0.05,
) -> FloatArray:
    """Share of changed pixels per frame around the athlete but outside the body's own box.

    At the top of the backswing the club (and the hands) are above and behind the head, outside
    the box of the head, torso and legs, which start the downswing before the club turns: the
    change counted there is the club's. Parameters as :func:`athlete_motion`; ``margin`` widens
    each frame's body box, in body heights.
    """
    n = min(grids.shape[0], joints.shape[0])
    if n == 0:
        return np.zeros(0)
    rows, cols = grids.shape[1:]
    width, height = size
    region = _region(joints[:n], size, rows, cols, reach)
    if region is None:
        return np.zeros(n)
    x0, x1, y0, y1 = region
    body = body_height(joints[:n])
    out = np.zeros(n)
    for k in range(n):
        box = joints[k, _BODY]
        low, high = box.min(axis=0) - margin * body, box.max(axis=0) + margin * body
        bx0 = int(np.clip(np.floor(low[0] / width * cols), x0, x1))
        bx1 = int(np.clip(np.ceil(high[0] / width * cols), bx0, x1))
        by0 = int(np.clip(np.floor(low[1] / height * rows), y0, y1))
        by1 = int(np.clip(np.ceil(high[1] / height * rows), by0, y1))
        total = float(grids[k, y0:y1, x0:x1].sum()) - float(grids[k, by0:by1, bx0:bx1].sum())
        cells = (y1 - y0) * (x1 - x0) - (by1 - by0) * (bx1 - bx0)
        out[k] = total / cells if cells > 0 else 0.0
    return out


def _region(
    joints: FloatArray, size: tuple[int, int], rows: int, cols: int, reach: float
) -> tuple[int, int, int, int] | None:
    """Grid cells ``(x0, x1, y0, y1)`` (half-open) around every joint of the clip, widened by
    ``reach`` body heights to the sides and above (not below the feet)."""
    points = joints.reshape(-1, 2)
    points = points[np.all(np.isfinite(points), axis=1)]
    if points.size == 0:
        return None
    width, height = size
    body = body_height(joints)
    low, high = np.percentile(points, 2, axis=0), np.percentile(points, 98, axis=0)
    x0 = int(np.clip((low[0] - reach * body) / width * cols, 0, cols - 1))
    x1 = int(np.clip(np.ceil((high[0] + reach * body) / width * cols), x0 + 1, cols))
    y0 = int(np.clip((low[1] - reach * body) / height * rows, 0, rows - 1))
    y1 = int(np.clip(np.ceil(high[1] / height * rows) + 1, y0 + 1, rows))
    return x0, x1, y0, y1
