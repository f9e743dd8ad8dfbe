"""Silhouettes: the athlete's edge points with their gradient orientation (thesis 7.1).

Canny edges are found in colour (per channel, then combined) and the edges of the background
are subtracted. Where the thesis subtracts edges only, this module also gates the edges by a
colour-difference foreground mask, so that scenery edges that shift with a slight camera drift or
flicker with compression do not enter the silhouette. The camera drift itself is removed first by
phase correlation against the background.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from .background import ShiftEstimator, channel_max, shift_image, thumbnail, unlike_share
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
        Height of the athlete's foreground, pixels (between two quantiles of its rows, the 2nd
        and 98th percentiles by default: see :func:`extract_silhouette`).
    quality : float
        In ``[0, 1]``: how trustworthy the silhouette is (enough edge points, one dominant
        foreground blob). Below about 0.3 the frame is hard to track.
    shift : (dx, dy)
        Camera drift of the frame against the background, pixels.
    dense_points, dense_orientation : ndarray, optional
        A denser sample of the same edges (a few times ``points``), for fitting the skeleton to
        the frame (:mod:`.articulated`); None where only the matching sample was kept.
    scene : float
        In ``[0, 1]``: whether the frame shows the background's scene at all, 0 where most of
        it differs from the background (another scene: no athlete to label there, so no key
        frame; see ``other_scene`` of :func:`extract_silhouette`).
    """

    points: FloatArray
    orientation: FloatArray
    centre: FloatArray
    scale: float
    quality: float
    shift: tuple[float, float] = (0.0, 0.0)
    dense_points: FloatArray | None = None
    dense_orientation: FloatArray | None = None
    scene: float = 1.0

    @property
    def fit_points(self) -> tuple[FloatArray, FloatArray]:
        """The densest edge sample held, and its orientation."""
        if self.dense_points is None or self.dense_orientation is None:
            return self.points, self.orientation
        return self.dense_points, self.dense_orientation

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
        self._shift: tuple[int, ShiftEstimator] | None = None

    def shift_estimator(self, static_mask: NDArray[np.bool_] | None) -> ShiftEstimator:
        """The drift estimator against this plate (kept while ``static_mask`` is the same)."""
        if self._shift is None or self._shift[0] != id(static_mask):
            # Half a pixel of drift is harmless to edge subtraction (background edges are
            # dilated by a pixel), so a coarse scale serves.
            self._shift = (id(static_mask), ShiftEstimator(self.image, static_mask, max_side=160))
        return self._shift[1]


#: A background model and the mask of its static scene (None where none is known).
ShotModel = tuple[BackgroundModel, NDArray[np.bool_] | None]


class Shots:
    """The background models of a clip that cuts between shots, one per shot
    (:func:`coach_core.background.shot_groups`): each frame is cut against the model of the shot
    it shows, the one whose plate its thumbnail differs from over the least of its pixels."""

    def __init__(self, plates: Sequence[ShotModel], *, threshold: float = 30.0) -> None:
        if not plates:
            raise InvalidInputError("at least one background is needed", field="background")
        self.plates = list(plates)
        self.threshold = threshold
        self._thumbs = [thumbnail(model.image) for model, _ in self.plates]

    def __call__(self, frame: Image) -> ShotModel:
        """The model and static mask that ``frame`` is cut against."""
        if len(self.plates) == 1:
            return self.plates[0]
        small = thumbnail(frame)
        shares = [unlike_share(small, thumb, self.threshold) for thumb in self._thumbs]
        return self.plates[int(np.argmin(shares))]


def colour_canny(image: Image, low: float, high: float) -> NDArray[np.uint8]:
    """Canny edges of a BGR image: the union of the edges of its three channels."""
    edges = cv2.Canny(image[..., 0], low, high)
    edges |= cv2.Canny(image[..., 1], low, high)
    edges |= cv2.Canny(image[..., 2], low, high)
    union: NDArray[np.uint8] = edges
    return union


def _grid_sample(
    xs: NDArray[np.intp],
    ys: NDArray[np.intp],
    n_points: int,
    *,
    oversample: float = 3.0,
    shrink: float = 1.5,
) -> NDArray[np.intp]:
    """Indices of about ``n_points`` edge pixels spread evenly over the edge map.

    The map is cut into square cells, first of a size the edges cross about ``oversample``
    times ``n_points`` of, and one edge pixel is kept per cell crossed; while fewer than
    ``n_points`` cells are crossed, the cells are made ``shrink`` times smaller (down to one
    pixel).
    """
    count = xs.size
    if count <= n_points:
        return np.arange(count)
    # Edges are curves (often doubled by the three channels): a cell of this size leaves a few
    # times n_points occupied cells; one pixel is kept per cell, then an even subset of those.
    cell = max(count / (oversample * n_points), 1.0)
    order = np.arange(count)
    while True:
        # Each crossed cell's first edge pixel, the cells in row-major order, from a table of
        # the cells (a sort of the pixels would find the same, in more time).
        row, col = (ys // cell).astype(np.int64), (xs // cell).astype(np.int64)
        cells = row * (int(col.max()) + 1) + col
        table = np.full(int(cells.max()) + 1, count, dtype=np.int64)
        np.minimum.at(table, cells, order)
        first = table[table < count]
        if first.size >= n_points or cell <= 1.0:
            break
        cell = max(cell / shrink, 1.0)
    if first.size > n_points:
        first = first[np.linspace(0, first.size - 1, n_points).round().astype(np.intp)]
    return np.sort(first)


def extract_silhouette(
    frame: Image,
    background: BackgroundModel,
    *,
    n_points: int = 200,
    n_dense: int = 320,
    diff_threshold: float = 28.0,
    canny_low: float = 40.0,
    canny_high: float = 110.0,
    stabilise: bool = True,
    static_mask: NDArray[np.bool_] | None = None,
    max_shift: float = 0.03,
    min_shift: float = 0.25,
    blob_share: float = 0.05,
    min_blob: int = 20,
    scale_quantiles: tuple[float, float] = (0.02, 0.98),
    min_scale: float = 8.0,
    other_scene: tuple[float, float] = (0.3, 0.6),
) -> Silhouette:
    """Extract the silhouette of the athlete in ``frame``.

    Parameters
    ----------
    frame : ndarray of shape (height, width, 3)
        BGR frame, the same size as the background.
    background : BackgroundModel
    n_points : int
        Edge elements to sample for matching (the thesis uses about 200).
    n_dense : int
        Edge elements of the denser sample for the skeleton fit; 0 for none.
    diff_threshold : float
        Grey-level difference from the background that marks foreground.
    canny_low, canny_high : float
        Canny hysteresis thresholds, per colour channel.
    stabilise : bool
        Undo camera drift against the background before subtracting it.
    static_mask : ndarray of shape (height, width), bool, optional
        Where the scene is known to be static (used to measure the drift).
    max_shift : float
        Largest drift undone, as a share of the frame's longer side.
    min_shift : float
        Smallest drift undone, pixels: a frame that drifted less is taken as it is.
    blob_share, min_blob : float, int
        Foreground blobs of at least ``blob_share`` times the largest one's area, and of at
        least ``min_blob`` pixels, are the athlete too (a club, or a limb parted from the body
        where its colour meets the background's); smaller ones are noise.
    scale_quantiles : (float, float)
        Quantiles of the foreground's rows between which the athlete's height, the
        silhouette's scale, is measured (so that a few stray pixels above the head or below the
        feet do not count).
    min_scale : float
        Smallest scale, pixels: a sliver of foreground is no athlete's height.
    other_scene : (float, float)
        Shares of the frame unlike the background between which the frame is taken for another
        scene (a cut, an overlay or a fade, a phone's screen over a recording): its ``scene``
        falls from 1 at the first to 0 at the second. An athlete in view of a still camera
        covers under a fifth of the frame (at most 0.19 over the real clips of
        ``bench/real_clips.py``).
    """
    if frame.shape != background.image.shape:
        raise InvalidInputError(
            f"frame of shape {frame.shape} does not match the background's "
            f"{background.image.shape}",
            field="frame",
        )
    if n_points < 8:
        raise InvalidInputError(f"n_points must be at least 8, got {n_points}", field="n_points")
    if not 0.0 <= scale_quantiles[0] < scale_quantiles[1] <= 1.0:
        raise InvalidInputError(
            f"scale_quantiles must be two increasing shares in [0, 1], got {scale_quantiles}",
            field="scale_quantiles",
        )
    if not 0.0 <= other_scene[0] < other_scene[1] <= 1.0:
        raise InvalidInputError(
            f"other_scene must be two increasing shares in [0, 1], got {other_scene}",
            field="other_scene",
        )
    shift = (0.0, 0.0)
    if stabilise:
        shift = background.shift_estimator(static_mask)(frame)
        if max(abs(shift[0]), abs(shift[1])) > max_shift * max(frame.shape[:2]):
            # Beyond drift: a cut or an overlay, not a camera that moved; nothing to undo.
            shift = (0.0, 0.0)
        if abs(shift[0]) > min_shift or abs(shift[1]) > min_shift:
            frame = shift_image(frame, -shift[0], -shift[1])
    # Blurred as the plate is (BackgroundModel), so that the two compare.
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
    keep = 1 + np.flatnonzero(areas >= max(blob_share * largest, min_blob))
    if keep.size == 0:
        # Only specks differ from the background (a grey or broken frame of a cut-off clip).
        return empty
    member = np.zeros(n_blobs, dtype=np.uint8)
    member[keep] = 1
    foreground_area = float(areas[keep - 1].sum())
    dominance = largest / foreground_area
    low_share, high_share = other_scene
    share = foreground_area / float(mask.size)
    same_scene = float(np.clip((high_share - share) / (high_share - low_share), 0.0, 1.0))

    # Everything after this point only concerns the athlete's bounding box (plus a margin).
    height, width = mask.shape
    margin = 4
    x0 = max(int(stats[keep, cv2.CC_STAT_LEFT].min()) - margin, 0)
    y0 = max(int(stats[keep, cv2.CC_STAT_TOP].min()) - margin, 0)
    x1 = min(
        int((stats[keep, cv2.CC_STAT_LEFT] + stats[keep, cv2.CC_STAT_WIDTH]).max()) + margin, width
    )
    y1 = min(
        int((stats[keep, cv2.CC_STAT_TOP] + stats[keep, cv2.CC_STAT_HEIGHT]).max()) + margin, height
    )
    foreground = member[blobs[y0:y1, x0:x1]]
    box = blurred[y0:y1, x0:x1]
    edges = colour_canny(box, canny_low, canny_high) > 0
    near_foreground = cv2.dilate(foreground, np.ones((5, 5), np.uint8)) > 0
    core = cv2.erode(foreground, np.ones((3, 3), np.uint8)) > 0
    # A background edge is subtracted unless the frame clearly differs from the background there.
    silhouette_edges = edges & near_foreground & (~background.edges[y0:y1, x0:x1] | core)
    ys, xs = np.nonzero(silhouette_edges)
    if xs.size < 8:
        return empty
    grey = cv2.cvtColor(box, cv2.COLOR_BGR2GRAY)
    dense_points = dense_orientation = None
    if n_dense > n_points:
        dense = _grid_sample(xs, ys, n_dense)
        dense_points = np.column_stack([xs[dense] + x0, ys[dense] + y0]).astype(np.float64)
        dense_orientation = _orientation_at(grey, xs[dense], ys[dense])
    chosen = _grid_sample(xs, ys, n_points)
    xs, ys = xs[chosen], ys[chosen]
    orientation = _orientation_at(grey, xs, ys)
    rows = foreground.sum(axis=1, dtype=np.int64)
    cols = foreground.sum(axis=0, dtype=np.int64)
    centre = np.array([_quantile(cols, 0.5) + x0, _quantile(rows, 0.5) + y0], dtype=np.float64)
    low, high = scale_quantiles
    scale = max(_quantile(rows, high) - _quantile(rows, low), min_scale)
    coverage = min(xs.size / n_points, 1.0)
    quality = float(coverage * dominance)
    points = np.column_stack([xs + x0, ys + y0]).astype(np.float64)
    return Silhouette(
        points, orientation, centre, scale, quality, shift, dense_points, dense_orientation,
        scene=same_scene,
    )  # fmt: skip


def _quantile(counts: NDArray[np.int64], q: float) -> float:
    """The ``q`` quantile of an index whose histogram is ``counts``."""
    cumulative = np.cumsum(counts)
    return float(np.searchsorted(cumulative, q * cumulative[-1]))


def _orientation_at(
    grey: NDArray[np.uint8], xs: NDArray[np.intp], ys: NDArray[np.intp]
) -> FloatArray:
    """Sobel gradient orientation in ``[0, pi)`` at the given pixels only."""
    height, width = grey.shape
    g = grey.astype(np.int32)  # uint8 sums and differences would wrap around
    x = np.clip(xs, 1, width - 2)
    y = np.clip(ys, 1, height - 2)
    gx = (g[y - 1, x + 1] + 2 * g[y, x + 1] + g[y + 1, x + 1]) - (
        g[y - 1, x - 1] + 2 * g[y, x - 1] + g[y + 1, x - 1]
    )
    gy = (g[y + 1, x - 1] + 2 * g[y + 1, x] + g[y + 1, x + 1]) - (
        g[y - 1, x - 1] + 2 * g[y - 1, x] + g[y - 1, x + 1]
    )
    return np.asarray(np.mod(np.arctan2(gy, gx), np.pi), dtype=np.float64)
