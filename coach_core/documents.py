"""The joints document: what tracking writes (``joints.json``) and every later stage reads.

One writer (:func:`joints_document`) and one validated reader (:func:`motion_from_document`,
:func:`read_motion`), so the command line, the worker and the service read a tracked clip the same
way. Labels and reference folders have theirs in :mod:`coach_core.reference`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .errors import CoachError
from .skeleton import JOINT_NAMES, N_JOINTS

if TYPE_CHECKING:
    from .assess import Motion
    from .tracking import TrackResult


def joints_document(
    result: TrackResult,
    *,
    reference_frames: int | None = None,
    events: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """The JSON document of a tracking result.

    ``reference_frames`` (frames of the reference it was tracked against) enables the key-frame
    pace curve when the document is assessed; ``events`` are a coach's marks on a reference.
    """

    def rounded(values: NDArray[Any]) -> Any:
        return np.round(values, 2).tolist()

    document: dict[str, Any] = {
        "fps": result.fps,
        "size": list(result.size),
        "joint_names": list(JOINT_NAMES),
        "n_frames": int(result.joints.shape[0]),
        "joints": rounded(result.joints),
        "confidence": rounded(result.confidence),
        "undecidable": result.undecidable.astype(int).tolist(),
        "keyframe": result.keyframe.tolist(),
        "keyframe_distance": [
            None if not np.isfinite(d) else round(float(d), 4) for d in result.keyframe_distance
        ],
        "silhouette_quality": rounded(result.quality),
        "times": None if result.times is None else np.round(result.times, 5).tolist(),
        "warnings": list(result.warnings),
        "camera_shift": None
        if result.camera_shift is None
        else np.round(result.camera_shift, 3).tolist(),
        "repeated_frames": None
        if result.repeated is None
        else np.flatnonzero(result.repeated).tolist(),
        "motion": None if result.motion is None else np.round(result.motion, 5).tolist(),
        "club_motion": None
        if result.club_motion is None
        else np.round(result.club_motion, 5).tolist(),
        "lagged_motion": None
        if result.lagged_motion is None
        else {str(lag): np.round(m, 5).tolist() for lag, m in result.lagged_motion.items()},
    }
    if reference_frames is not None:
        document["reference_frames"] = int(reference_frames)
    if events is not None:
        document["events"] = {name: float(frame) for name, frame in events.items()}
    return document


def read_motion(path: str | Path) -> Motion:
    """The Motion of a joints file (from ``coach track``, or with an "events" object of frame
    marks); a CoachError naming the file when it is missing or not a joints document."""
    try:
        document = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise CoachError(f"no such file: {path}", field="joints") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CoachError(f"{path} is not valid JSON ({error})", field="joints") from None
    return motion_from_document(document, path)


def motion_from_document(document: Any, source: str | Path) -> Motion:
    """The Motion of a joints document read from ``source`` (named in errors)."""
    from .assess import Motion

    try:
        joints = np.asarray(document["joints"], dtype=float)
        fps = float(document["fps"])
    except (KeyError, TypeError, ValueError) as error:
        raise CoachError(f"{source} is not a joints document ({error})", field="joints") from None
    if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 2) or not fps > 0:
        raise CoachError(
            f"{source} is not a joints document: joints must be frames x {N_JOINTS} x 2 "
            f"(got {joints.shape}) and fps positive (got {fps})",
            field="joints",
        )
    n = joints.shape[0]

    def per_frame(name: str, dtype: type = float) -> Any:
        values = document.get(name)
        if values is None:
            return None
        array: NDArray[Any] = np.asarray(values, dtype=dtype)
        if array.shape[:1] != (n,):
            raise CoachError(
                f"{source}: {name} has {array.shape[0] if array.ndim else 0} entries for "
                f"{n} frames",
                field="joints",
            )
        return array

    repeated = document.get("repeated_frames")
    # The picture's change per frame: the event logic leaves it out where its length differs.
    motion, club = document.get("motion"), document.get("club_motion")
    lagged = _lagged_motion(document.get("lagged_motion"), n, source)
    return Motion(
        joints=joints,
        fps=fps,
        confidence=per_frame("confidence"),
        keyframe=per_frame("keyframe", np.intp),
        reference_frames=document.get("reference_frames"),
        events={k: float(v) for k, v in (document.get("events") or {}).items()},
        times=per_frame("times"),
        motion=None if motion is None else np.asarray(motion, dtype=float),
        club_motion=None if club is None else np.asarray(club, dtype=float),
        lagged_motion=lagged,
        repeated=None if repeated is None else _frame_mask(repeated, n),
    )


def _frame_mask(indices: list[int], n_frames: int) -> NDArray[np.bool_]:
    mask = np.zeros(n_frames, dtype=bool)
    mask[[i for i in indices if 0 <= int(i) < n_frames]] = True
    return mask


def _lagged_motion(value: Any, n_frames: int, source: str | Path) -> dict[int, Any] | None:
    """A document's ``lagged_motion``: lags (whole frames, 2 or more) to one change per frame."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise CoachError(
            f"{source}: lagged_motion must map lags in frames to per-frame changes",
            field="joints",
        )
    out: dict[int, Any] = {}
    for key, values in value.items():
        lag = _lag(key, source)
        if lag in out:
            raise CoachError(f"{source}: lagged_motion gives lag {lag} twice", field="joints")
        try:
            array = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            array = np.zeros(0)
        if array.shape != (n_frames,):
            raise CoachError(
                f"{source}: lagged_motion[{key!r}] must be {n_frames} numbers, one per frame",
                field="joints",
            )
        out[lag] = array
    return out


def _lag(key: Any, source: str | Path) -> int:
    try:
        lag = int(key)
    except (TypeError, ValueError):
        lag = 0
    if lag < 2:
        raise CoachError(
            f"{source}: lagged_motion has a lag {key!r}; lags are whole frames, 2 or more",
            field="joints",
        )
    return lag
