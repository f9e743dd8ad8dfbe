"""Key frames of a reference clip (thesis 4.2): the set K, the association map A and strength a."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .shape_matching import MatchWeights, SilhouetteDescriptor, match_silhouettes

IntArray = NDArray[np.intp]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class KeyFrameSet:
    """The key-frame proposal for one clip.

    Attributes
    ----------
    indices : ndarray of shape (n_keyframes,)
        Frame indices K, ascending.
    association : ndarray of shape (n_frames,)
        A(i): the frame index of the most similar key frame, or -1 when frame i is not in W_K.
    strength : ndarray of shape (n_frames,)
        a(i) of 4.2: 0 well represented (in W_K), 1 within 3 frames of a represented frame,
        2 otherwise.
    distance : ndarray of shape (n_frames,)
        d(S_i, S_A(i)) by eq. 7.2 (the distance to the nearest key frame, even when A(i) = -1).
    gamma : float
        The similarity threshold used.
    """

    indices: IntArray
    association: IntArray
    strength: IntArray
    distance: FloatArray
    gamma: float


def association_strength(in_w: NDArray[np.bool_], window: int = 4) -> IntArray:
    """a(i) of 4.2 from the membership of each frame in W_K.

    0 where ``in_w``; 1 where some frame j in W_K has ``|i - j| < window``; 2 otherwise.
    """
    n = in_w.size
    strength = np.full(n, 2, dtype=np.intp)
    members = np.flatnonzero(in_w)
    if members.size:
        nearest = np.searchsorted(members, np.arange(n))
        left = members[np.clip(nearest - 1, 0, members.size - 1)]
        right = members[np.clip(nearest, 0, members.size - 1)]
        gap = np.minimum(np.abs(np.arange(n) - left), np.abs(np.arange(n) - right))
        strength[gap < window] = 1
    strength[in_w] = 0
    return strength


class _Distances:
    """Detailed silhouette distances of a clip's frames to key frames, each pair computed once.

    The threshold rule scans the clip, a scan that ends short of the clip is repeated with a
    wider γ, and the association compares every frame again: they ask for many of the same
    pairs (a frame and the key frames its coarse descriptor shortlists), which the detailed
    match is the cost of."""

    def __init__(
        self, descriptors: Sequence[SilhouetteDescriptor], threshold: float,
        weights: MatchWeights, alpha_offset: float,
    ) -> None:  # fmt: skip
        self.descriptors = descriptors
        self.threshold, self.weights, self.alpha_offset = threshold, weights, alpha_offset
        self.known: dict[tuple[int, int], float] = {}
        self._coarse: tuple[tuple[int, ...], FloatArray] | None = None

    def __call__(self, frame: int, key: int) -> float:
        pair = (frame, key)
        if pair not in self.known:
            self.known[pair] = match_silhouettes(
                self.descriptors[frame], self.descriptors[key], threshold=self.threshold,
                weights=self.weights, alpha_offset=self.alpha_offset,
            ).distance  # fmt: skip
        return self.known[pair]

    def shortlisted(self, frame: int, keys: Sequence[int], shortlist: int) -> list[int]:
        """Positions in ``keys`` of the ``shortlist`` key frames closest to ``frame`` by the
        coarse descriptor, closest first."""
        # The same key frames for many frames in a row (all of the association's): stacked once.
        chosen = tuple(keys)
        if self._coarse is None or self._coarse[0] != chosen:
            self._coarse = (chosen, np.stack([self.descriptors[k].coarse for k in chosen]))
        coarse = self._coarse[1]
        prefilter = np.linalg.norm(coarse - self.descriptors[frame].coarse, axis=1)
        return [int(p) for p in np.argsort(prefilter, kind="stable")[:shortlist]]

    def nearest(self, frame: int, keys: Sequence[int], shortlist: int) -> tuple[int, float]:
        """Position in ``keys`` of the key frame nearest ``frame`` among the ``shortlist``
        closest by the coarse descriptor, and its distance."""
        best, best_d = -1, float("inf")
        for position in self.shortlisted(frame, keys, shortlist):
            d = self(frame, keys[position])
            if d < best_d:
                best, best_d = position, d
        return best, best_d

    def within(self, frame: int, keys: Sequence[int], shortlist: int, gamma: float) -> bool:
        """Whether a key frame of the shortlist (as :meth:`nearest`) lies within ``gamma`` of
        ``frame``: the pairs already compared first, then the others closest first, stopping
        at the first that does (the scan needs no more than that)."""
        candidates = [keys[p] for p in self.shortlisted(frame, keys, shortlist)]
        known = [k for k in candidates if (frame, k) in self.known]
        unknown = [k for k in candidates if (frame, k) not in self.known]
        return any(self(frame, k) <= gamma for k in known + unknown)


def cover_keyframes(
    coarse: FloatArray,
    budget: int,
    *,
    time_weight: float = 0.5,
    first: int = 0,
) -> list[int]:
    """Choose ``budget`` frames that cover a clip's poses: greedy k-centre (farthest point).

    The thesis's rule (eq. 4.1) fixes the threshold γ and lets the number of key frames follow;
    a coach has a budget instead. For a fixed number of key frames, the threshold that covers
    every frame is smallest when each new key frame is the frame farthest from all chosen so far
    (within twice the optimum; Gonzalez's k-centre bound), so that is how they are picked. Starting
    from the clip's first usable frame (the address), the extreme poses come next: the top, the
    finish, then the downswing, where the pose changes fastest.

    Parameters
    ----------
    coarse : ndarray of shape (n_frames, n_features)
        Each usable frame's coarse silhouette descriptor (unit vectors).
    budget : int
        Number of frames to choose (all of them when there are fewer).
    time_weight : float
        Distance added per clip length of separation in time: a downswing frame that looks like a
        backswing frame (the impact and the address) still carries other joint positions.
    first : int
        Row of ``coarse`` chosen first.

    Returns
    -------
    list of int
        Rows of ``coarse``, ascending.
    """
    n = coarse.shape[0]
    if n == 0 or budget < 1:
        return []
    times = np.arange(n, dtype=np.float64) / max(n - 1, 1)
    chosen = [first]
    nearest = np.full(n, np.inf)
    while len(chosen) < min(budget, n):
        newest = chosen[-1]
        distance = np.linalg.norm(coarse - coarse[newest], axis=1)
        distance += time_weight * np.abs(times - times[newest])
        nearest = np.minimum(nearest, distance)
        nearest[chosen] = -1.0
        chosen.append(int(np.argmax(nearest)))
    return sorted(chosen)


@dataclass(frozen=True)
class KeyFrameOptions:
    """How :func:`propose_keyframes` chooses key frames; the fields are its keyword
    parameters, documented there, with the same defaults. Passed down whole by
    :func:`coach_core.reference.build_reference` and ``build_reference_video``
    (``keyframe_options=``)."""

    budget: int | None = None
    gamma: float | None = None
    gamma_factor: float = 2.0
    max_keyframes: int = 40
    time_weight: float = 0.5
    shortlist: int = 4
    threshold: float = 0.45
    weights: MatchWeights = MatchWeights()
    min_quality: float = 0.2
    alpha_offset: float = 0.0

    def propose(self, descriptors: Sequence[SilhouetteDescriptor]) -> KeyFrameSet:
        """The key frames of ``descriptors`` chosen with these options."""
        chosen = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return propose_keyframes(descriptors, **chosen)


def propose_keyframes(
    descriptors: Sequence[SilhouetteDescriptor],
    *,
    budget: int | None = None,
    gamma: float | None = None,
    gamma_factor: float = 2.0,
    max_keyframes: int = 40,
    time_weight: float = 0.5,
    shortlist: int = 4,
    threshold: float = 0.45,
    weights: MatchWeights = MatchWeights(),
    min_quality: float = 0.2,
    alpha_offset: float = 0.0,
) -> KeyFrameSet:
    """Propose key frames for a reference clip and associate every frame with one.

    By default the thesis's rule (eq. 4.1): scanning the clip in time order, a frame becomes a
    key frame when no key frame chosen so far is within γ of it. With ``budget``, exactly that
    many frames that cover the clip's poses best (:func:`cover_keyframes`) instead, γ then being
    the largest distance of a frame to its key frame (every frame represented). A budget is
    fewer frames to label, at a cost in accuracy between them that ``bench/labelling_effort.py``
    measures. Frames with a silhouette quality under ``min_quality`` never become key frames,
    nor frames of another scene (:attr:`coach_core.silhouettes.Silhouette.scene`: a cut, a
    fade, a phone's screen) where some frames show the background's.

    Parameters
    ----------
    descriptors : sequence of SilhouetteDescriptor
        One per frame of the reference clip.
    budget : int, optional
        Number of key frames to choose by covering, in place of the threshold rule.
    gamma : float, optional
        Similarity threshold γ of eq. 4.1. By default ``gamma_factor`` times the median distance
        between consecutive frames, so that γ follows the clip's own frame-to-frame change.
    max_keyframes : int
        Upper bound on |K| by the threshold rule. With an automatic γ, a clip that would need
        more gets a γ widened until |K| fits; with ``gamma`` given, frames beyond the bound that
        are farther than γ stay out of W_K.
    time_weight : float
        See :func:`cover_keyframes`.
    shortlist : int
        Key frames kept by the coarse prefilter for the detailed comparison.
    threshold : float
        Point-match cost threshold t of the greedy matching (7.1).
    """
    n = len(descriptors)
    if n == 0:
        raise InvalidInputError("descriptors is empty: the clip has no frame", field="descriptors")
    if max_keyframes < 1:
        raise InvalidInputError("max_keyframes must be at least 1", field="max_keyframes")
    if budget is not None and budget < 1:
        raise InvalidInputError(f"budget must be at least 1, got {budget}", field="budget")
    if gamma is not None and gamma <= 0:
        raise InvalidInputError(f"gamma must be positive, got {gamma}", field="gamma")
    usable = [
        i for i, d in enumerate(descriptors)
        if d.silhouette.quality * d.silhouette.scene >= min_quality
    ] or [
        # No frame at all shows the background's scene (a wrong plate, a camera that pans all
        # along): then the rule has nothing to tell apart, and quality alone decides.
        i for i, d in enumerate(descriptors) if d.silhouette.quality >= min_quality
    ]  # fmt: skip
    if not usable:
        raise InvalidInputError(
            f"no frame has a silhouette of quality >= {min_quality}: is the athlete in view and "
            "the background right?",
            field="descriptors",
        )
    if budget is not None:
        coarse = np.stack([descriptors[i].coarse for i in usable])
        keys = [usable[r] for r in cover_keyframes(coarse, budget, time_weight=time_weight)]
        return associate(descriptors, keys, None, shortlist=shortlist, threshold=threshold,
                         weights=weights, alpha_offset=alpha_offset)  # fmt: skip
    automatic = gamma is None
    pairs = _Distances(descriptors, threshold, weights, alpha_offset)
    if gamma is None:
        steps = [pairs(a, b) for a, b in itertools.pairwise(usable)]
        finite = np.asarray([s for s in steps if np.isfinite(s)])
        gamma = max(gamma_factor * float(np.median(finite)) if finite.size else 1.0, 1e-6)

    def scan(threshold_gamma: float) -> tuple[list[int], bool]:
        return scan_keyframes(descriptors, usable, threshold_gamma, max_keyframes, shortlist,
                              threshold, weights, alpha_offset, distances=pairs)  # fmt: skip

    keys, complete = scan(gamma)
    # With the threshold chosen automatically, a clip that needs more key frames than allowed
    # gets a wider threshold rather than key frames that stop short of its end.
    for _ in range(12):
        if complete or not automatic:
            break
        gamma *= 1.25
        keys, complete = scan(gamma)
    return associate(descriptors, keys, gamma, shortlist=shortlist, threshold=threshold,
                     weights=weights, alpha_offset=alpha_offset, distances=pairs)  # fmt: skip


def scan_keyframes(
    descriptors: Sequence[SilhouetteDescriptor],
    usable: Sequence[int],
    gamma: float,
    max_keyframes: int,
    shortlist: int = 4,
    threshold: float = 0.45,
    weights: MatchWeights = MatchWeights(),
    alpha_offset: float = 0.0,
    *,
    distances: _Distances | None = None,
) -> tuple[list[int], bool]:
    """The thesis's key frames (eq. 4.1): in time order, each frame farther than ``gamma`` from
    every key frame so far becomes one, up to ``max_keyframes``; and whether the scan reached
    the clip's end within that bound."""
    distance = distances or _Distances(descriptors, threshold, weights, alpha_offset)
    chosen = [usable[0]]
    for i in usable[1:]:
        if not distance.within(i, chosen, shortlist, gamma):
            if len(chosen) >= max_keyframes:
                return chosen, False
            chosen.append(i)
    return chosen, True


def associate(
    descriptors: Sequence[SilhouetteDescriptor],
    keys: Sequence[int],
    gamma: float | None = None,
    *,
    shortlist: int = 4,
    threshold: float = 0.45,
    weights: MatchWeights = MatchWeights(),
    alpha_offset: float = 0.0,
    distances: _Distances | None = None,
) -> KeyFrameSet:
    """The association map A, strength a and distances of every frame to the key frames ``keys``.

    ``gamma`` None takes the largest distance of a frame to its key frame (every frame in W_K).
    """
    n = len(descriptors)
    keys = sorted({int(k) for k in keys})
    pairs = distances or _Distances(descriptors, threshold, weights, alpha_offset)
    nearest = np.full(n, -1, dtype=np.intp)
    distance = np.full(n, np.inf)
    for i in range(n):
        k, d = pairs.nearest(i, keys, shortlist)
        if k >= 0:
            nearest[i], distance[i] = keys[k], d
    for k in keys:
        nearest[k], distance[k] = k, 0.0
    if gamma is None:
        finite = distance[np.isfinite(distance)]
        gamma = float(finite.max()) + 1e-9 if finite.size else 1.0
    association = np.where(distance < gamma, nearest, -1)
    in_w = association >= 0
    return KeyFrameSet(
        indices=np.asarray(keys, dtype=np.intp),
        association=association,
        strength=association_strength(in_w),
        distance=distance,
        gamma=float(gamma),
    )
