"""Silhouette comparison (thesis 7.1): point descriptors, greedy matching, eq. 7.2 distance.

Each point is described by its shape context (a log-polar histogram of where the other points of
its silhouette lie) and by its position and edge orientation in the silhouette's normalised frame
(centre at the athlete's median, unit = the athlete's height): the thesis's "shape context" and
"Hausdorff with gradient" point measures, combined. Histograms are compared by the Hellinger
distance, which, unlike chi-squared, is one matrix product for all point pairs at once.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .silhouettes import Silhouette

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def shape_context(
    points: FloatArray,
    *,
    n_radial: int = 5,
    n_angular: int = 12,
    r_inner: float = 0.125,
    r_outer: float = 2.0,
) -> FloatArray:
    """Shape context descriptors of a point set.

    Parameters
    ----------
    points : ndarray of shape (n_points, 2)
    n_radial, n_angular : int
        Log-polar bins: radial rings (log-spaced between ``r_inner`` and ``r_outer`` times the
        mean pairwise distance) and angular sectors (absolute angles: the camera is upright).

    Returns
    -------
    ndarray of shape (n_points, n_radial * n_angular)
        Square roots of the normalised histograms, so that the dot product of two rows is the
        Bhattacharyya coefficient of the two histograms.

    Each pair of points is measured once: its distance is the same from either end, and seen
    from the other end its direction is turned by half a circle. Only the directions that lie
    on a sector's edge after the half-turn (edge pixels in a row, or at 45 degrees, and repeated
    points) are measured again from the other end, where the half-turn's rounding could move
    them into the next sector.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InvalidInputError(f"points must have shape (n, 2), got {pts.shape}", field="points")
    n = pts.shape[0]
    n_bins = n_radial * n_angular
    if n < 2:
        return np.zeros((n, n_bins))
    first, second = _pairs(n)
    # Coordinates apart: gathering one column at a time is cheaper than gathering rows.
    xs, ys = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    dx, dy = xs[second] - xs[first], ys[second] - ys[first]
    dist = np.hypot(dx, dy)
    mean = 2.0 * dist.sum() / (n * (n - 1))
    if mean <= 0:
        return np.zeros((n, n_bins))
    edges = np.logspace(np.log10(r_inner), np.log10(r_outer), n_radial)
    ring = np.searchsorted(edges, dist / mean)
    near = ring < n_radial
    dx, dy, ring = dx[near], dy[near], ring[near]
    # Where the second point lies from the first (in sectors), and the first from the second.
    turns = (np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * n_angular
    out = turns.astype(np.intp) % n_angular
    behind = turns + n_angular / 2
    back = behind.astype(np.intp) % n_angular
    edge = np.flatnonzero(np.abs(behind - np.round(behind)) < 1e-9)
    if edge.size:
        # ``+ 0.0``: the negated zero of two equal coordinates is the zero a subtraction gives.
        reverse_x, reverse_y = -dx[edge] + 0.0, -dy[edge] + 0.0
        turned = (np.arctan2(reverse_y, reverse_x) + np.pi) / (2 * np.pi) * n_angular
        back[edge] = turned.astype(np.intp) % n_angular
    flat = np.concatenate([
        first[near] * n_bins + ring * n_angular + out,
        second[near] * n_bins + ring * n_angular + back,
    ])  # fmt: skip
    hist = np.bincount(flat, minlength=n * n_bins).reshape(n, n_bins).astype(np.float64)
    totals = hist.sum(axis=1, keepdims=True)
    np.divide(hist, totals, out=hist, where=totals > 0)
    return np.sqrt(hist)


@functools.lru_cache(maxsize=8)
def _pairs(n: int) -> tuple[IntArray, IntArray]:
    """Every pair ``(i, j)`` of ``n`` points with ``i < j``, as two index arrays."""
    first, second = (index.astype(np.intp) for index in np.triu_indices(n, 1))
    first.flags.writeable = second.flags.writeable = False
    return first, second


@dataclass(frozen=True)
class MatchWeights:
    """Weights of the point-pair cost: shape context, position and orientation terms.

    ``position`` multiplies the distance in units of the athlete's height; ``orientation``
    multiplies ``(1 - cos 2(theta_p - theta_q)) / 2``, 0 for parallel edges, 1 for perpendicular.
    """

    shape: float = 1.0
    position: float = 2.0
    orientation: float = 0.3


@dataclass(frozen=True)
class SilhouetteDescriptor:
    """A silhouette with its point descriptors, computed once and reused for every comparison."""

    silhouette: Silhouette
    normalised: FloatArray
    context: FloatArray
    coarse: FloatArray
    doubled_angle: FloatArray

    @classmethod
    def of(cls, silhouette: Silhouette) -> SilhouetteDescriptor:
        normalised = silhouette.normalised
        twice = 2.0 * silhouette.orientation
        return cls(
            silhouette,
            normalised,
            shape_context(normalised),
            coarse_descriptor(normalised),
            np.column_stack([np.cos(twice), np.sin(twice)]),
        )


def coarse_descriptor(normalised: FloatArray, *, grid: int = 10, extent: float = 0.8) -> FloatArray:
    """A cheap global descriptor for prefiltering: a blurred occupancy grid of the points.

    Parameters
    ----------
    normalised : ndarray of shape (n_points, 2)
        Points in the silhouette's normalised frame.
    grid : int
        Cells per side of the occupancy grid covering ``[-extent, extent]^2``.

    Returns
    -------
    ndarray of shape (grid * grid,), unit L2 norm (zeros for an empty silhouette).
    """
    if normalised.shape[0] == 0:
        return np.zeros(grid * grid)
    cells = np.clip(((normalised + extent) / (2 * extent) * grid).astype(np.intp), 0, grid - 1)
    occupancy = np.zeros((grid, grid))
    np.add.at(occupancy, (cells[:, 1], cells[:, 0]), 1.0)
    padded = np.pad(occupancy, 1)
    blurred = (
        4 * padded[1:-1, 1:-1]
        + padded[:-2, 1:-1]
        + padded[2:, 1:-1]
        + padded[1:-1, :-2]
        + padded[1:-1, 2:]
    )
    flat = blurred.ravel()
    return flat / max(float(np.linalg.norm(flat)), 1e-12)


def point_costs(
    a: SilhouetteDescriptor, b: SilhouetteDescriptor, weights: MatchWeights = MatchWeights()
) -> FloatArray:
    """Cost of matching every point of ``a`` with every point of ``b``, shape (n_a, n_b).

    All three terms reduce to matrix products (the orientation term through
    ``cos 2(x - y) = cos 2x cos 2y + sin 2x sin 2y``), so one comparison costs a few BLAS calls.
    """
    shape = 1.0 - a.context @ b.context.T
    squared = (
        (a.normalised**2).sum(axis=1)[:, None]
        + (b.normalised**2).sum(axis=1)[None, :]
        - 2.0 * (a.normalised @ b.normalised.T)
    )
    position = np.sqrt(np.maximum(squared, 0.0))
    parallel = a.doubled_angle @ b.doubled_angle.T
    costs: FloatArray = (
        weights.shape * shape
        + weights.position * position
        + (0.5 * weights.orientation) * (1.0 - parallel)
    )
    return costs


def greedy_match(costs: FloatArray, threshold: float) -> tuple[IntArray, IntArray]:
    """Greedy one-to-one matching of thesis 7.1.

    Repeatedly take the smallest remaining cost ``D(r, c)``, match row ``r`` with column ``c``,
    and strike out row ``r`` and column ``c``, until the smallest remaining cost exceeds
    ``threshold``.

    Implemented in rounds over the costs within ``threshold`` only (a few hundredths of a
    silhouette pair's), sorted once: every pair whose cost is the smallest of both its row
    and its column among what remains is one the sequential procedure takes too (nothing it
    conflicts with is smaller), so a round takes all of them at once. The pairs are exactly
    the sequential procedure's (ties broken, as it breaks them, in row-major order); they are
    returned in its order (ascending cost; equal costs by round, then by row).

    Parameters
    ----------
    costs : ndarray of shape (n, m)
    threshold : float

    Returns
    -------
    rows, cols : ndarray of shape (k,)
        Matched index pairs, in the order the sequential procedure takes them.
    """
    d = np.asarray(costs, dtype=np.float64)
    if d.ndim != 2:
        raise InvalidInputError(f"costs must be 2-D, got ndim={d.ndim}", field="costs")
    n_rows, n_cols = d.shape
    within = np.flatnonzero(d <= threshold)  # also leaves NaN out
    # Ascending cost; equal costs in row-major order, as the sequential procedure meets them.
    within = within[np.argsort(d.ravel()[within], kind="stable")]
    rows, cols = np.divmod(within, max(n_cols, 1))
    rows_out: list[IntArray] = []
    cols_out: list[IntArray] = []
    while rows.size:
        position = np.arange(rows.size)
        # Each row's (column's) first remaining pair, in that order.
        first_of_row = np.full(n_rows, rows.size, dtype=np.intp)
        first_of_col = np.full(n_cols, rows.size, dtype=np.intp)
        np.minimum.at(first_of_row, rows, position)
        np.minimum.at(first_of_col, cols, position)
        mutual = (first_of_row[rows] == position) & (first_of_col[cols] == position)
        taken_rows, taken_cols = rows[mutual], cols[mutual]
        by_row = np.argsort(taken_rows, kind="stable")
        rows_out.append(taken_rows[by_row])
        cols_out.append(taken_cols[by_row])
        row_taken = np.zeros(n_rows, dtype=bool)
        col_taken = np.zeros(n_cols, dtype=bool)
        row_taken[taken_rows] = True
        col_taken[taken_cols] = True
        left = ~(row_taken[rows] | col_taken[cols])
        rows, cols = rows[left], cols[left]
    if not rows_out:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty
    matched_rows = np.concatenate(rows_out)
    matched_cols = np.concatenate(cols_out)
    order = np.argsort(d[matched_rows, matched_cols], kind="stable")
    return matched_rows[order].astype(np.intp), matched_cols[order].astype(np.intp)


@dataclass(frozen=True)
class Match:
    """The outcome of comparing two silhouettes.

    ``rows`` index points of the first silhouette, ``cols`` their matches in the second;
    ``distance`` is eq. 7.2.
    """

    rows: IntArray
    cols: IntArray
    distance: float
    alpha: float


def eq72_distance(
    p: FloatArray, q: FloatArray, rows: IntArray, cols: IntArray, *, alpha_offset: float = 0.0
) -> tuple[float, float]:
    """Silhouette distance of eq. 7.2 and its weight alpha.

    ``d = alpha * sum_i ||p_i - q_C(i)||`` over the matched pairs, with
    ``alpha = alpha_offset + unmatched / matched`` (points of both silhouettes counted). The
    default is the thesis's alpha, the bare ratio. It vanishes whenever every point finds a
    match, so all silhouettes within the matching threshold of each other are at distance 0;
    ``alpha_offset=1`` keeps eq. 7.1's sum as the measure then, at the price of a distance that
    shrinks again as fewer points match. No match at all gives ``inf``.

    Parameters
    ----------
    p : ndarray of shape (n, 2)
    q : ndarray of shape (m, 2)
    rows, cols : ndarray of shape (k,)
    """
    k = rows.size
    if k == 0:
        return float("inf"), float("inf")
    unmatched = p.shape[0] + q.shape[0] - 2 * k
    alpha = alpha_offset + unmatched / (2.0 * k)
    total = float(np.hypot(*(p[rows] - q[cols]).T).sum())
    return alpha * total, alpha


def match_silhouettes(
    a: SilhouetteDescriptor,
    b: SilhouetteDescriptor,
    *,
    threshold: float = 0.45,
    weights: MatchWeights = MatchWeights(),
    alpha_offset: float = 0.0,
) -> Match:
    """Match the points of two silhouettes and measure their distance (eq. 7.2).

    Positions in the distance are in the normalised frame (units of the athlete's height), so
    the distance does not depend on image size.
    """
    if a.normalised.shape[0] == 0 or b.normalised.shape[0] == 0:
        empty = np.zeros(0, np.intp)
        return Match(empty, empty, float("inf"), float("inf"))
    rows, cols = greedy_match(point_costs(a, b, weights), threshold)
    distance, alpha = eq72_distance(
        a.normalised, b.normalised, rows, cols, alpha_offset=alpha_offset
    )
    return Match(rows, cols, distance, alpha)
