"""Drawing tracked joints on frames."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from .skeleton import LIMBS

Image = NDArray[np.uint8]


def draw_skeleton(
    frame: Image,
    joints: NDArray[np.float64],
    confidence: NDArray[np.float64] | None = None,
    *,
    radius: int = 4,
    thickness: int = 2,
) -> Image:
    """A copy of ``frame`` with the skeleton drawn: limbs in white, joints coloured by confidence.

    Joint colour runs from red (confidence 0, filled in) through yellow to green (confidence 1).

    Parameters
    ----------
    frame : ndarray of shape (height, width, 3)
    joints : ndarray of shape (15, 2)
    confidence : ndarray of shape (15,), optional
    """
    out = frame.copy()
    conf = np.ones(len(joints)) if confidence is None else np.clip(confidence, 0.0, 1.0)
    finite = np.all(np.isfinite(joints), axis=1)
    for a, b in LIMBS:
        if finite[a] and finite[b]:
            pa = tuple(round(float(v)) for v in joints[a])
            pb = tuple(round(float(v)) for v in joints[b])
            cv2.line(out, pa, pb, (255, 255, 255), thickness, cv2.LINE_AA)
    for j, point in enumerate(joints):
        if not finite[j]:
            continue
        c = float(conf[j])
        colour = (0, int(255 * min(2 * c, 1.0)), int(255 * min(2 * (1 - c), 1.0)))
        centre = (round(float(point[0])), round(float(point[1])))
        cv2.circle(out, centre, radius, colour, -1, cv2.LINE_AA)
        cv2.circle(out, centre, radius, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def side_by_side(
    trial_frame: Image,
    reference_frame: Image,
    trial_joints: NDArray[np.float64] | None = None,
    reference_joints: NDArray[np.float64] | None = None,
    *,
    height: int | None = None,
    captions: tuple[str, str] | None = ("trial", "reference"),
) -> Image:
    """Trial and reference frames next to each other at one height, skeletons drawn.

    Joints are in each frame's own pixels; both frames are scaled to ``height`` (default: the
    trial frame's height). ``captions`` are written in each panel's top-left corner (ASCII).
    """
    target = height or trial_frame.shape[0]
    panels = []
    pairs = ((trial_frame, trial_joints), (reference_frame, reference_joints))
    for k, (frame, joints) in enumerate(pairs):
        scale = target / frame.shape[0]
        resized = cv2.resize(
            frame, (round(frame.shape[1] * scale), target), interpolation=cv2.INTER_AREA
        )
        if joints is not None:
            resized = draw_skeleton(resized, joints * scale)
        if captions is not None:
            caption(resized, captions[k])
        panels.append(resized)
    return np.hstack(panels)


def caption(image: Image, text: str) -> None:
    """``text`` in white on a dark band at the top-left of ``image``, sized to its height."""
    size = max(image.shape[0] / 720, 0.4)
    thickness = max(round(2 * size), 1)
    (width, height), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, size, thickness)
    pad = max(round(6 * size), 2)
    cv2.rectangle(image, (0, 0), (width + 2 * pad, height + base + 2 * pad), (0, 0, 0), -1)
    cv2.putText(image, text, (pad, pad + height), cv2.FONT_HERSHEY_SIMPLEX, size,
                (255, 255, 255), thickness, cv2.LINE_AA)  # fmt: skip
