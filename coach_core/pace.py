"""Temporal assessment (thesis 7.2): pace curves and the alignment of a trial to a reference.

- The key-frame assignment curve (fig. 7.7): for every trial frame, where in the reference's
  timeline its matched key frame lies.
- The hands' vertical displacement relative to the body (figs. 7.8-7.9), normalised by body
  height and smoothed by a symmetric (zero-phase) filter, so its extremes keep their time.
- Dynamic time warping of normalised poses, with sub-frame refinement of the warping path into a
  smooth, strictly increasing map from trial time to reference time: the relative pace.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import PchipInterpolator
from scipy.signal import savgol_filter

from .body import TORSO, WRISTS, body_height, check_joints
from .errors import InvalidInputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def smooth(signal: FloatArray, window: int = 5) -> FloatArray:
    """Zero-phase smoothing (Savitzky-Golay, order 2): extremes keep their timing."""
    values = np.asarray(signal, dtype=np.float64)
    if window < 3 or values.shape[0] <= window:
        return values.copy()
    window = window if window % 2 == 1 else window + 1
    return np.asarray(savgol_filter(values, window, 2, axis=0, mode="interp"))


def hand_height(joints: FloatArray, *, centre: str = "all", window: int = 5) -> FloatArray:
    """Height of the hands above the body centre, in body heights, per frame (figs. 7.8-7.9).

    Parameters
    ----------
    joints : ndarray of shape (n_frames, 15, 2)
    centre : {"all", "torso"}
        The body centre: the mean of all joints (the thesis's "rest of the body", also its
        centre of mass in 7.3) or of the torso joints only (steadier while the arms swing).
    window : int
        Smoothing window in frames (zero-phase); 1 for none.

    Returns
    -------
    ndarray of shape (n_frames,)
        Positive when the hands (mean of both wrists) are above the centre (y grows downward).
    """
    j = check_joints(joints)
    if centre not in ("all", "torso"):
        raise InvalidInputError(f"centre must be 'all' or 'torso', got {centre!r}", field="centre")
    middle = j.mean(axis=1) if centre == "all" else j[:, TORSO].mean(axis=1)
    hands = j[:, WRISTS].mean(axis=1)
    height = (middle[:, 1] - hands[:, 1]) / body_height(j)
    return smooth(height, window)


def keyframe_progress(
    assignment: IntArray, reference_frames: int, *, fps: float | None = None
) -> FloatArray:
    """The key-frame assignment curve (fig. 7.7): reference progress per trial frame.

    Parameters
    ----------
    assignment : ndarray of shape (n_frames,)
        Reference frame index of the key frame each trial frame matched (-1 for none).
    reference_frames : int
        Length of the reference clip in frames.
    fps : float, optional
        If given, the curve is in reference seconds; otherwise a share of the reference, 0 to 1.

    Returns
    -------
    ndarray of shape (n_frames,)
        NaN where no key frame matched.
    """
    a = np.asarray(assignment)
    if a.ndim != 1:
        raise InvalidInputError("assignment must be 1-D", field="assignment")
    if reference_frames < 2:
        raise InvalidInputError("reference_frames must be at least 2", field="reference_frames")
    out = np.where(a >= 0, a.astype(np.float64), np.nan)
    return out / fps if fps is not None else out / (reference_frames - 1)


def pose_features(joints: FloatArray) -> FloatArray:
    """Poses made comparable across athletes and framings, shape (n_frames, 30).

    Each frame's joints relative to the torso centre, in units of the clip's body height.
    """
    j = check_joints(joints)
    centre = j[:, TORSO].mean(axis=1, keepdims=True)
    relative: FloatArray = ((j - centre) / body_height(j)).reshape(j.shape[0], -1)
    return relative


def dtw(cost: FloatArray, *, band: float | None = None) -> tuple[IntArray, float]:
    """Dynamic time warping over a cost matrix.

    Steps (1, 0), (0, 1), (1, 1); the path runs from (0, 0) to (n - 1, m - 1).

    Parameters
    ----------
    cost : ndarray of shape (n, m)
    band : float, optional
        Sakoe-Chiba band as a share of the longer sequence (None: no band).

    Returns
    -------
    path : ndarray of shape (k, 2)
        Index pairs (i, j), both non-decreasing.
    total : float
        Sum of the costs along the path.
    """
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 2 or min(c.shape) == 0:
        raise InvalidInputError(f"cost must be a non-empty 2-D matrix, got {c.shape}", field="cost")
    n, m = c.shape
    if band is not None:
        width = max(int(np.ceil(band * max(n, m))), abs(n - m) + 1)
        row_index, col_index = np.ogrid[:n, :m]
        # Band around the diagonal scaled to the two lengths.
        diagonal = row_index * (m - 1) / max(n - 1, 1)
        c = np.where(np.abs(diagonal - col_index) <= width, c, np.inf)
    start = np.full((n + 1, m + 1), np.inf)
    start[0, 0] = 0.0
    rows = c.tolist()
    acc = start.tolist()
    for i in range(1, n + 1):
        row = rows[i - 1]
        above = acc[i - 1]
        here = acc[i]
        for j in range(1, m + 1):
            best = above[j - 1]
            if above[j] < best:
                best = above[j]
            if here[j - 1] < best:
                best = here[j - 1]
            here[j] = row[j - 1] + best
    total = np.asarray(acc)
    if not np.isfinite(total[n, m]):
        raise InvalidInputError("no warping path fits inside the band", field="band")
    path = [(n - 1, m - 1)]
    i, j = n, m
    while (i, j) != (1, 1):
        moves = ((i - 1, j - 1), (i - 1, j), (i, j - 1))
        i, j = min(moves, key=lambda ij: total[ij])
        path.append((i - 1, j - 1))
    return np.asarray(path[::-1], dtype=np.intp), float(total[n, m])


@dataclass(frozen=True)
class Alignment:
    """A trial aligned to a reference.

    Attributes
    ----------
    path : ndarray of shape (k, 2)
        DTW path of (trial frame, reference frame) pairs.
    reference_time : ndarray of shape (n_trial,)
        Reference time (frames, sub-frame) matching each trial frame: the relative pace.
    speed : ndarray of shape (n_trial,)
        d reference_time / d trial_time: above 1 the trial moves faster than the reference.
    cost : float
        Mean pose distance along the path.
    """

    path: IntArray
    reference_time: FloatArray
    speed: FloatArray
    cost: float

    def to_trial_time(self, reference_frame: float) -> float:
        """Trial time (frames, sub-frame) at which the trial reaches ``reference_frame``."""
        r = self.reference_time
        t = np.arange(r.size, dtype=np.float64)
        return float(np.interp(reference_frame, r, t))


def align(
    trial: FloatArray, reference: FloatArray, *, band: float | None = 0.3, smooth_window: int = 7
) -> Alignment:
    """Align a trial's poses to a reference's by DTW, refined to a smooth monotone time map.

    Parameters
    ----------
    trial : ndarray of shape (n_trial, 15, 2)
    reference : ndarray of shape (n_reference, 15, 2)
    band : float, optional
        Sakoe-Chiba band as a share of the longer clip.
    smooth_window : int
        The path's staircase is replaced by the mean reference index per trial frame, smoothed
        (zero-phase) over this many frames and made strictly increasing.
    """
    a = pose_features(check_joints(trial, "trial", 2))
    b = pose_features(check_joints(reference, "reference", 2))
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
    path, total = dtw(cost, band=band)
    n = a.shape[0]
    sums = np.bincount(path[:, 0], weights=path[:, 1].astype(np.float64), minlength=n)
    counts = np.bincount(path[:, 0], minlength=n)
    mapped = sums / np.maximum(counts, 1)
    mapped = smooth(mapped, smooth_window)
    mapped = np.clip(mapped, 0.0, b.shape[0] - 1.0)
    # Strictly increasing: a reference moment is reached once.
    mapped = np.maximum.accumulate(mapped + 1e-6 * np.arange(n))
    t = np.arange(n, dtype=np.float64)
    speed = PchipInterpolator(t, mapped).derivative()(t) if n >= 3 else np.ones(n)
    return Alignment(path, mapped, np.asarray(speed), total / len(path))


def phase_speeds(
    alignment: Alignment,
    events: dict[str, float],
    *,
    trial_fps: float | None = None,
    reference_fps: float | None = None,
) -> dict[str, float]:
    """Mean relative speed between consecutive trial events: reference seconds per trial second
    (above 1 the trial moves faster than the reference), or reference frames per trial frame
    when the frame rates are not given.

    ``events`` maps names to trial frames, in swing order, e.g. address, top, impact, finish.
    A reference filmed at 60 fps, against a trial at 30 fps at the same pace, covers two of its
    frames a trial frame: the frame rates make that 1.
    """
    per_frame = 1.0
    if trial_fps is not None and reference_fps is not None:
        if trial_fps <= 0 or reference_fps <= 0:
            raise InvalidInputError(
                f"frame rates must be positive, got {trial_fps} and {reference_fps}", field="fps"
            )
        per_frame = trial_fps / reference_fps
    names = sorted(events, key=events.__getitem__)
    out: dict[str, float] = {}
    for start, stop in itertools.pairwise(names):
        t0, t1 = events[start], events[stop]
        if t1 - t0 < 1e-9:
            continue
        r0 = float(
            np.interp(t0, np.arange(alignment.reference_time.size), alignment.reference_time)
        )
        r1 = float(
            np.interp(t1, np.arange(alignment.reference_time.size), alignment.reference_time)
        )
        out[f"{start}-{stop}"] = per_frame * (r1 - r0) / (t1 - t0)
    return out
