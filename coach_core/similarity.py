"""Comparing motions (thesis 6.1, 5.5): similarity-invariant distances, dissimilarity matrices,
rank inconsistency, classical MDS, the qualitative order-type distance, and comparing a trial
with a set of references ("what was different", 7.3).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .body import check_joints
from .errors import InvalidInputError
from .pace import align
from .skeleton import JOINT_NAMES

FloatArray = NDArray[np.float64]


def _points(x: FloatArray, name: str) -> FloatArray:
    array = np.asarray(x, dtype=np.float64)
    if array.ndim < 2 or array.shape[-1] != 2:
        raise InvalidInputError(f"{name} must have shape (..., 2), got {array.shape}", field=name)
    flat = array.reshape(-1, 2)
    if flat.shape[0] < 2 or not np.all(np.isfinite(flat)):
        raise InvalidInputError(f"{name} needs at least 2 finite points", field=name)
    return flat


def _normalised(points: FloatArray) -> FloatArray:
    centred = points - points.mean(axis=0)
    size = np.sqrt((centred**2).sum() / len(centred))
    if size <= 0:
        raise InvalidInputError("a point set of zero size cannot be compared", field="points")
    return np.asarray(centred / size)


def similarity_fit(a: FloatArray, b: FloatArray) -> tuple[float, FloatArray, FloatArray]:
    """The similarity transform S (scale, rotation, translation) minimising ||a - S(b)||^2.

    ``a`` and ``b`` are corresponding point sets of shape (n, 2). Returns ``(scale, rotation,
    translation)`` with ``S(p) = scale * rotation @ p + translation`` (a proper rotation).
    """
    mean_a, mean_b = a.mean(axis=0), b.mean(axis=0)
    ca, cb = a - mean_a, b - mean_b
    u, sigma, vt = np.linalg.svd(ca.T @ cb)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    fix = np.diag([1.0, d])
    rotation = u @ fix @ vt
    variance_b = (cb**2).sum()
    scale = float((sigma * np.diag(fix)).sum() / variance_b) if variance_b > 0 else 0.0
    translation = mean_a - scale * rotation @ mean_b
    return scale, rotation, translation


def pose_dissimilarity(a: FloatArray, b: FloatArray) -> float:
    """Eq. 6.1 for two corresponding point sets (a pose, or a whole aligned motion).

    ``min_S ||A - S B||^2`` over similarity transforms S, with A and B first brought to zero
    mean and unit RMS size, so that the measure is symmetric and invariant to translation,
    rotation and scale of either argument. 0 for equal shapes; at most 1.
    """
    pa, pb = _normalised(_points(a, "a")), _normalised(_points(b, "b"))
    if pa.shape != pb.shape:
        raise InvalidInputError(f"a and b differ in size: {pa.shape} vs {pb.shape}", field="b")
    scale, rotation, translation = similarity_fit(pa, pb)
    residual = pa - (scale * pb @ rotation.T + translation)
    return float((residual**2).sum() / len(pa))


def likeness(distance: float, measure: str = "procrustes") -> float:
    """A distance on a scale a coach can read: 100 for the same shape, 0 at the farthest.

    Eq. 6.1 is the mean squared residual of two shapes of unit RMS size (at most 1): its root
    is the joints' typical miss as a share of the pose's size, and the likeness is 100 less
    that share in percent (85: the joints lie 15% of the pose's size from the reference's, root
    mean square). The order-type distance is a share already (of point triples in another
    order): 100 (1 - d).
    """
    d = min(max(float(distance), 0.0), 1.0)
    return 100.0 * (1.0 - (np.sqrt(d) if measure == "procrustes" else d))


def motion_dissimilarity(
    a: FloatArray, b: FloatArray, *, aligned: bool = False
) -> tuple[float, NDArray[np.intp]]:
    """Eq. 6.1 for two motions, after temporal alignment.

    Parameters
    ----------
    a, b : ndarray of shape (n_frames, 15, 2)
    aligned : bool
        True if frame i of ``a`` corresponds to frame i of ``b`` already (equal lengths);
        otherwise they are aligned by DTW of their normalised poses.

    Returns
    -------
    distance : float
        One similarity transform for the whole motion, as eq. 6.1 treats a motion as one set.
    pairs : ndarray of shape (k, 2)
        The frame pairs compared.
    """
    ja, jb = check_joints(a, "a", 2), check_joints(b, "b", 2)
    if aligned:
        if ja.shape != jb.shape:
            raise InvalidInputError("aligned motions must have equal lengths", field="b")
        pairs = np.column_stack([np.arange(len(ja)), np.arange(len(jb))])
    else:
        pairs = align(ja, jb).path
    return pose_dissimilarity(ja[pairs[:, 0]], jb[pairs[:, 1]]), pairs


def dissimilarity_matrix(
    items: Sequence[FloatArray], measure: Callable[[FloatArray, FloatArray], float]
) -> FloatArray:
    """The zero-diagonal symmetric matrix ``A(i, j) = d(X_i, X_j)`` of thesis 6.1."""
    n = len(items)
    matrix = np.zeros((n, n))
    for i, k in itertools.combinations(range(n), 2):
        matrix[i, k] = matrix[k, i] = measure(items[i], items[k])
    return matrix


def rank_inconsistency(a: FloatArray, b: FloatArray) -> float:
    """Share of inconsequent distance pairs between two dissimilarity matrices (eq. 6.2).

    Distances (i, j) and (k, l), i < j, k < l, are inconsequent when
    ``(A(i,j) - A(k,l)) (B(i,j) - B(k,l)) < 0``. The thesis's worked 3x3 example gives 2/3.
    """
    ma, mb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if ma.ndim != 2 or ma.shape[0] != ma.shape[1] or ma.shape != mb.shape:
        raise InvalidInputError(
            f"a and b must be square matrices of one size, got {ma.shape} and {mb.shape}",
            field="b",
        )
    if ma.shape[0] < 3:
        raise InvalidInputError("rank inconsistency needs at least 3 items", field="a")
    upper = np.triu_indices(ma.shape[0], 1)
    da = ma[upper][:, None] - ma[upper][None, :]
    db = mb[upper][:, None] - mb[upper][None, :]
    pairs = np.triu_indices(len(upper[0]), 1)
    return float(np.mean((da * db)[pairs] < 0))


def classical_mds(distances: FloatArray, n_components: int = 2) -> FloatArray:
    """Classical (Torgerson) MDS: points whose Euclidean distances best fit ``distances``.

    Parameters
    ----------
    distances : ndarray of shape (n, n)
        Symmetric, zero diagonal. (Eq. 6.1 is a squared distance: pass its square root.)

    Returns
    -------
    ndarray of shape (n, n_components)
        Centred coordinates, axes ordered by explained variance.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise InvalidInputError(f"distances must be square, got {d.shape}", field="distances")
    if not np.allclose(d, d.T, atol=1e-9 * max(1.0, float(np.abs(d).max(initial=0.0)))):
        raise InvalidInputError("distances must be symmetric", field="distances")
    n = d.shape[0]
    centring = np.eye(n) - np.full((n, n), 1.0 / n)
    gram = -0.5 * centring @ (d**2) @ centring
    values, vectors = np.linalg.eigh(gram)
    order = np.argsort(values)[::-1][:n_components]
    return np.asarray(vectors[:, order] * np.sqrt(np.maximum(values[order], 0.0)))


# --- the qualitative measure (5.5) ---------------------------------------------------------

_TRIPLES = np.asarray(list(itertools.combinations(range(len(JOINT_NAMES)), 3)), dtype=np.intp)


def order_type(points: FloatArray) -> NDArray[np.int8]:
    """The order type of a 2D point set: the orientation sign of every point triple (eq. 5.6).

    In 2D a triple plays the part the thesis's quadruples play in 3D: the sign of
    ``det [[p1, p2, p3], [1, 1, 1]]`` tells on which side of the line p1 p2 the point p3 lies.

    Parameters
    ----------
    points : ndarray of shape (n, 2), or (15, 2) for a pose

    Returns
    -------
    ndarray of shape (C(n, 3),) with values in {-1, 0, 1}
    """
    p = _points(points, "points")
    triples = (
        _TRIPLES
        if len(p) == len(JOINT_NAMES)
        else np.asarray(list(itertools.combinations(range(len(p)), 3)), dtype=np.intp)
    )
    a, b, c = p[triples[:, 0]], p[triples[:, 1]], p[triples[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    return np.sign(cross).astype(np.int8)


def order_type_distance(x: FloatArray, y: FloatArray) -> float:
    """Eq. 5.7: the Hamming-type distance ``sum |C_X[i] - C_Y[i]|`` of two order types."""
    cx, cy = order_type(x), order_type(y)
    if cx.shape != cy.shape:
        raise InvalidInputError("x and y must have the same number of points", field="y")
    return float(np.abs(cx.astype(np.int16) - cy.astype(np.int16)).sum())


def characteristic_triples(training: Sequence[FloatArray]) -> NDArray[np.intp]:
    """Indices of the triples with the same (non-zero) order type in every training shape."""
    if len(training) == 0:
        raise InvalidInputError("training is empty", field="training")
    types = np.stack([order_type(t) for t in training])
    same = np.all(types == types[0], axis=0) & (types[0] != 0)
    return np.flatnonzero(same)


def qualitative_cost(x: FloatArray, training: Sequence[FloatArray]) -> float:
    """Eq. 5.8: disagreement of ``x`` with the training shapes on their characteristic triples."""
    keep = characteristic_triples(training)
    reference = order_type(training[0])[keep].astype(np.int16)
    return float(np.abs(order_type(x)[keep].astype(np.int16) - reference).sum())


def qualitative_motion_distance(a: FloatArray, b: FloatArray) -> float:
    """Eq. 5.7 averaged over the DTW-aligned frame pairs of two motions (n_frames, 15, 2)."""
    ja, jb = check_joints(a, "a", 2), check_joints(b, "b", 2)
    pairs = align(ja, jb).path
    return float(np.mean([order_type_distance(ja[i], jb[k]) for i, k in pairs]))


# --- comparing a trial with references ------------------------------------------------------


@dataclass(frozen=True)
class Difference:
    """Where a trial differs from a reference: shares of the aligned squared residual."""

    joints: dict[str, float]
    phases: dict[str, float]


@dataclass(frozen=True)
class Comparison:
    """A trial against a set of references.

    Attributes
    ----------
    measure : str
    ranking : list of (reference name, distance), nearest first
    rank : int
        Where the trial falls among the nearest reference's own neighbours: 1 when it is closer
        to that reference than any other reference is.
    difference : Difference
        Against the nearest reference.
    """

    measure: str
    ranking: list[tuple[str, float]]
    rank: int
    difference: Difference


def explain_difference(
    trial: FloatArray,
    reference: FloatArray,
    phases: Mapping[str, tuple[float, float]] | None = None,
    *,
    pairs: NDArray[np.intp] | None = None,
) -> Difference:
    """Which joints and phases contribute most to the eq. 6.1 distance of two motions.

    The motions are aligned in time (DTW) and in space (one similarity transform, eq. 6.1);
    the squared residual is split by joint and, given ``phases`` as trial-frame intervals
    (e.g. {"backswing": (address, top)}), by phase. ``pairs``, the DTW path of the two motions,
    is computed when not given.
    """
    ja, jb = check_joints(trial, "trial", 2), check_joints(reference, "reference", 2)
    if pairs is None:
        pairs = align(ja, jb).path
    pa = ja[pairs[:, 0]].reshape(-1, 2)
    pb = jb[pairs[:, 1]].reshape(-1, 2)
    mean_a = pa.mean(axis=0)
    size_a = np.sqrt(((pa - mean_a) ** 2).sum() / len(pa))
    na = (pa - mean_a) / size_a
    mean_b = pb.mean(axis=0)
    nb = (pb - mean_b) / np.sqrt(((pb - mean_b) ** 2).sum() / len(pb))
    scale, rotation, translation = similarity_fit(na, nb)
    residual = ((na - (scale * nb @ rotation.T + translation)) ** 2).sum(axis=1)
    residual = residual.reshape(len(pairs), len(JOINT_NAMES))
    total = max(float(residual.sum()), 1e-300)
    joints = {n: float(residual[:, i].sum() / total) for i, n in enumerate(JOINT_NAMES)}
    by_phase: dict[str, float] = {}
    for name, (start, stop) in (phases or {}).items():
        inside = (pairs[:, 0] >= start) & (pairs[:, 0] < stop)
        by_phase[name] = float(residual[inside].sum() / total)
    ordered = dict(sorted(joints.items(), key=lambda kv: -kv[1]))
    return Difference(ordered, by_phase)


def compare_to_references(
    trial: FloatArray,
    references: Mapping[str, FloatArray],
    *,
    measure: str = "procrustes",
    phases: Mapping[str, tuple[float, float]] | None = None,
    explain: bool = True,
) -> Comparison:
    """Rank references by their distance to a trial and say what differed from the nearest.

    Parameters
    ----------
    trial : ndarray of shape (n_frames, 15, 2), or (15, 2) for a single pose
    references : mapping of name to joints of the same kind as ``trial``
    measure : {"procrustes", "order-type"}
        Eq. 6.1 after temporal alignment, or the qualitative distance of eq. 5.7.
    phases : mapping of phase name to (start, stop) trial frames, optional
    explain : bool
        Say what differed from the nearest reference; False leaves ``difference`` empty for a
        caller that explains with an alignment it already has.
    """
    if not references:
        raise InvalidInputError("references is empty", field="references")
    if measure not in ("procrustes", "order-type"):
        raise InvalidInputError(
            f"measure must be 'procrustes' or 'order-type', got {measure!r}", field="measure"
        )
    single_pose = np.asarray(trial).ndim == 2

    def distance(x: FloatArray, y: FloatArray) -> float:
        if single_pose:
            return (
                pose_dissimilarity(x, y) if measure == "procrustes" else order_type_distance(x, y)
            )
        if measure == "procrustes":
            return motion_dissimilarity(x, y)[0]
        return qualitative_motion_distance(x, y)

    names = list(references)
    to_trial = {name: distance(trial, references[name]) for name in names}
    ranking = sorted(to_trial.items(), key=lambda kv: kv[1])
    nearest = ranking[0][0]
    others = [distance(references[nearest], references[n]) for n in names if n != nearest]
    rank = 1 + sum(d < ranking[0][1] for d in others)
    if not explain:
        difference = Difference({}, {})
    elif single_pose:
        t = np.asarray(trial, dtype=np.float64)[None]
        r = np.asarray(references[nearest], dtype=np.float64)[None]
        difference = explain_difference(np.repeat(t, 2, 0), np.repeat(r, 2, 0))
    else:
        difference = explain_difference(trial, references[nearest], phases)
    return Comparison(measure, ranking, rank, difference)


# --- many references at once --------------------------------------------------------------


def shape_vector(points: FloatArray) -> NDArray[np.complex128]:
    """A point set as a centred, unit-norm complex vector (x + iy per point).

    For such vectors a and b, eq. 6.1 with both sets at unit size is ``1 - |<a, b>|^2``: the
    best rotation and scale of b onto a are the phase and modulus of their inner product. This
    turns comparing one shape with many into one complex matrix-vector product.
    """
    p = _points(points, "points")
    z = p[:, 0] + 1j * p[:, 1]
    z = z - z.mean()
    norm = np.linalg.norm(z)
    if norm <= 0:
        raise InvalidInputError("a point set of zero size cannot be compared", field="points")
    return np.asarray(z / norm)


def bank_dissimilarities(query: FloatArray, bank: NDArray[np.complex128]) -> FloatArray:
    """Eq. 6.1 between one point set and every row of a bank of shape vectors.

    Parameters
    ----------
    query : ndarray of shape (n, 2) (or (..., 2), flattened)
    bank : ndarray of shape (m, n), complex
        Rows made by :func:`shape_vector`.

    Returns
    -------
    ndarray of shape (m,)
        The same values as :func:`pose_dissimilarity` gives pair by pair.
    """
    q = shape_vector(query)
    b = np.asarray(bank)
    if b.ndim != 2 or b.shape[1] != q.size:
        raise InvalidInputError(f"bank must have shape (m, {q.size}), got {b.shape}", field="bank")
    return vector_dissimilarities(q, b)


def vector_dissimilarities(
    vector: NDArray[np.complex128], bank: NDArray[np.complex128]
) -> FloatArray:
    """Eq. 6.1 in complex form, ``1 - |<b, v>|^2``, between one shape vector and every row of
    ``bank`` (both made by :func:`shape_vector`, shapes assumed to agree).

    ``|<b, v>|`` is taken as ``|b . conj(v)|``, the same number: conjugating the one vector
    rather than the whole bank spares a copy of it (under a third of the time over 100,000
    stored motions)."""
    return np.asarray(np.clip(1.0 - np.abs(bank @ vector.conj()) ** 2, 0.0, None))


def motion_signature(
    joints: FloatArray, marks: Sequence[float], samples: Sequence[int] = (8, 4, 4)
) -> FloatArray:
    """A motion resampled phase by phase, so that motions of any tempo line up pose for pose.

    Parameters
    ----------
    joints : ndarray of shape (n_frames, 15, 2)
    marks : sequence of float
        Sub-frame event times bounding the phases, ascending (for golf: address, top, impact,
        finish).
    samples : sequence of int
        Evenly spaced samples per phase (``len(marks) - 1`` entries); the last mark is added.

    Returns
    -------
    ndarray of shape (sum(samples) + 1, 15, 2)
    """
    j = check_joints(joints, "joints", 2)
    m = [float(v) for v in marks]
    if len(m) != len(samples) + 1 or any(b <= a for a, b in itertools.pairwise(m)):
        raise InvalidInputError(
            f"marks must be {len(samples) + 1} ascending times, got {m}", field="marks"
        )
    times = [
        np.linspace(a, b, k, endpoint=False)
        for (a, b), k in zip(itertools.pairwise(m), samples, strict=True)
    ]
    t = np.concatenate([*times, [m[-1]]])
    frames = np.arange(j.shape[0], dtype=np.float64)
    out = np.empty((t.size, j.shape[1], 2))
    for joint in range(j.shape[1]):
        for axis in range(2):
            out[:, joint, axis] = np.interp(t, frames, j[:, joint, axis])
    return out
