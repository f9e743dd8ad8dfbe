"""Points carried through a clip by optical flow, for labels propagated between key frames.

A labelled point of a reference is followed frame by frame, by pyramidal Lucas-Kanade flow
(OpenCV's ``calcOpticalFlowPyrLK``), to a key frame nearby in time, then followed back; where the
round trip returns close to where it started, the point is kept. Flow holds on what moves
little or slowly between two key frames (head, feet, hips, the body at address and in the
finish), where matching silhouettes to a far key frame is coarser; it loses the fast, blurred
hands of the downswing, which the round trip tells. This is a modern complement to the thesis's
silhouette transfer (:mod:`coach_core.labelling` uses both), not a part of it.

The frames are kept small and grey (:class:`FlowClip`), at most :data:`MAX_PIXELS` in all, so a
reference's clip costs a few megabytes on disk and nothing in memory until it is read.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Image = NDArray[np.uint8]

#: Longer side of the flow frames, pixels (half the working size: the points carry as well).
SIDE = 320
#: Pixels of all the flow frames of a clip together; a long clip gets smaller frames.
MAX_PIXELS = 64_000_000
#: Lucas-Kanade's window (flow pixels), pyramid levels above the frame, and stopping rule.
_WINDOW = (21, 21)
_LEVELS = 3
_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)


@dataclass(frozen=True)
class FlowClip:
    """A clip's frames, small and grey, that points are carried through.

    Attributes
    ----------
    frames : ndarray of shape (n_frames, h, w), uint8
        May be a read-only memory map of a reference folder's ``flow.npy``.
    scale : float
        Flow-frame pixels per full-resolution pixel.
    """

    frames: NDArray[np.uint8]
    scale: float

    @classmethod
    def of(cls, frames: Iterable[Image], n_frames: int, full_width: int) -> FlowClip:
        """Reduce colour (or grey) frames, any one size, to flow frames.

        ``n_frames`` bounds the size before the frames are seen; ``full_width`` is the width
        of the clip at full resolution.
        """
        out: list[Image] = []
        size = (0, 0)
        for frame in frames:
            grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
            if not out:
                height, width = grey.shape
                # The longer side that keeps n_frames of this shape within MAX_PIXELS.
                room = (MAX_PIXELS / max(n_frames, 1) / (width * height)) ** 0.5
                side = max(min(SIDE, int(room * max(height, width))), 32)
                ratio = min(side / max(height, width), 1.0)
                size = (max(round(width * ratio), 1), max(round(height * ratio), 1))
            out.append(cv2.resize(grey, size, interpolation=cv2.INTER_AREA))
        if not out:
            return cls(np.zeros((0, 1, 1), dtype=np.uint8), 1.0)
        stack = np.stack(out)
        return cls(stack, stack.shape[2] / full_width)

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    def carry(
        self, points: FloatArray, start: int, end: int, *, max_error: float = 1.0
    ) -> tuple[FloatArray, FloatArray]:
        """Follow ``points`` (full-resolution pixels at frame ``start``) to frame ``end``.

        Returns
        -------
        positions : ndarray of shape (n, 2)
            Full-resolution pixels at ``end``; NaN where a point was lost, hidden at
            ``start``, or did not come back within ``max_error`` flow pixels.
        error : ndarray of shape (n,)
            The round trip's miss, flow pixels (infinite where lost).
        """
        return self.carry_many(points, start, [end], max_error=max_error)[end]

    def carry_many(
        self, points: FloatArray, start: int, ends: list[int], *, max_error: float = 1.0
    ) -> dict[int, tuple[FloatArray, FloatArray]]:
        """:meth:`carry` to each of ``ends`` at once: the same results, with the way out
        followed once per direction (each point's flow is its own, so stopping at a nearer
        end changes nothing), and only the ways back apart."""
        given = np.asarray(points, dtype=np.float64)
        n = given.shape[0]
        seen = np.isfinite(given).all(axis=1)
        rows = np.flatnonzero(seen)
        inside = [e for e in ends if 0 <= e < len(self)]
        out = {e: (np.full((n, 2), np.nan), np.full(n, np.inf)) for e in ends}
        if not (0 <= start < len(self)) or not seen.any() or not inside:
            return out
        origin = (given[seen] * self.scale).astype(np.float32)
        for side in ([e for e in inside if e >= start], [e for e in inside if e < start]):
            if not side:
                continue
            for end, (there, ok) in self._follow_to(origin, start, side).items():
                back, ok_back = self._follow(there, end, start)
                miss = np.linalg.norm(back - origin, axis=1).astype(np.float64)
                good = ok & ok_back & (miss <= max_error)
                positions, error = out[end]
                error[rows[ok & ok_back]] = miss[ok & ok_back]
                positions[rows[good]] = there[good] / self.scale
        return out

    def _follow(
        self, points: NDArray[np.float32], start: int, end: int
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        return self._follow_to(points, start, [end])[end]

    def _follow_to(
        self, points: NDArray[np.float32], start: int, ends: list[int]
    ) -> dict[int, tuple[NDArray[np.float32], NDArray[np.bool_]]]:
        """Where ``points`` at ``start`` are at each of ``ends`` (all on one side of it), and
        whether each was followed all the way."""
        step = 1 if max(ends) >= start else -1
        last = max(ends) if step == 1 else min(ends)
        current = points.reshape(-1, 1, 2)
        ok = np.ones(points.shape[0], dtype=bool)
        found = {}
        wanted = set(ends)
        if start in wanted:
            found[start] = (current.reshape(-1, 2).copy(), ok.copy())
        for k in range(start, last, step):
            current, status, _ = cv2.calcOpticalFlowPyrLK(
                np.asarray(self.frames[k]), np.asarray(self.frames[k + step]), current, None,
                winSize=_WINDOW, maxLevel=_LEVELS, criteria=_CRITERIA,
            )  # fmt: skip
            ok &= status.ravel() == 1
            if k + step in wanted:
                found[k + step] = (current.reshape(-1, 2).copy(), ok.copy())
        return found
