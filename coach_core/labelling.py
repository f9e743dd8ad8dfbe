"""Labels propagated between key frames, so that a coach confirms points rather than places them.

Once some key frames of a reference are labelled, every other key frame is tracked from them as a
trial frame would be: matched, silhouette to silhouette, to its most similar labelled key frame,
the joints carried over by local homographies and fitted to the frame's own edges
(:class:`coach_core.tracking.KeyFrameTracker`). Where the reference keeps its clip's frames
(:class:`coach_core.flow.FlowClip`), each point of the labelled key frame nearest in time is
also followed there by optical flow, frame by frame, and taken where the flow's round trip
holds: over the sample clip, the real clips and three synthetic swings, this cuts the points a
coach moves by about a third (median 164 to 114, ``bench/labelling_effort.py``). Each proposed
point carries a confidence, so the coach can be shown the doubtful ones first. Labelled key
frames of an earlier reference filmed by the same camera take part too: a new reference of the
same athlete starts pre-filled.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import LabelError
from .reference import Reference
from .skeleton import N_JOINTS
from .tracking import KeyFrame, KeyFrameTracker

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Proposal:
    """Proposed joints of one key frame.

    Attributes
    ----------
    joints : ndarray of shape (15, 2)
        Full-resolution pixels; NaN where the source key frame has the joint hidden.
    confidence : ndarray of shape (15,)
        In ``[0, 1]``.
    source : int
        The labelled key frame the joints came from (a frame of ``origin``).
    origin : str
        ``"this"`` for a key frame of the same reference, else the earlier reference's name
        (``"none"`` when no labelled key frame matched: the joints are then NaN but where
        carried).
    carried : ndarray of shape (15,), bool
        Joints followed by optical flow from the labelled key frame nearest in time, rather
        than transferred from ``source``.
    """

    joints: FloatArray
    confidence: FloatArray
    source: int
    origin: str
    carried: NDArray[np.bool_]


def _sources(reference: Reference, scale: float) -> list[tuple[int, KeyFrame]]:
    """(frame, key frame in working pixels of ``scale``) of every labelled key frame."""
    out = []
    for frame, joints in sorted(reference.labels.items()):
        if frame in reference.descriptors and np.isfinite(joints).any():
            out.append((frame, KeyFrame(frame, reference.descriptors[frame], joints * scale)))
    return out


def propose_labels(
    reference: Reference,
    *,
    earlier: Mapping[str, Reference] | None = None,
    shortlist: int = 3,
    flow_error: float = 1.0,
) -> dict[int, Proposal]:
    """Proposals for every key frame of ``reference`` its labels leave out.

    Parameters
    ----------
    reference : Reference
        With the key frames labelled so far in ``labels`` (full-resolution pixels).
    earlier : mapping of str to Reference, optional
        Labelled references from the same camera, by name, whose key frames may also be sources.
        Their frames must have the same size as ``reference``'s (then full-resolution pixels
        mean the same place in both).
    shortlist : int
        Labelled key frames the coarse prefilter passes on to the detailed match.
    flow_error : float
        A point followed by optical flow is kept when its way back misses its start by at
        most this many flow-frame pixels (:meth:`coach_core.flow.FlowClip.carry`); its
        confidence falls from 1 to 0.5 over that miss.

    Raises
    ------
    LabelError
        When no key frame, of this reference or an earlier one, is labelled; or an earlier
        reference has another frame size.
    """
    sources = [("this", frame, key) for frame, key in _sources(reference, reference.scale)]
    for name, other in (earlier or {}).items():
        if other.size != reference.size:
            raise LabelError(
                f"earlier reference {name!r} is {other.size[0]}x{other.size[1]}, this one "
                f"{reference.size[0]}x{reference.size[1]}: not the same camera",
                field="earlier",
            )
        for frame, key in _sources(other, reference.scale):
            sources.append((name, frame, key))
    if not sources:
        raise LabelError("label at least one key frame first", field="labels")
    # The tracker tells its key frames apart by frame number: number the sources instead.
    tracker = KeyFrameTracker(
        [KeyFrame(i, key.descriptor, key.joints) for i, (_, _, key) in enumerate(sources)],
        shortlist=min(shortlist, len(sources)),
    )
    # Of this reference's labelled key frames, the nearest in time on either side are always
    # compared too: a pose next in the swing is often the best source even where the coarse
    # shortlist misses it (a top that the address outscores, arms up against arms down).
    own = sorted((frame, i) for i, (origin, frame, _) in enumerate(sources) if origin == "this")
    times = np.asarray([frame for frame, _ in own], dtype=np.intp)
    wanted = [
        int(k) for k in reference.keyframes.indices
        if int(k) not in reference.labels and int(k) in reference.descriptors
    ]  # fmt: skip
    nearest = {f: min((s for s, _ in own), key=lambda s: (abs(s - f), s)) for f in wanted if own}
    # Points carried from each labelled key frame to those it is the nearest to, all at once.
    flows: dict[int, tuple[FloatArray, FloatArray]] = {}
    if reference.flow is not None:
        for source in sorted(set(nearest.values())):
            ends = [f for f in wanted if nearest[f] == source]
            flows.update(reference.flow.carry_many(
                reference.labels[source], source, ends, max_error=flow_error
            ))  # fmt: skip
    out: dict[int, Proposal] = {}
    for frame in wanted:
        at = int(np.searchsorted(times, frame))
        neighbours = [own[j][1] for j in (at - 1, at) if 0 <= j < len(own)]
        track = tracker.track(reference.descriptors[frame], also=neighbours)
        if track.keyframe < 0:
            joints, confidence = np.full((N_JOINTS, 2), np.nan), np.zeros(N_JOINTS)
            origin, source = "none", -1
        else:
            origin, source, _ = sources[track.keyframe]
            joints = track.joints / reference.scale
            confidence = np.asarray(track.confidence, dtype=np.float64)
        carried = np.zeros(N_JOINTS, dtype=bool)
        if frame in flows:
            points, miss = flows[frame]
            carried = np.asarray(np.isfinite(points).all(axis=1), dtype=bool)
            joints = joints.copy()
            joints[carried] = points[carried]
            confidence = confidence.copy()
            confidence[carried] = np.maximum(
                confidence[carried], 1 - 0.5 * miss[carried] / flow_error
            )
        out[frame] = Proposal(joints, confidence, source, origin, carried)
    return out


def labelling_order(proposals: Mapping[int, Proposal], labelled: Iterable[int]) -> list[int]:
    """Key frames to show the coach next: the nearest in time to a labelled one first.

    Each confirmed frame becomes the source its neighbours are proposed from, and the nearest
    neighbour in time is the likeliest to look like it. On the synthetic swings this order costs
    a tenth fewer clicks than showing the least confident proposal first
    (``bench/labelling_effort.py``), which pulls in a far pose the labelled ones do not explain.
    """
    done = sorted(int(f) for f in labelled)

    def gap(frame: int) -> tuple[int, int]:
        return (min((abs(frame - f) for f in done), default=0), frame)

    return sorted(proposals, key=gap)
