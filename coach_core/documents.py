"""The joints document: what tracking writes (``joints.json``) and every later stage reads.

One writer (:func:`joints_document`) and one validated reader (:func:`motion_from_document`,
:func:`read_motion`), so the command line, the worker and the service read a tracked clip the same
way. Labels and reference folders have theirs in :mod:`coach_core.reference`.
"""

from __future__ import annotations

import json
import math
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
    """The Motion of a joints document read from ``source`` (named in errors): every field is
    checked, and one that is not what :func:`joints_document` writes is named with what it must
    be (:class:`CoachError`, field ``joints``)."""
    from .assess import Motion

    if not isinstance(document, dict):
        raise CoachError(
            f"{source} is not a joints document: it must be a JSON object with joints and fps",
            field="joints",
        )
    try:
        joints = np.asarray(document["joints"], dtype=float)
        fps = float(document["fps"])
    except (KeyError, TypeError, ValueError) as error:
        raise CoachError(f"{source} is not a joints document ({error})", field="joints") from None
    if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 2) or not 0 < fps < np.inf:
        raise CoachError(
            f"{source} is not a joints document: joints must be frames x {N_JOINTS} x 2 "
            f"(got {joints.shape}) and fps positive and finite (got {fps})",
            field="joints",
        )
    n = joints.shape[0]

    def per_frame(name: str, dtype: type = float, width: int | None = None) -> Any:
        values = document.get(name)
        if values is None:
            return None
        each = "a number" if width is None else f"{width} numbers"
        array = _numbers(values, dtype, f"{source}: {name} must give {each} per frame")
        if array.shape[:1] != (n,):
            raise CoachError(
                f"{source}: {name} has {array.shape[0] if array.ndim else 0} entries for "
                f"{n} frames",
                field="joints",
            )
        if array.shape[1:] != (() if width is None else (width,)):
            raise CoachError(f"{source}: {name} must give {each} per frame", field="joints")
        return array

    def changes(name: str) -> Any:
        # The picture's change per frame: the event logic leaves it out where its length differs.
        values = document.get(name)
        if values is None:
            return None
        array = _numbers(values, float, f"{source}: {name} must be a list of numbers")
        if array.ndim != 1:
            raise CoachError(f"{source}: {name} must be a list of numbers", field="joints")
        return array

    return Motion(
        joints=joints,
        fps=fps,
        confidence=per_frame("confidence", width=N_JOINTS),
        keyframe=_whole(
            per_frame("keyframe"), f"{source}: keyframe must give a frame number per frame"
        ),
        reference_frames=_reference_frames(document.get("reference_frames"), source),
        events=_events(document.get("events"), source),
        times=per_frame("times"),
        motion=changes("motion"),
        club_motion=changes("club_motion"),
        lagged_motion=_lagged_motion(document.get("lagged_motion"), n, source),
        repeated=_repeated(document.get("repeated_frames"), n, source),
    )


def _numbers(values: Any, dtype: type, message: str) -> NDArray[Any]:
    """``values`` as an array of ``dtype``; a :class:`CoachError` with ``message`` where they
    are not numbers (text, objects, ragged lists)."""
    try:
        return np.asarray(values, dtype=dtype)
    except (TypeError, ValueError, OverflowError):
        raise CoachError(message, field="joints") from None


def _whole(values: NDArray[Any] | None, message: str) -> NDArray[np.intp] | None:
    """Frame numbers read as floats, as whole numbers; a :class:`CoachError` with ``message``
    where one is not."""
    if values is None:
        return None
    if not np.all(np.isfinite(values) & (values == np.round(values))):
        raise CoachError(message, field="joints")
    return values.astype(np.intp)


def _reference_frames(value: Any, source: str | Path) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 2:
        raise CoachError(
            f"{source}: reference_frames must be a whole number of frames, 2 or more "
            f"(got {value!r})",
            field="joints",
        )
    return value


def _events(value: Any, source: str | Path) -> dict[str, float]:
    if value is None:
        return {}
    message = f"{source}: events must map event names to frame numbers"
    if not isinstance(value, dict):
        raise CoachError(message, field="joints")
    events = {}
    for name, frame in value.items():
        number = math.nan
        if isinstance(frame, int | float) and not isinstance(frame, bool):
            try:
                number = float(frame)
            except OverflowError:  # an integer beyond any float
                pass
        if not math.isfinite(number):
            raise CoachError(f"{message} (got {name!r}: {frame!r})", field="joints")
        events[str(name)] = number
    return events


def _repeated(value: Any, n_frames: int, source: str | Path) -> NDArray[np.bool_] | None:
    if value is None:
        return None
    if not isinstance(value, list) or any(
        isinstance(i, bool) or not isinstance(i, int) for i in value
    ):
        raise CoachError(
            f"{source}: repeated_frames must be a list of frame indices (whole numbers)",
            field="joints",
        )
    return _frame_mask(value, n_frames)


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
        message = f"{source}: lagged_motion[{key!r}] must be {n_frames} numbers, one per frame"
        array = _numbers(values, float, message)
        if array.shape != (n_frames,):
            raise CoachError(message, field="joints")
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
