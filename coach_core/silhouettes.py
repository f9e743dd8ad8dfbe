"""Silhouettes: the athlete's edge points with their gradient orientation (thesis 7.1).

Canny edges are found in colour (per channel, then combined) and the edges of the background
are subtracted. Where the thesis subtracts edges only, this module also gates the edges by a
colour-difference foreground mask, so that scenery edges that shift with a slight camera drift or
flicker with compression do not enter the silhouette. The camera drift itself is removed first by
phase correlation against the background.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from .background import channel_max, estimate_shift, shift_image
from .errors import InvalidInputError

FloatArray = NDArray[np.float64]
Image = NDArray[np.uint8]


@dataclass(frozen=True)
class Silhouette:
    """Edge points of the athlete in one frame.

    Attributes
    ----------
    points : ndarray of shape (n_points, 2)
        Pixel ``(x, y)`` of the sampled edge elements, in the frame's own coordinates (camera
        drift undone: see ``shift``).
    orientation : ndarray of shape (n_points,)
        Edge orientation in radians, in ``[0, pi)`` (the polarity of the edge is ignored).
    centre : ndarray of shape (2,)
        Robust centre of the athlete (median of the foreground pixels), pixels.
    scale : float
        Height of the athlete's foreground, pixels (2nd to 98th percentile of its rows).
    quality : float
        In ``[0, 1]``: how trustworthy the silhouette is (enough edge points, one dominant
        foreground blob). Below about 0.3 the frame is hard to track.
    shift : (dx, dy)
        Camera drift of the frame against the background, pixels.
    """

    points: FloatArray
    orientation: FloatArray
    centre: FloatArray
    scale: float
    quality: float
    shift: tuple[float, float] = (0.0, 0.0)

    @property
    def normalised(self) -> FloatArray:
        """Points relative to ``centre`` in units of ``scale``, shape (n_points, 2)."""
        return (self.points - self.centre) / self.scale


class BackgroundModel:
    """A background plate with what every frame's silhouette extraction reuses from it."""

    def __init__(self, image: Image, *, canny_low: float = 40.0, canny_high: float = 110.0) -> None:
        if image.ndim != 3 or image.shape[2] != 3:
            raise InvalidInputError(
                f"background must have shape (height, width, 3), got {image.shape}",
                field="background",
            )
        self.image = image
        self.blurred = cv2.GaussianBlur(image, (5, 5), 0)
        edges = colour_canny(self.blurred, canny_low, canny_high)
        self.edges = cv2.dilate(edges, np.ones((3, 3), np.uint8)) > 0


def colour_canny(image: Image, low: float, high: float) -> NDArray[np.uint8]:
    """Canny edges of a BGR image: the union of the edges of its three channels."""
    edges = cv2.Canny(image[..., 0], low, high)
    edges |= cv2.Canny(image[..., 1], low, high)
    edges |= cv2.Canny(image[..., 2], low, high)
    return edges


def _grid_sample(xs: NDArray[np.intp], ys: NDArray[np.intp], n_points: int) -> NDArray[np.intp]:
    """Indices of about ``n_points`` edge pixels spread evenly over the edge map."""
    count = xs.size
    if count <= n_points:
        return np.arange(count)
    # Edges are curves (often doubled by the three channels): a cell of this size leaves a few
    # times n_points occupied cells; one pixel is kept per cell, then an even subset of those.
    cell = max(count / (3.0 * n_points), 1.0)
    while True:
        keys = (ys // cell).astype(np.int64) * 100_003 + (xs // cell).astype(np.int64)
        _, first = np.unique(keys, return_index=True)
        if first.size >= n_points or cell <= 1.0:
            break
        cell = max(cell / 1.5, 1.0)
    if first.size > n_points:
        first = first[np.linspace(0, first.size - 1, n_points).round().astype(np.intp)]
    return np.sort(first)


def extract_silhouette(
    frame: Image,
    background: BackgroundModel,
    *,
    n_points: int = 200,
    diff_threshold: float = 28.0,
    canny_low: float = 40.0,
    canny_high: float = 110.0,
    stabilise: bool = True,
    static_mask: NDArray[np.bool_] | None = None,
) -> Silhouette:
    """Extract the silhouette of the athlete in ``frame``.

    Parameters
    ----------
    frame : ndarray of shape (height, width, 3)
        BGR frame, the same size as the background.
    background : BackgroundModel
    n_points : int
        Edge elements to sample (the thesis uses about 200).
    diff_threshold : float
        Grey-level difference from the background that marks foreground.
    canny_low, canny_high : float
        Canny hysteresis thresholds, per colour channel.
    stabilise : bool
        Undo camera drift against the background before subtracting it.
    static_mask : ndarray of shape (height, width), bool, optional
        Where the scene is known to be static (used to measure the drift).
    """
    if frame.shape != background.image.shape:
        raise InvalidInputError(
            f"frame of shape {frame.shape} does not match the background's "
            f"{background.image.shape}",
            field="frame",
        )
    if n_points < 8:
        raise InvalidInputError(f"n_points must be at least 8, got {n_points}", field="n_points")
    shift = (0.0, 0.0)
    if stabilise:
        shift = estimate_shift(frame, background.image, static_mask)
        if abs(shift[0]) > 0.25 or abs(shift[1]) > 0.25:
            frame = shift_image(frame, -shift[0], -shift[1])
    blurred = cv2.GaussianBlur(frame, (5, 5), 0)
    diff = channel_max(cv2.absdiff(blurred, background.blurred))
    mask = (diff > diff_threshold).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((7, 7), np.uint8))
    n_blobs, blobs, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    empty = Silhouette(np.zeros((0, 2)), np.zeros(0), np.zeros(2), 1.0, 0.0, shift)
    if n_blobs <= 1:
        return empty
    areas = stats[1:, cv2.CC_STAT_AREA]
    largest = float(areas.max())
    keep = 1 + np.flatnonzero(areas >= max(0.05 * largest, 20))
    foreground = np.isin(blobs, keep)
    dominance = largest / float(areas[keep - 1].sum())

    edges = colour_canny(blurred, canny_low, canny_high) > 0
    near_foreground = cv2.dilate(foreground.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    core = cv2.erode(foreground.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    # A background edge is subtracted unless the frame clearly differs from the background there.
    silhouette_edges = edges & near_foreground & (~background.edges | core)
    ys, xs = np.nonzero(silhouette_edges)
    if xs.size < 8:
        return empty
    chosen = _grid_sample(xs, ys, n_points)
    xs, ys = xs[chosen], ys[chosen]
    grey = cv2.cvtColor(blurred, cv2.COLOR_BGR2GRAY)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)[ys, xs]
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)[ys, xs]
    orientation = np.mod(np.arctan2(gy, gx), np.pi).astype(np.float64)
    fy, fx = np.nonzero(foreground)
    centre = np.array([np.median(fx), np.median(fy)], dtype=np.float64)
    low, high = np.percentile(fy, [2.0, 98.0])
    scale = max(float(high - low), 8.0)
    coverage = min(xs.size / n_points, 1.0)
    quality = float(coverage * dominance)
    points = np.column_stack([xs, ys]).astype(np.float64)
    return Silhouette(points, orientation, centre, scale, quality, shift)
