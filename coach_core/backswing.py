"""Spatial assessment (thesis 7.3): the pose at the top of the backswing and its measures.

Every measure is taken at a (sub-frame) event time, on joints interpolated between frames, so it
does not depend on playback speed. Signed measures are oriented by the athlete's handedness
(positive towards the trail side), so a left-handed swing reads like its right-handed mirror.
A measure that cannot be taken honestly (a joint undecidable there, a view that does not show it)
carries a reason instead of a value.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .body import body_height, check_joints
from .events import SwingEvents, ViewEstimate
from .skeleton import JOINT_INDEX

FloatArray = NDArray[np.float64]
J = JOINT_INDEX


@dataclass(frozen=True)
class Metric:
    """One measure: value (None when not measurable), unit, confidence in [0, 1], reason.

    ``label`` names it in words ("Spine tilt at the top"); ``reason`` says in words why there is
    no value, and ``doubt`` why the confidence is low (``None`` when it is not).
    """

    name: str
    value: float | None
    unit: str
    confidence: float
    event: str
    reason: str | None = None
    description: str = ""
    label: str = ""
    doubt: str | None = None


#: How an event is spoken of: "at the top".
AT_EVENT = {
    "address": "at address",
    "top": "at the top",
    "impact": "at impact",
    "finish": "in the finish",
}
#: Under this confidence a measure's doubt is put in words.
DOUBTFUL = 0.5


def shown(value: float | None, unit: str) -> str:
    """A measure as a coach reads it: whole degrees ("148°"), body heights to a hundredth."""
    if value is None:
        return "-"
    if unit == "degrees":
        return f"{value:.0f}°"
    return f"{value:.2f} {unit}"


def joint_words(names: list[str]) -> str:
    """ "the left wrist and right elbow": joint names as a coach says them."""
    words = [n.replace("_", " ") for n in names]
    listed = words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]
    return "the " + listed


def pose_at(joints: FloatArray, frame: float) -> FloatArray:
    """Joints (15, 2) at a sub-frame time, by linear interpolation between frames."""
    j = np.asarray(joints, dtype=np.float64)
    t = float(np.clip(frame, 0.0, j.shape[0] - 1.0))
    low = int(np.floor(t))
    high = min(low + 1, j.shape[0] - 1)
    w = t - low
    return np.asarray((1.0 - w) * j[low] + w * j[high])


def _confidence_at(confidence: FloatArray, frame: float, names: list[str]) -> float:
    c = np.asarray(confidence, dtype=np.float64)
    t = round(float(np.clip(frame, 0, c.shape[0] - 1)))
    return float(min(c[t, J[n]] for n in names))


def angle_at(a: FloatArray, b: FloatArray, c: FloatArray) -> float:
    """Angle ABC in degrees (180 for a straight line)."""
    u, v = a - b, c - b
    cosine = float(np.dot(u, v) / max(np.linalg.norm(u) * np.linalg.norm(v), 1e-12))
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


def backswing_metrics(
    joints: FloatArray,
    confidence: FloatArray,
    events: SwingEvents,
    view: ViewEstimate,
    *,
    min_confidence: float = 0.2,
) -> dict[str, Metric]:
    """Backswing height (7.3) and the measures coaches read at address, top and impact.

    Parameters
    ----------
    joints : ndarray of shape (n_frames, 15, 2)
    confidence : ndarray of shape (n_frames, 15)
    events : SwingEvents
    view : ViewEstimate
    min_confidence : float
        A joint below this confidence at the event makes the measure undecidable.

    Returns
    -------
    dict of name to Metric
        backswing_height, lead_arm_angle, spine_tilt_address, spine_tilt_top,
        spine_tilt_impact, head_sway_top, head_sway_impact, hip_sway_top, hip_sway_impact,
        lead_knee_flex_address, trail_knee_flex_address.
    """
    j = check_joints(joints)
    c = np.asarray(confidence, dtype=np.float64)
    scale = body_height(j)
    lead, trail = ("left", "right") if view.handed == "right" else ("right", "left")
    # +1 when the trail side is towards +x in the image: face-on, a right-handed golfer's
    # trail side is the viewer's left; down the line, the ball lies on the other side.
    trail_sign = -1.0 if view.handed == "right" else 1.0
    frames = events.frames
    out: dict[str, Metric] = {}

    def add(
        name: str,
        label: str,
        event: str,
        needs: list[str],
        unit: str,
        description: str,
        compute: Callable[[float], float],
        view_ok: bool = True,
        why_not: str = "",
    ) -> None:
        frame = frames[event]
        joint = _confidence_at(c, frame, needs)
        seen_as = min(view.view_confidence + 0.5, 1.0)
        conf = joint * seen_as
        weak = [n for n in needs if _confidence_at(c, frame, [n]) < min_confidence]
        at = AT_EVENT[event]
        if not view_ok:
            out[name] = Metric(name, None, unit, 0.0, event, why_not, description, label)
        elif weak:
            were = "was" if len(weak) == 1 else "were"
            reason = f"{joint_words(weak)} {were} hidden or unclear {at}"
            out[name] = Metric(name, None, unit, 0.0, event, reason, description, label)
        else:
            doubt = None
            if conf < DOUBTFUL:
                if joint <= seen_as:
                    least = min(needs, key=lambda n: _confidence_at(c, frame, [n]))
                    doubt = f"{joint_words([least])} was hard to make out {at}"
                else:
                    doubt = f"the camera's view ({view.view}) is uncertain"
            value = float(compute(frame))
            out[name] = Metric(name, value, unit, conf, event, None, description, label, doubt)

    def hands(p: FloatArray) -> FloatArray:
        return np.asarray(p[[J["right_wrist"], J["left_wrist"]]].mean(axis=0))

    add(
        "backswing_height",
        "Backswing height",
        "top",
        ["right_wrist", "left_wrist"],
        "body heights",
        "hands above the centre of all joints at the top (thesis 7.3)",
        lambda f: (pose_at(j, f).mean(axis=0)[1] - hands(pose_at(j, f))[1]) / scale,
    )
    add(
        "lead_arm_angle",
        "Lead arm at the top",
        "top",
        [f"{lead}_shoulder", f"{lead}_elbow", f"{lead}_wrist"],
        "degrees",
        "angle at the lead elbow at the top (180 = straight)",
        lambda f: angle_at(
            *(pose_at(j, f)[J[f"{lead}_{p}"]] for p in ("shoulder", "elbow", "wrist"))
        ),
    )

    def tilt(f: float) -> float:
        p = pose_at(j, f)
        spine = p[J["neck"]] - p[J["pelvis"]]
        sideways = spine[0] * trail_sign if view.view != "down-the-line" else -spine[0] * trail_sign
        return float(np.degrees(np.arctan2(sideways, -spine[1])))

    tilt_text = (
        "forward bend of the spine (pelvis to neck) from vertical, towards the ball"
        if view.view == "down-the-line"
        else "side tilt of the spine (pelvis to neck) from vertical, towards the trail side"
    )
    for event in ("address", "top", "impact"):
        label = f"Spine tilt {AT_EVENT[event]}"
        add(f"spine_tilt_{event}", label, event, ["neck", "pelvis"], "degrees", tilt_text, tilt)

    face_on = view.view == "face-on"
    not_face_on = f"sway is lateral motion, seen only face-on (view: {view.view})"

    def sway(joint: str) -> Callable[[float], float]:
        start = pose_at(j, frames["address"])[J[joint]][0]
        return lambda f: float((pose_at(j, f)[J[joint]][0] - start) * trail_sign / scale)

    def knee_flex(side: str) -> Callable[[float], float]:
        names = [f"{side}_hip", f"{side}_knee", f"{side}_ankle"]
        return lambda f: 180.0 - angle_at(*(pose_at(j, f)[J[n]] for n in names))

    for part, joint in (("head", "head"), ("hip", "pelvis")):
        for event in ("top", "impact"):
            add(
                f"{part}_sway_{event}", f"{part.capitalize()} sway {AT_EVENT[event]}", event,
                [joint], "body heights",
                f"{part} moved sideways since address, towards the trail side",
                sway(joint), view_ok=face_on, why_not=not_face_on,
            )  # fmt: skip
    for role, side in (("lead", lead), ("trail", trail)):
        add(
            f"{role}_knee_flex_address", f"{role.capitalize()} knee flex at address", "address",
            [f"{side}_hip", f"{side}_knee", f"{side}_ankle"], "degrees",
            f"{role} knee bend at address (0 = straight)", knee_flex(side),
        )  # fmt: skip
    return out
