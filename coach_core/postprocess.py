"""Making tracked joint trajectories complete and plausible (thesis 2.5-2.6, 4.5 in 2D).

Undecidable joints (NaN) and temporal outliers are filled by shape-preserving cubic
interpolation in time (2.6, "temporal constraint"); the interpolant is PCHIP rather than the
thesis's plain cubic spline, because a golf downswing is fast enough at 30 fps for a plain spline
to overshoot. Limb lengths are then bounded: a 2D projection can shorten a limb but never make it
longer than the limb is, and the left and right limbs of a pair are the same length; a limb
longer than that bound pulls its outer joint back along the limb (2.6, "last joint in a chain").
A joint hidden for long whose counterpart of the other side moved with it wherever both were
seen (the two hands on a grip, a racket or a bar) keeps its place beside that counterpart.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import PchipInterpolator
from scipy.signal import savgol_filter

from .errors import InvalidInputError
from .skeleton import JOINT_INDEX, LIMBS, N_JOINTS, SYMMETRIC_LIMBS

FloatArray = NDArray[np.float64]


def _run_lengths(mask: NDArray[np.bool_]) -> NDArray[np.intp]:
    """For every True element, the length of the run of True it belongs to; 0 elsewhere."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    out = np.zeros(mask.size, dtype=np.intp)
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        out[start:stop] = stop - start
    return out


def fill_gaps(joints: FloatArray, max_gap: int | None = None) -> FloatArray:
    """Fill NaN joint positions by PCHIP interpolation over time, per joint and coordinate.

    Parameters
    ----------
    joints : ndarray of shape (n_frames, n_joints, 2)
    max_gap : int, optional
        Longest run of missing frames to fill; longer runs stay NaN.

    Returns
    -------
    ndarray of the same shape. Leading and trailing gaps take the nearest known value.
    """
    out = np.array(joints, dtype=np.float64)
    if out.ndim != 3 or out.shape[2] != 2:
        raise InvalidInputError(
            f"joints must have shape (n_frames, n_joints, 2), got {out.shape}", field="joints"
        )
    n = out.shape[0]
    t = np.arange(n)
    for j in range(out.shape[1]):
        known = np.all(np.isfinite(out[:, j]), axis=1)
        if known.all() or known.sum() == 0:
            continue
        missing = ~known
        if known.sum() == 1:
            filled = np.repeat(out[known, j], n, axis=0)
        else:
            interp = PchipInterpolator(t[known], out[known, j], axis=0, extrapolate=False)
            filled = interp(t)
            first, last = np.flatnonzero(known)[[0, -1]]
            filled[:first] = out[first, j]
            filled[last + 1 :] = out[last, j]
        if max_gap is not None:
            filled[_run_lengths(missing) > max_gap] = np.nan
        out[missing, j] = filled[missing]
    return out


def _chain_order() -> list[tuple[int, int]]:
    """The limbs ordered so that every parent joint comes before its children."""
    placed = {JOINT_INDEX["pelvis"]}
    order: list[tuple[int, int]] = []
    pending = list(LIMBS)
    while pending:
        ready = [limb for limb in pending if limb[0] in placed]
        order.extend(ready)
        placed.update(child for _, child in ready)
        pending = [limb for limb in pending if limb not in ready]
    return order


_CHAIN = _chain_order()

#: Joints whose limb turns the next limb with it, so that the next limb's angle is taken
#: relative to theirs: the forearm's to the upper arm, the shin's to the thigh, the head's to
#: the spine. The short pieces across the shoulders and hips pass nothing on: a few pixels of
#: error swing their angle widely, and the whole arm or leg with it.
_CARRIES_TURN = frozenset(
    JOINT_INDEX[name] for name in ("neck", "right_elbow", "left_elbow", "right_knee", "left_knee")
)


def _wrap(angle: FloatArray) -> FloatArray:
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi)


def _unwrap_across_gaps(angle: FloatArray, t: FloatArray) -> FloatArray:
    """Unwrap angles sampled at increasing times ``t``: across a gap in the samples the turn is
    the one nearest to continuing the angular speed from before the gap, not the shortest."""
    out = np.array(angle, dtype=np.float64)
    for k in range(1, out.size):
        ahead = 0.0
        gap = t[k] - t[k - 1]
        if gap > 1 and k >= 2 and t[k - 1] - t[k - 2] == 1:
            ahead = (out[k - 1] - out[k - 2]) * gap
        out[k] = out[k - 1] + ahead + _wrap(np.asarray(out[k] - out[k - 1] - ahead))
    return out


def fill_gaps_kinematic(
    joints: FloatArray, max_turning_gap: int = 6, *, steady: float = 0.05, partner_seen: float = 0.8
) -> FloatArray:
    """Fill NaN joints along the skeleton's chains: limbs turn, they do not cut corners.

    The pelvis is filled in position (:func:`fill_gaps`). Every other missing joint is its
    parent plus its limb, interpolated in time as a turn and a length: PCHIP on the limb's angle
    (to the upper arm or thigh for a forearm or shin, to the spine for the head, in the image
    otherwise) and on the log of its length, over the frames where both its ends are known.
    At 30 fps a golfer's hands turn about half a radian a frame through impact, and
    interpolating their position would cut the arc's chord, up to a tenth of the body height
    inside it; the angle between forearm and upper arm changes far less. Across a gap the turn
    continues the angular speed before it (an arm that has turned 2.5 rad in a gap is not taken
    to have turned back 3.8). Joints of a limb never seen whole, and gaps longer than
    ``max_turning_gap`` frames (a limb hidden for a while, whose turn in between is anybody's
    guess), fall back to :func:`fill_gaps`, unless the joint moves with its counterpart
    (:func:`_beside_counterpart`, within ``steady`` body heights) and the counterpart is
    measured on at least the share ``partner_seen`` of the gap's frames.
    """
    x = np.array(joints, dtype=np.float64)
    if x.ndim != 3 or x.shape[1:] != (N_JOINTS, 2):
        raise InvalidInputError(
            f"joints must have shape (n_frames, {N_JOINTS}, 2), got {x.shape}", field="joints"
        )
    n = x.shape[0]
    known = np.all(np.isfinite(x), axis=2)

    def in_position(joint: int) -> FloatArray:
        return fill_gaps(x[:, [joint]])[:, 0]

    out = x.copy()
    pelvis = JOINT_INDEX["pelvis"]
    if not known[:, pelvis].all():
        out[:, pelvis] = in_position(pelvis)
    t = np.arange(n, dtype=np.float64)
    # Angle of the limbs that carry their turn on, every frame, once their joint is filled.
    heading: dict[int, FloatArray] = {}
    for parent, child in _CHAIN:
        missing = ~known[:, child]
        base = heading[parent] if parent in _CARRIES_TURN else np.zeros(n)
        both = known[:, parent] & known[:, child]
        if missing.any() and both.sum() < 2:
            out[missing, child] = in_position(child)[missing]
        elif missing.any():
            limb = x[both, child] - x[both, parent]
            seen = t[both]
            turn = _wrap(np.arctan2(limb[:, 1], limb[:, 0]) - base[both])
            turn = _unwrap_across_gaps(turn, seen)
            log_length = np.log(np.maximum(np.hypot(limb[:, 0], limb[:, 1]), 1e-6))
            inside = np.clip(t[missing], seen[0], seen[-1])
            a = PchipInterpolator(seen, turn)(inside) + base[missing]
            r = np.exp(PchipInterpolator(seen, log_length)(inside))
            out[missing, child] = out[missing, parent] + r[:, None] * np.column_stack(
                [np.cos(a), np.sin(a)]
            )
            long = missing & (_run_lengths(missing) > max_turning_gap)
            if long.any():
                out[long, child] = in_position(child)[long]
        if child in _CARRIES_TURN:
            limb = out[:, child] - out[:, parent]
            heading[child] = np.arctan2(limb[:, 1], limb[:, 0])
    _beside_counterpart(x, out, max_turning_gap, steady, partner_seen=partner_seen)
    return _place_never_seen(out)


def _beside_counterpart(
    x: FloatArray, out: FloatArray, max_gap: int, steady: float, *, partner_seen: float = 0.8
) -> None:
    """Long gaps of a joint filled beside its counterpart of the other side, in place.

    Holding a hidden joint where it was last seen (:func:`fill_gaps`) leaves it behind while
    the body moves: a lead wrist hidden behind the trail hand at address, filmed down the line,
    stays where the backswing first showed it, most of a forearm from the hands. Where the two
    wrists (or any pair) kept one offset wherever both were measured, its median deviation under
    ``steady`` body heights, the hidden joint is put at its counterpart plus that offset,
    interpolated in time between the gap's ends (held beyond them). The counterpart must be
    measured on most of the gap: on at least the share ``partner_seen`` of its frames (four
    frames in five by default).
    """
    known = np.all(np.isfinite(x), axis=2)
    framed = known.sum(axis=1) >= 2
    if not framed.any():
        return
    y = np.where(known[framed], x[framed, :, 1], np.nan)
    scale = float(np.median(np.nanmax(y, axis=1) - np.nanmin(y, axis=1)))
    t = np.arange(x.shape[0])
    for joint, partner in _COUNTERPART.items():
        long = ~known[:, joint] & (_run_lengths(~known[:, joint]) > max_gap)
        both = known[:, joint] & known[:, partner]
        if not long.any() or both.sum() < 3 or scale <= 0:
            continue
        offset = x[both, joint] - x[both, partner]
        deviation = np.linalg.norm(offset - np.median(offset, axis=0), axis=1)
        if float(np.median(deviation)) > steady * scale:
            continue
        gaps = np.flatnonzero(long)
        for gap in np.split(gaps, np.flatnonzero(np.diff(gaps) > 1) + 1):
            if known[gap, partner].mean() < partner_seen:
                continue
            between = np.column_stack([np.interp(gap, t[both], offset[:, c]) for c in (0, 1)])
            out[gap, joint] = out[gap, partner] + between


def _place_never_seen(joints: FloatArray) -> FloatArray:
    """Put a joint that no frame measured (hidden in every labelled key frame) on its
    counterpart of the other side, or else on its parent, so the trajectory is complete; the
    caller has it marked as filled, with confidence 0."""
    out = joints
    for joint in range(N_JOINTS):
        lost = ~np.all(np.isfinite(out[:, joint]), axis=1)
        if not lost.any():
            continue
        for stand_in in (_COUNTERPART.get(joint), _PARENT.get(joint)):
            if stand_in is not None:
                usable = lost & np.all(np.isfinite(out[:, stand_in]), axis=1)
                out[usable, joint] = out[usable, stand_in]
                lost &= ~usable
        if lost.any():
            # No counterpart or parent either: the frame's centre of what is known.
            seen = np.all(np.isfinite(out), axis=2)
            total = np.where(seen[:, :, None], out, 0.0).sum(axis=1)
            centre = total / np.maximum(seen.sum(axis=1), 1)[:, None]
            out[lost, joint] = centre[lost]
    return np.nan_to_num(out, nan=0.0)


_PARENT = {child: parent for parent, child in LIMBS}
_COUNTERPART = {
    JOINT_INDEX[f"{a}_{part}"]: JOINT_INDEX[f"{b}_{part}"]
    for part in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")
    for a, b in (("left", "right"), ("right", "left"))
}


def temporal_outliers(
    joints: FloatArray, scale: float, *, tolerance: float = 0.08, speed: float = 0.5
) -> NDArray[np.bool_]:
    """Joints that jump away from where their neighbours in time put them, (n_frames, n_joints).

    Each joint is predicted three ways from the frames around it: the midpoint of the previous
    and next positions, and straight-line continuations from the two frames before and from the
    two after. It misses when even the nearest of at least two predictions is farther than
    ``tolerance * scale`` plus ``speed`` times its neighbours' step per frame: the allowance for
    speed keeps the fast downswing of a golf swing, where the hands cover a fifth of the body in
    one 30 fps frame and turn sharply, from passing for a jump. The worst miss among its
    neighbours is taken out first and the rest judged again without it, so a jump does not
    drag the frames beside it along.
    """
    x = np.array(joints, dtype=np.float64)
    n = x.shape[0]
    found = np.zeros(x.shape[:2], dtype=bool)
    gap = np.full((2, *x.shape[1:]), np.nan)
    for _ in range(n):
        padded = np.concatenate([gap, x, gap])
        before2, before1 = padded[:n], padded[1 : n + 1]
        after1, after2 = padded[3 : n + 3], padded[4:]
        predictions = (0.5 * (before1 + after1), 2.0 * before1 - before2, 2.0 * after1 - after2)
        deviation = np.stack([np.hypot(*(x - p).transpose(2, 0, 1)) for p in predictions])
        judged = np.isfinite(deviation).sum(axis=0) >= 2
        nearest = np.where(np.isnan(deviation), np.inf, deviation).min(axis=0)
        step = np.nan_to_num(0.5 * np.hypot(*(after1 - before1).transpose(2, 0, 1)), nan=0.0)
        miss = np.where(judged, nearest / (tolerance * scale + speed * step), 0.0)
        neighbours = np.pad(miss, ((1, 1), (0, 0)))
        worst = (miss > 1.0) & (miss >= neighbours[:-2]) & (miss >= neighbours[2:])
        if not worst.any():
            break
        found |= worst
        x[worst] = np.nan
    return found


def limb_length_bounds(
    joints: FloatArray, weights: FloatArray, percentile: float = 90.0, *, confident: float = 0.5
) -> FloatArray:
    """Upper bound on each limb's projected length, shape (n_limbs,).

    The ``percentile`` of the observed lengths, over frames where both ends are confident
    (``weights`` above ``confident``), made equal across left/right pairs (the larger of the
    two).
    """
    bounds = np.zeros(len(LIMBS))
    for i, (a, b) in enumerate(LIMBS):
        length = np.hypot(*(joints[:, b] - joints[:, a]).T)
        good = (weights[:, a] > confident) & (weights[:, b] > confident) & np.isfinite(length)
        sample = length[good] if good.sum() >= 3 else length[np.isfinite(length)]
        bounds[i] = np.percentile(sample, percentile) if sample.size else np.inf
    for right, left in SYMMETRIC_LIMBS:
        bounds[right] = bounds[left] = max(bounds[right], bounds[left])
    return bounds


def enforce_limb_lengths(joints: FloatArray, bounds: FloatArray, slack: float = 1.1) -> FloatArray:
    """Pull each limb's outer joint back along the limb where it exceeds ``slack * bound``."""
    out = joints.copy()
    for i, (a, b) in enumerate(LIMBS):
        vec = out[:, b] - out[:, a]
        length = np.hypot(vec[:, 0], vec[:, 1])
        limit = slack * bounds[i]
        long = np.isfinite(length) & (length > limit) & (length > 0)
        out[long, b] = out[long, a] + vec[long] * (limit / length[long])[:, None]
    return out


def refine_trajectories(
    joints: FloatArray,
    confidence: FloatArray,
    scale: float,
    *,
    min_confidence: float = 0.15,
    outlier_tolerance: float = 0.08,
    smooth_window: int = 5,
    limb_slack: float = 1.1,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Turn raw per-frame transfers into complete, plausible trajectories.

    Parameters
    ----------
    joints : ndarray of shape (n_frames, 15, 2)
        Raw transferred joints, NaN where undecidable.
    confidence : ndarray of shape (n_frames, 15)
    scale : float
        The athlete's height, pixels.
    min_confidence : float
        Joints under it are treated as undecidable and filled.
    smooth_window : int
        Savitzky-Golay window (odd, order 2); 1 disables smoothing.

    Returns
    -------
    joints : ndarray of shape (n_frames, 15, 2)
    filled : ndarray of shape (n_frames, 15), bool
        True where the position was interpolated rather than measured.
    """
    raw = np.array(joints, dtype=np.float64)
    undecidable = ~np.all(np.isfinite(raw), axis=2) | (confidence < min_confidence)
    raw[undecidable] = np.nan
    filled = undecidable.copy()
    first = fill_gaps_kinematic(raw)
    if raw.shape[0] >= 5:
        outliers = temporal_outliers(first, scale, tolerance=outlier_tolerance)
        outliers &= ~undecidable
        raw[outliers] = np.nan
        filled |= outliers
        first = fill_gaps_kinematic(raw)
    weights = np.where(filled, 0.0, confidence)
    bounds = limb_length_bounds(first, weights)
    out = enforce_limb_lengths(first, bounds, limb_slack)
    if smooth_window > 2 and out.shape[0] > smooth_window:
        out = savgol_filter(out, smooth_window, 2, axis=0, mode="interp")
    return out, filled
