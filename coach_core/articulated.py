"""Articulated refinement of transferred joints against the frame's own silhouette.

The key-frame transfer of 7.1 can only bend a key frame's pose as far as a local homography
reaches: a trial whose backswing goes past every key frame, or whose arms sit between two key
frames, comes out pulled towards the nearest labelled pose. This stage fits the skeleton to the
frame itself, as articulated ICP does (an addition to the thesis):

- Every silhouette point of the key frame is bound to its nearest limb, as a complex coordinate
  ``z`` along that limb: the point is ``a + z (c - a)`` for the limb's end joints ``a`` and
  ``c``. Moving the two joints moves the point by the limb's own rotation and scale.
- Each iteration pairs the moved key points with their nearest frame edge points of a compatible
  orientation, and every frame edge point with its nearest moved key point (without this
  second direction a limb seen along its own edges has nothing to pull it out to where the
  frame's edges end, and poses shrink towards the key frame's), and solves one linear
  least-squares problem for all joint positions: point-to-line distances along the frame edge's
  normal (sampled edges slide along themselves), a weak point-to-point term, a pull towards the
  transferred joints and the key frame's limb lengths.

The point position is linear in the joints (complex multiplication by a fixed ``z``), so every
iteration is a single small linear solve, about a millisecond per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .skeleton import LIMBS, N_JOINTS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_PARENT = np.array([a for a, _ in LIMBS], dtype=np.intp)
_CHILD = np.array([c for _, c in LIMBS], dtype=np.intp)


@dataclass(frozen=True)
class LimbBinding:
    """Key-frame silhouette points bound to the limbs of the key frame's labelled skeleton.

    Attributes
    ----------
    parent, child : ndarray of shape (n_points,)
        Joint indices of the limb each point is bound to.
    z : ndarray of shape (n_points,), complex
        The point as ``parent + z (child - parent)`` in the key frame.
    orientation : ndarray of shape (n_points,)
        The point's edge orientation in the key frame, radians.
    weight : ndarray of shape (n_points,)
        Trust in the binding: 1 on the limb, falling off with the distance from it.
    lengths : ndarray of shape (n_limbs,)
        Limb lengths in the key frame, pixels (NaN where an end joint is hidden).
    """

    parent: IntArray
    child: IntArray
    z: NDArray[np.complex128]
    orientation: FloatArray
    weight: FloatArray
    lengths: FloatArray


def _as_complex(points: FloatArray) -> NDArray[np.complex128]:
    return np.asarray(points[..., 0] + 1j * points[..., 1], dtype=np.complex128)


def bind_points(
    joints: FloatArray,
    points: FloatArray,
    orientation: FloatArray,
    scale: float,
    *,
    reach: float = 0.05,
) -> LimbBinding:
    """Bind each silhouette point of a key frame to its nearest labelled limb.

    Parameters
    ----------
    joints : ndarray of shape (15, 2)
        The key frame's labelled joints, pixels; NaN for hidden ones.
    points : ndarray of shape (n_points, 2)
    orientation : ndarray of shape (n_points,)
    scale : float
        The athlete's height, pixels.
    reach : float
        Distance from a limb (share of ``scale``) over which a point's weight halves: points
        far from every limb (a club, loose clothing) move with the nearest limb but count less.
    """
    a, c = joints[_PARENT], joints[_CHILD]
    usable = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(c), axis=1)
    lengths = np.where(usable, np.hypot(*(c - a).T), np.nan)
    usable &= lengths > 1e-6
    n = points.shape[0]
    if not usable.any() or n == 0:
        empty = np.zeros(0, dtype=np.intp)
        return LimbBinding(empty, empty, np.zeros(0, complex), np.zeros(0), np.zeros(0), lengths)
    limbs = np.flatnonzero(usable)
    pa, pc = a[limbs], c[limbs]
    axis = pc - pa
    along = ((points[:, None, :] - pa[None]) * axis[None]).sum(axis=2) / (axis**2).sum(axis=1)
    nearest = pa[None] + np.clip(along, 0.0, 1.0)[:, :, None] * axis[None]
    gap = np.hypot(*(points[:, None, :] - nearest).transpose(2, 0, 1))
    best = np.argmin(gap, axis=1)
    limb = limbs[best]
    start, end = _as_complex(a[limb]), _as_complex(c[limb])
    z = (_as_complex(points) - start) / (end - start)
    weight = 1.0 / (1.0 + (gap[np.arange(n), best] / (reach * scale)) ** 2)
    return LimbBinding(
        _PARENT[limb], _CHILD[limb], z, np.asarray(orientation, dtype=np.float64), weight, lengths
    )


def _solve(
    columns: IntArray,
    cells: IntArray,
    values: FloatArray,
    targets: FloatArray,
    weights: FloatArray,
    regular: FloatArray,
    x0: FloatArray,
) -> FloatArray:
    """Weighted least squares over rows with four non-zero coefficients each, plus a diagonal
    pull ``regular`` towards ``x0``: the normal equations are summed by column pair (``cells``,
    the flat index of each row's column pairs in the normal matrix; :func:`_pair_cells`)."""
    size = x0.size
    products = weights[:, None, None] * values[:, :, None] * values[:, None, :]
    normal = np.bincount(cells.ravel(), products.ravel(), minlength=size * size)
    normal = normal.reshape(size, size) + np.diag(regular)
    rhs = np.bincount(
        columns.ravel(), (weights[:, None] * values * targets[:, None]).ravel(), minlength=size
    )
    return np.asarray(np.linalg.solve(normal, rhs + regular * x0))


def _pair_cells(columns: IntArray, size: int) -> IntArray:
    """Flat index in a ``size`` x ``size`` normal matrix of each row's column pairs, shape
    (rows, 4, 4)."""
    cells: IntArray = columns[:, :, None] * size + columns[:, None, :]
    return cells


def refine_pose(
    joints: FloatArray,
    key_joints: FloatArray,
    binding: LimbBinding,
    frame_points: FloatArray,
    frame_orientation: FloatArray,
    scale: float,
    *,
    iterations: int = 4,
    max_distance: float = 0.06,
    prior: float = 0.5,
    length_prior: float = 3.0,
    slide: float = 0.1,
    reverse: float = 1.0,
    min_pairs: int = 20,
    min_agreement: float = 0.7,
) -> FloatArray:
    """Fit the skeleton to the frame's silhouette, starting from the transferred joints.

    Parameters
    ----------
    joints : ndarray of shape (15, 2)
        The transferred joints (start and prior), pixels; NaN joints stay NaN and limbs that end
        in one are left out.
    key_joints : ndarray of shape (15, 2)
        The key frame's labelled joints (the binding's skeleton).
    binding : LimbBinding
        From :func:`bind_points` on the key frame.
    frame_points : ndarray of shape (m, 2)
    frame_orientation : ndarray of shape (m,)
        The frame's silhouette points and their edge (gradient) orientation, radians.
    scale : float
        The athlete's height, pixels.
    iterations : int
        ICP rounds; the pairing distance shrinks from ``max_distance`` to half of it.
    max_distance : float
        Farthest pairing of a key point with a frame point, share of ``scale``.
    prior : float
        Weight of the pull towards the transferred joints, as a count of point pairs per joint.
    length_prior : float
        Weight of the key frame's limb lengths, as a count of point pairs per limb.
    slide : float
        Weight of the point-to-point term beside the point-to-line one.
    reverse : float
        Weight of the pairs from frame points to their nearest model points.
    min_pairs : int
        Fewer pairs than this leave the joints as they came.
    min_agreement : float
        Points pair only where their edges run alike: the absolute cosine of the angle between
        their orientations at least this (0.7: within about 45 degrees).

    Returns
    -------
    ndarray of shape (15, 2)
    """
    start = np.asarray(joints, dtype=np.float64)
    known = np.all(np.isfinite(start), axis=1)
    if binding.z.size == 0 or frame_points.shape[0] < min_pairs or known.sum() < 2:
        return start.copy()
    live = known[binding.parent] & known[binding.child]
    if live.sum() < min_pairs:
        return start.copy()
    parent, child, z = binding.parent[live], binding.child[live], binding.z[live]
    bind_weight = binding.weight[live]
    key_angle = binding.orientation[live]
    key_axis = _as_complex(key_joints[child] - key_joints[parent])
    tree = cKDTree(frame_points)
    frame_normal = np.column_stack([np.cos(frame_orientation), np.sin(frame_orientation)])
    x0 = np.where(known[:, None], start, 0.0).ravel()
    x = x0.copy()
    # Every row of the problem touches four unknowns: x and y of a limb's two end joints. The
    # point parent + z (child - parent) has, in those four columns, the coefficients cx for its
    # x and cy for its y coordinate.
    columns = np.column_stack([2 * parent, 2 * parent + 1, 2 * child, 2 * child + 1])
    zr, zi = z.real, z.imag
    cx = np.column_stack([1.0 - zr, zi, zr, -zi])
    cy = np.column_stack([-zi, 1.0 - zr, zi, zr])
    limb_ok = known[_PARENT] & known[_CHILD] & np.isfinite(binding.lengths)
    limbs = np.flatnonzero(limb_ok)
    limb_columns = np.column_stack(
        [2 * _PARENT[limbs], 2 * _PARENT[limbs] + 1, 2 * _CHILD[limbs], 2 * _CHILD[limbs] + 1]
    )
    # Where each row's column pairs fall in the normal matrix, once for every point and limb.
    point_cells = _pair_cells(columns, 2 * N_JOINTS)
    limb_cells = _pair_cells(limb_columns, 2 * N_JOINTS)
    regular = np.repeat(np.where(known, prior, 1.0), 2)
    for step in range(iterations):
        current = x.reshape(N_JOINTS, 2)
        gathered = x[columns]
        moved = np.column_stack([(cx * gathered).sum(axis=1), (cy * gathered).sum(axis=1)])
        reach = max_distance * scale * (1.0 - 0.5 * step / max(iterations - 1, 1))
        distance, nearest = tree.query(moved, distance_upper_bound=reach)
        found = np.isfinite(distance)
        # Orientation: the key point's edge turns with its limb.
        axis = _as_complex(current[child] - current[parent])
        turn = np.angle(axis / np.where(np.abs(key_axis) > 1e-9, key_axis, 1.0))
        model_angle = key_angle + turn
        safe = np.where(found, nearest, 0)
        agree = np.abs(np.cos(model_angle - frame_orientation[safe]))
        found &= agree > min_agreement
        if found.sum() < min_pairs:
            break
        f = np.flatnonzero(found)
        target = frame_points[nearest[f]]
        normal = frame_normal[nearest[f]]
        w = bind_weight[f] * agree[f]
        forward = columns[f]
        cols = [forward, forward, forward]
        cells = [point_cells[f]] * 3
        values = [normal[:, :1] * cx[f] + normal[:, 1:] * cy[f], cx[f], cy[f]]
        targets = [(normal * target).sum(axis=1), target[:, 0], target[:, 1]]
        weights = [w, slide * w, slide * w]
        if reverse > 0:
            # Frame edges the model does not reach yet pull its nearest point out to them.
            back_distance, back_nearest = cKDTree(moved).query(
                frame_points, distance_upper_bound=reach
            )
            back_found = np.isfinite(back_distance)
            back_safe = np.where(back_found, back_nearest, 0)
            back_agree = np.abs(np.cos(model_angle[back_safe] - frame_orientation))
            back_found &= back_agree > min_agreement
            b = np.flatnonzero(back_found)
            m = back_nearest[b]
            bn = frame_normal[b]
            cols.append(columns[m])
            cells.append(point_cells[m])
            values.append(bn[:, :1] * cx[m] + bn[:, 1:] * cy[m])
            targets.append((bn * frame_points[b]).sum(axis=1))
            weights.append(reverse * bind_weight[m] * back_agree[b])
        if limbs.size:
            # Limb lengths: (child - parent) . u = length, u the limb's current direction.
            direction = current[_CHILD[limbs]] - current[_PARENT[limbs]]
            u = direction / np.maximum(np.hypot(*direction.T), 1e-9)[:, None]
            cols.append(limb_columns)
            cells.append(limb_cells)
            values.append(np.column_stack([-u[:, 0], -u[:, 1], u[:, 0], u[:, 1]]))
            targets.append(binding.lengths[limbs])
            weights.append(np.full(limbs.size, length_prior))
        x = _solve(
            np.concatenate(cols),
            np.concatenate(cells),
            np.concatenate(values),
            np.concatenate(targets),
            np.concatenate(weights),
            regular,
            x0,
        )
    refined = x.reshape(N_JOINTS, 2).copy()
    refined[~known] = np.nan
    return refined


def edge_support(
    joints: FloatArray,
    binding: LimbBinding,
    frame_points: FloatArray,
    scale: float,
    *,
    distance: float = 0.015,
) -> float:
    """How much of the frame's silhouette a fitted skeleton explains, in ``[0, 1]``.

    The share of the frame's edge points that have a point of the key frame's silhouette, moved
    with the fitted skeleton, within ``distance`` (share of ``scale``). A fit in the wrong pose
    leaves a limb's worth of the frame's edges unexplained.
    """
    pose = np.asarray(joints, dtype=np.float64)
    known = np.all(np.isfinite(pose), axis=1)
    live = known[binding.parent] & known[binding.child]
    if not live.any() or frame_points.shape[0] == 0:
        return 0.0
    start, end = _as_complex(pose[binding.parent[live]]), _as_complex(pose[binding.child[live]])
    moved = start + binding.z[live] * (end - start)
    model = np.column_stack([moved.real, moved.imag])
    gap, _ = cKDTree(model).query(frame_points, distance_upper_bound=distance * scale)
    return float(np.isfinite(gap).mean())
