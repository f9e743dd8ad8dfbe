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
    return h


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
    return mapped


@dataclass(frozen=True)
class Transfer:
    """A transferred joint.

    Attributes
    ----------
    position : ndarray of shape (2,)
        Pixel ``(x, y)`` in the new frame, NaN when undecidable.
    confidence : float
        In ``[0, 1]``.
    support : float
        Sum of the weights of the correspondences used.
    residual : float
        Weighted RMS residual of the fit, in units of the athlete's height.
    model : str
        "homography", "affine", "translation" or "none".
    """

    position: FloatArray
    confidence: float
    support: float
    residual: float
    model: str


_NONE = Transfer(np.full(2, np.nan), 0.0, 0.0, float("inf"), "none")


def transfer_joint(
    joint: FloatArray,
    key_points: FloatArray,
    frame_points: FloatArray,
    scale: float,
    *,
    radius: float = 0.12,
    min_support: float = 3.0,
    full_support: float = 12.0,
    residual_scale: float = 0.03,
) -> Transfer:
    """Carry one labelled joint from a key frame to a new frame.

    The correspondences near the joint (Gaussian weights of width ``radius`` times ``scale``)
    fit a homography; with too few, or a fit that is unstable, an affine map, then a pure
    translation. Confidence grows with the support and falls with the fit residual.

    Parameters
    ----------
    joint : ndarray of shape (2,)
        The labelled joint in the key frame, pixels.
    key_points, frame_points : ndarray of shape (k, 2)
        Matched silhouette points: key frame and new frame, pixels, row by row.
    scale : float
        The athlete's height in the key frame, pixels.
    radius : float
        Neighbourhood size as a share of ``scale``.
    min_support : float
        Below this total weight the joint is undecidable (2.5).
    full_support : float
        Total weight at which support no longer limits confidence.
    residual_scale : float
        Residual (share of ``scale``) at which confidence falls to exp(-1/2).
    """
    if not np.all(np.isfinite(joint)) or key_points.shape[0] == 0:
        return _NONE
    sigma = radius * scale
    d2 = ((key_points - joint) ** 2).sum(axis=1)
    weights = np.exp(-0.5 * d2 / (sigma * sigma))
    near = weights > 0.02
    support = float(weights[near].sum())
    if support < min_support or near.sum() < 3:
        return Transfer(np.full(2, np.nan), 0.0, support, float("inf"), "none")
    src, dst, w = key_points[near], frame_points[near], weights[near]
    candidates: list[tuple[str, FloatArray]] = []
    if near.sum() >= 8:
        candidates.append(("homography", fit_homography(src, dst, w)))
    candidates.append(("affine", fit_affine(src, dst, w)))
    shift = ((dst - src) * w[:, None]).sum(axis=0) / w.sum()
    candidates.append(("translation", np.array([[1, 0, shift[0]], [0, 1, shift[1]], [0, 0, 1.0]])))
    for model, h in candidates:
        mapped = apply_homography(h, src)
        position = apply_homography(h, joint[None, :])[0]
        if not np.all(np.isfinite(position)) or not np.all(np.isfinite(mapped)):
            continue
        # A local map may only move the joint about as far as its neighbours move; a wild
        # extrapolation (a near-degenerate fit) falls back to the next, simpler model.
        reach = float(np.hypot(*(position - joint - shift)))
        if model != "translation" and reach > 2.0 * sigma:
            continue
        residual = float(np.sqrt((((mapped - dst) ** 2).sum(axis=1) * w).sum() / w.sum())) / scale
        confidence = min(support / full_support, 1.0) * float(
            np.exp(-0.5 * (residual / residual_scale) ** 2)
        )
        return Transfer(position, confidence, support, residual, model)
    return Transfer(np.full(2, np.nan), 0.0, support, float("inf"), "none")
