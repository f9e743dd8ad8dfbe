"""Body geometry over the skeleton (:mod:`coach_core.skeleton`): the joint groups the
measures are made of, the one check of a joint array at a public boundary, and the body's
height, the unit of every length the assessment reports."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .skeleton import JOINT_INDEX, N_JOINTS

FloatArray = NDArray[np.float64]

HEAD = JOINT_INDEX["head"]
WRISTS = [JOINT_INDEX["right_wrist"], JOINT_INDEX["left_wrist"]]
ANKLES = [JOINT_INDEX["right_ankle"], JOINT_INDEX["left_ankle"]]
#: The torso's joints: their mean is the body's centre for the hands' height and sway.
TORSO = [
    JOINT_INDEX[n]
    for n in ("neck", "pelvis", "right_shoulder", "left_shoulder", "right_hip", "left_hip")
]
#: The lower legs' joints: their mean stays on the ground while the hips and shoulders shift,
#: turn and settle; the hands leaving address are timed against it.
GROUND = [JOINT_INDEX[n] for n in ("right_knee", "left_knee", "right_ankle", "left_ankle")]


def check_joints(joints: FloatArray, name: str = "joints", min_frames: int = 1) -> FloatArray:
    """Validate a joint sequence of shape (n_frames, 15, 2) and return it as float64."""
    array = np.asarray(joints, dtype=np.float64)
    if array.ndim != 3 or array.shape[1:] != (N_JOINTS, 2):
        raise InvalidInputError(
            f"{name} must have shape (n_frames, {N_JOINTS}, 2), got {array.shape}", field=name
        )
    if array.shape[0] < min_frames:
        raise InvalidInputError(
            f"{name} needs at least {min_frames} frames, got {array.shape[0]}", field=name
        )
    if not np.all(np.isfinite(array)):
        raise InvalidInputError(f"{name} contains NaN or infinite values", field=name)
    return array


def body_height(joints: FloatArray) -> float:
    """Robust standing height in pixels: the median over frames of head-to-ankles distance."""
    j = check_joints(joints)
    ankles = j[:, ANKLES].mean(axis=1)
    return float(np.median(np.linalg.norm(j[:, HEAD] - ankles, axis=1)))
