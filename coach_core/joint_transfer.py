"""Joint transfer from a key frame to a new frame by a local homography (thesis 7.1, fig. 7.5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError

FloatArray = NDArray[np.float64]


def _normaliser(points: FloatArray, weights: FloatArray) -> FloatArray:
    """Hartley normalisation: weighted centroid to the origin, mean distance sqrt(2)."""
    w = weights / weights.sum()
    centre = (points * w[:, None]).sum(axis=0)
    spread = float((np.hypot(*(points - centre).T) * w).sum())
    s = np.sqrt(2.0) / max(spread, 1e-12)
    return np.array([[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]])


def fit_homography(
    src: FloatArray, dst: FloatArray, weights: FloatArray | None = None
) -> FloatArray:
    """Weighted least-squares homography ``H`` with ``dst ~ H src`` (normalised DLT).

    Solves ``q_i x H p_i = 0`` in the least-squares sense, each correspondence weighted.

    Parameters
    ----------
    src, dst : ndarray of shape (n, 2), n >= 4
    weights : ndarray of shape (n,), optional

    Returns
    -------
    ndarray of shape (3, 3), scaled so that ``H[2, 2] == 1`` where possible.
    """
    p = np.asarray(src, dtype=np.float64)
    q = np.asarray(dst, dtype=np.float64)
    if p.shape != q.shape or p.ndim != 2 or p.shape[1] != 2:
        raise InvalidInputError(
            f"src and dst must both have shape (n, 2), got {p.shape} and {q.shape}", field="src"
        )
    if p.shape[0] < 4:
        raise InvalidInputError(
            f"a homography needs at least 4 correspondences, got {p.shape[0]}", field="src"
        )
    w = np.ones(p.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    tp, tq = _normaliser(p, w), _normaliser(q, w)
    ph = np.column_stack([p, np.ones(len(p))]) @ tp.T
    qh = np.column_stack([q, np.ones(len(q))]) @ tq.T
    zeros = np.zeros_like(ph)
    upper = np.hstack([zeros, -qh[:, 2:3] * ph, qh[:, 1:2] * ph])
    lower = np.hstack([qh[:, 2:3] * ph, zeros, -qh[:, 0:1] * ph])
    sw = np.sqrt(w)[:, None]
    system = np.vstack([upper * sw, lower * sw])
    _, _, vt = np.linalg.svd(system)
    h = vt[-1].reshape(3, 3)
    h = np.linalg.inv(tq) @ h @ tp
    if abs(h[2, 2]) > 1e-12:
        h = h / h[2, 2]
    homography: FloatArray = h
    return homography


def fit_affine(src: FloatArray, dst: FloatArray, weights: FloatArray | None = None) -> FloatArray:
    """Weighted least-squares affine map as a 3x3 matrix (last row 0, 0, 1); n >= 3."""
    p = np.asarray(src, dtype=np.float64)
    q = np.asarray(dst, dtype=np.float64)
    w = np.ones(p.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    design = np.column_stack([p, np.ones(len(p))]) * np.sqrt(w)[:, None]
    solution, *_ = np.linalg.lstsq(design, q * np.sqrt(w)[:, None], rcond=None)
    return np.vstack([solution.T, [0.0, 0.0, 1.0]])


def apply_homography(h: FloatArray, points: FloatArray) -> FloatArray:
    """Map points of shape (n, 2) through ``h`` (3, 3); points sent to infinity become NaN."""
    pts = np.asarray(points, dtype=np.float64)
    homogeneous = np.column_stack([pts, np.ones(len(pts))]) @ h.T
    z = homogeneous[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        mapped = homogeneous[:, :2] / z
    mapped[np.abs(z[:, 0]) < 1e-12] = np.nan
    out: FloatArray = mapped
    return out


MODELS = ("none", "translation", "affine", "homography")


@dataclass(frozen=True)
class Transfer:
    """Joints carried from a key frame to a new frame.

    Attributes
    ----------
    positions : ndarray of shape (n_joints, 2)
        Pixel ``(x, y)`` in the new frame, NaN where undecidable.
    confidence : ndarray of shape (n_joints,)
        In ``[0, 1]``.
    support : ndarray of shape (n_joints,)
        Sum of the weights of the correspondences near each joint.
    residual : ndarray of shape (n_joints,)
        Weighted RMS residual of each fit, in units of the athlete's height (inf when none).
    model : ndarray of shape (n_joints,), int
        Index into :data:`MODELS` of the map used per joint.
    """

    positions: FloatArray
    confidence: FloatArray
    support: FloatArray
    residual: FloatArray
    model: NDArray[np.intp]


def _batched_normaliser(points: FloatArray, weights: FloatArray) -> FloatArray:
    """Per-joint Hartley normalisation matrices, shape (n_joints, 3, 3)."""
    w = weights / np.maximum(weights.sum(axis=1, keepdims=True), 1e-300)
    centre = w @ points
    spread = (
        np.hypot(points[None, :, 0] - centre[:, None, 0], points[None, :, 1] - centre[:, None, 1])
        * w
    ).sum(axis=1)
    s = np.sqrt(2.0) / np.maximum(spread, 1e-12)
    t = np.zeros((len(s), 3, 3))
    t[:, 0, 0] = t[:, 1, 1] = s
    t[:, 0, 2] = -s * centre[:, 0]
    t[:, 1, 2] = -s * centre[:, 1]
    t[:, 2, 2] = 1.0
    return t


# The two rows of q x H p = 0 that the DLT keeps, as maps of the 9-vector kron(q, p) (entry
# 3a + b is q_a p_b) to rows over H's entries (row-major): [0, -q_z p, q_y p] and
# [q_z p, 0, -q_x p].
_UPPER_ROW = np.zeros((9, 9))
_LOWER_ROW = np.zeros((9, 9))
for _b in range(3):
    _UPPER_ROW[3 + _b, 6 + _b], _UPPER_ROW[6 + _b, 3 + _b] = -1.0, 1.0
    _LOWER_ROW[_b, 6 + _b], _LOWER_ROW[6 + _b, _b] = 1.0, -1.0


def _batched_homographies(
    p: FloatArray, q: FloatArray, w: FloatArray, *, tight: float = 50.0
) -> FloatArray:
    """Weighted normalised-DLT homographies for every weight row of ``w`` (n_joints, k): for
    each row, :func:`fit_homography` of the points with those weights (the same maps, to
    rounding: ``tests/test_joint_transfer.py``).

    Each fit's normal matrix is summed from the points' second moments rather than from its
    own design matrix. Hartley's normalisation is a similarity per fit, so ``kron(Tq q, Tp p) =
    (Tq ⊗ Tp) kron(q, p)``: the moments ``sum_i w_i kron(q_i, p_i) kron(q_i, p_i)^T`` of all
    the fits come from one matrix product, and each fit's normalised normal matrix from them by
    its own 9 x 9 change of basis. The points are first brought to unit spread together, so
    the moments stay of order one. That change of basis loses digits as a fit's points spread
    less than all of them (the maps agree with the single fits to 1e-12 px at an eighth of
    the spread, a joint's neighbourhood in a silhouette, and 3e-10 px at a hundredth), so a
    fit whose points spread less than ``1 / tight`` of all of them is made by
    :func:`fit_homography` instead.
    """
    everyone = np.ones((1, len(p)))
    gp, gq = _batched_normaliser(p, everyone)[0], _batched_normaliser(q, everyone)[0]
    ones = np.ones((len(p), 1))
    pg = np.hstack([p, ones]) @ gp.T
    qg = np.hstack([q, ones]) @ gq.T
    tp, tq = _batched_normaliser(pg[:, :2], w), _batched_normaliser(qg[:, :2], w)
    kron = (qg[:, :, None] * pg[:, None, :]).reshape(-1, 9)
    moments = (w @ (kron[:, :, None] * kron[:, None, :]).reshape(-1, 81)).reshape(-1, 9, 9)
    basis = (tq[:, :, None, :, None] * tp[:, None, :, None, :]).reshape(-1, 9, 9)
    normalised = basis @ moments @ basis.transpose(0, 2, 1)
    normal = _UPPER_ROW @ normalised @ _UPPER_ROW.T + _LOWER_ROW @ normalised @ _LOWER_ROW.T
    _, vectors = np.linalg.eigh(normal)
    h = vectors[:, :, 0].reshape(-1, 3, 3)
    h = np.linalg.inv(gq) @ np.linalg.inv(tq) @ h @ tp @ gp
    corner = h[:, 2:3, 2:3]
    usable = np.abs(corner) > 1e-12
    homographies: FloatArray = np.where(usable, h / np.where(usable, corner, 1.0), h)
    # Hartley's scale of a fit, in the pooled frame, is the ratio of the two spreads.
    for row in np.flatnonzero((tp[:, 0, 0] > tight) | (tq[:, 0, 0] > tight)):
        near = w[row] > 0
        if near.sum() >= 4:
            homographies[row] = fit_homography(p[near], q[near], w[row, near])
    return homographies


def _batched_affines(p: FloatArray, q: FloatArray, w: FloatArray) -> FloatArray:
    x = np.hstack([p, np.ones((len(p), 1))])
    weighted = w[:, :, None] * x[None]  # (n_joints, k, 3)
    normal = weighted.transpose(0, 2, 1) @ x + 1e-9 * np.eye(3)
    rhs = weighted.transpose(0, 2, 1) @ q
    solution = np.linalg.solve(normal, rhs)
    out = np.zeros((w.shape[0], 3, 3))
    out[:, :2, :] = solution.transpose(0, 2, 1)
    out[:, 2, 2] = 1.0
    return out


def _map(h: FloatArray, points: FloatArray) -> FloatArray:
    """Map ``points`` (k, 2) through every ``h`` (n, 3, 3): shape (n, k, 2), NaN at infinity."""
    homogeneous = np.hstack([points, np.ones((len(points), 1))]) @ h.transpose(0, 2, 1)
    z = homogeneous[..., 2:3]
    safe = np.where(np.abs(z) < 1e-12, np.nan, z)
    mapped: FloatArray = homogeneous[..., :2] / safe
    return mapped


def transfer_joints(
    joints: FloatArray,
    key_points: FloatArray,
    frame_points: FloatArray,
    scale: float,
    *,
    radius: float = 0.12,
    min_support: float = 3.0,
    full_support: float = 12.0,
    residual_scale: float = 0.03,
    min_weight: float = 0.02,
    min_near: int = 3,
    homography_near: int = 8,
    max_reach: float = 2.0,
) -> Transfer:
    """Carry labelled joints from a key frame to a new frame (thesis 7.1, fig. 7.5).

    For each joint, the correspondences near it (Gaussian weights of width ``radius`` times
    ``scale``) fit a least-squares homography ``q_i x H p_i = 0``. With fewer than 8 points near
    the joint, or a homography that throws the joint much farther than its neighbours move
    (a near-degenerate fit), an affine map is used, and failing that a translation. Confidence
    grows with the support and falls with the fit residual; with support under ``min_support``
    the joint is undecidable (2.5) and NaN.

    Parameters
    ----------
    joints : ndarray of shape (n_joints, 2)
        Labelled joints in the key frame, pixels; NaN for hidden ones.
    key_points, frame_points : ndarray of shape (k, 2)
        Matched silhouette points: key frame and new frame, pixels, row by row.
    scale : float
        The athlete's height in the key frame, pixels.
    radius : float
        Neighbourhood size as a share of ``scale``.
    min_support : float
        Least total weight of the correspondences near a joint for it to be decidable.
    full_support : float
        Total weight at which support no longer limits confidence.
    residual_scale : float
        Residual (share of ``scale``) at which confidence falls to exp(-1/2).
    min_weight : float
        Correspondences weighted less than this (about 2.8 widths away) do not count.
    min_near : int
        Fewest counted correspondences near a joint for it to be decidable.
    homography_near : int
        Fewest counted correspondences near a joint for a homography to be fitted (8 above the
        four it needs, against noise).
    max_reach : float
        An affine map or homography that throws the joint more than this many widths beyond
        its neighbours' mean shift is near-degenerate, and not used.
    """
    joints = np.asarray(joints, dtype=np.float64).reshape(-1, 2)
    n = joints.shape[0]
    positions = np.full((n, 2), np.nan)
    confidence = np.zeros(n)
    residual = np.full(n, np.inf)
    model = np.zeros(n, dtype=np.intp)
    support = np.zeros(n)
    labelled = np.all(np.isfinite(joints), axis=1)
    k = key_points.shape[0]
    if k < 3 or not labelled.any():
        return Transfer(positions, confidence, support, residual, model)
    sigma = radius * scale
    d2 = ((key_points[None, :, :] - np.where(labelled[:, None], joints, 0.0)[:, None, :]) ** 2).sum(
        axis=2
    )
    weights = np.exp(-0.5 * d2 / (sigma * sigma))
    weights[weights < min_weight] = 0.0
    weights[~labelled] = 0.0
    support = weights.sum(axis=1)
    near = (weights > 0).sum(axis=1)
    decidable = labelled & (support >= min_support) & (near >= min_near)
    if not decidable.any():
        return Transfer(positions, confidence, support, residual, model)
    idx = np.flatnonzero(decidable)
    w = weights[idx]
    src = joints[idx]
    shift = (w @ (frame_points - key_points)) / w.sum(axis=1, keepdims=True)
    translation = np.tile(np.eye(3), (len(idx), 1, 1))
    translation[:, :2, 2] = shift
    candidates = [(1, translation), (2, _batched_affines(key_points, frame_points, w))]
    homography_ok = near[idx] >= homography_near
    if homography_ok.any():
        candidates.append((3, _batched_homographies(key_points, frame_points, w)))
    chosen = np.zeros(len(idx), dtype=np.intp)
    best = np.full((len(idx), 2), np.nan)
    fit_residual = np.full(len(idx), np.inf)
    for code, h in candidates:
        joint_at = (h @ np.hstack([src, np.ones((len(idx), 1))])[:, :, None])[:, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            moved = joint_at[:, :2] / joint_at[:, 2:3]
        mapped = _map(h, key_points)
        error = ((mapped - frame_points[None]) ** 2).sum(axis=2)
        with np.errstate(invalid="ignore"):
            rms = np.sqrt((np.nan_to_num(error, nan=np.inf) * w).sum(axis=1) / w.sum(axis=1))
        reach = np.hypot(*(moved - src - shift).T)
        ok = np.all(np.isfinite(moved), axis=1) & np.isfinite(rms)
        if code > 1:
            ok &= reach <= max_reach * sigma
        if code == 3:
            ok &= homography_ok
        # Later (richer) models replace earlier ones wherever they are sound.
        best[ok] = moved[ok]
        fit_residual[ok] = rms[ok] / scale
        chosen[ok] = code
    positions[idx] = best
    residual[idx] = fit_residual
    model[idx] = chosen
    confidence[idx] = np.minimum(support[idx] / full_support, 1.0) * np.exp(
        -0.5 * (fit_residual / residual_scale) ** 2
    )
    confidence[idx[chosen == 0]] = 0.0
    return Transfer(positions, confidence, support, residual, model)
