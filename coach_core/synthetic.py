"""A renderer of an articulated figure with known joints, for tests and benchmarks.

The figure has volume (capsule limbs, a torso polygon, a head) in clothing colours and performs a
parametric golf-like swing (face-on, right-handed unless mirrored) or jumping jacks, over a static
textured background, optionally with sensor noise and camera shake. Every frame comes with the
exact 2D joints it was drawn from.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .skeleton import JOINT_INDEX, MIRROR_PERMUTATION, N_JOINTS
from .video import write_video

FloatArray = NDArray[np.float64]
J = JOINT_INDEX


@dataclass(frozen=True)
class SwingParams:
    """Timing and shape of the synthetic golf swing.

    Durations are in seconds; angles in degrees. The swing angle is the direction of the hands
    seen from the centre of the shoulders, 0 pointing straight down, positive towards the
    golfer's trail side.
    """

    address_s: float = 0.5
    backswing_s: float = 0.75
    downswing_s: float = 0.25
    follow_s: float = 0.45
    hold_s: float = 0.4
    top_angle: float = 165.0
    finish_angle: float = -215.0
    shoulder_turn: float = 80.0
    hip_turn: float = 40.0
    arm_reach: float = 0.92

    @property
    def duration_s(self) -> float:
        return self.address_s + self.backswing_s + self.downswing_s + self.follow_s + self.hold_s

    def events_s(self) -> dict[str, float]:
        """Times of the swing events, in seconds from the first frame."""
        top = self.address_s + self.backswing_s
        impact = top + self.downswing_s
        return {
            "address": self.address_s,
            "top": top,
            "impact": impact,
            "finish": impact + self.follow_s,
        }


@dataclass(frozen=True)
class Appearance:
    """Clothing colours (BGR) and body height as a share of the frame height."""

    shirt: tuple[int, int, int] = (40, 40, 40)
    trousers: tuple[int, int, int] = (40, 200, 230)
    skin: tuple[int, int, int] = (120, 160, 215)
    hair: tuple[int, int, int] = (30, 50, 80)
    shoes: tuple[int, int, int] = (25, 25, 25)
    club: tuple[int, int, int] = (70, 70, 70)
    body_height: float = 0.78


@dataclass
class SyntheticClip:
    """A rendered clip with its ground truth.

    Attributes
    ----------
    joints : ndarray of shape (n_frames, 15, 2)
        True joint positions, pixel ``(x, y)``.
    fps : float
    size : (width, height)
    background : ndarray of shape (height, width, 3)
        The empty scene (a background plate), BGR.
    events : dict of str to float
        Event times in seconds (golf only).
    motion : str
    handed : str
    """

    joints: FloatArray
    fps: float
    size: tuple[int, int]
    background: NDArray[np.uint8]
    events: dict[str, float] = field(default_factory=dict)
    motion: str = "golf"
    handed: str = "right"
    frames: list[NDArray[np.uint8]] = field(default_factory=list)


def _smoothstep(u: FloatArray) -> FloatArray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _swing_angle(t: FloatArray, p: SwingParams) -> FloatArray:
    ev = p.events_s()
    a = np.zeros_like(t)
    back = (t >= ev["address"]) & (t < ev["top"])
    # Backswing: starts slowly, decelerates into the top.
    a[back] = p.top_angle * _smoothstep((t[back] - ev["address"]) / p.backswing_s)
    down = (t >= ev["top"]) & (t < ev["impact"])
    u = (t[down] - ev["top"]) / p.downswing_s
    # Downswing: from rest at the top, accelerating all the way to impact (angle 0).
    a[down] = p.top_angle * (1.0 - u * u)
    follow = (t >= ev["impact"]) & (t < ev["finish"])
    u = (t[follow] - ev["impact"]) / p.follow_s
    # Follow-through: leaves impact at the downswing's speed (cubic Hermite), decelerating to
    # rest in the finish.
    impact_speed = 2.0 * p.top_angle / p.downswing_s
    # A cubic Hermite stays monotone (no overshoot past the finish) up to 3x the mean speed.
    launch = min(impact_speed * p.follow_s, 2.9 * abs(p.finish_angle))
    a[follow] = -launch * (u**3 - 2 * u**2 + u) + p.finish_angle * (3 * u**2 - 2 * u**3)
    a[t >= ev["finish"]] = p.finish_angle
    return a


#: Swing angle (degrees) over which the elbows roll from one side of the arm's line to the other.
_ELBOW_ROLL_DEG = 20.0


def _two_link(
    root: FloatArray, target: FloatArray, l1: float, l2: float, bend_sign: float
) -> tuple[FloatArray, FloatArray]:
    """Middle and end joint of a two-segment chain reaching from ``root`` towards ``target``.

    ``bend_sign`` in [-1, 1] scales the bend at the middle joint and gives its side: 0 puts the
    middle joint on the line from ``root`` to the end (a bend seen edge-on).
    """
    delta = target - root
    dist = float(np.hypot(*delta))
    reach = min(dist, (l1 + l2) * 0.999)
    direction = delta / max(dist, 1e-9)
    end = root + direction * reach
    cos_a = (l1 * l1 + reach * reach - l2 * l2) / (2 * l1 * reach)
    angle = np.arccos(np.clip(cos_a, -1.0, 1.0)) * bend_sign
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    middle = root + rot @ direction * l1
    return middle, end


def _golf_pose(
    t: float, p: SwingParams, body: float, base: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Joints (15, 2) and the club head of the right-handed golfer at time ``t``."""
    angle = float(_swing_angle(np.array([t]), p)[0])
    turn = np.clip(angle / max(p.top_angle, 1e-6), -1.2, 1.0)
    joints = np.zeros((N_JOINTS, 2))
    sway = -0.015 * body * turn
    pelvis = base + np.array([sway, -0.52 * body])
    hip_w = 0.085 * body * np.cos(np.radians(p.hip_turn * abs(turn)))
    joints[J["pelvis"]] = pelvis
    # Face-on: the golfer's right side is on the viewer's left.
    joints[J["right_hip"]] = pelvis + [-hip_w, 0.0]
    joints[J["left_hip"]] = pelvis + [hip_w, 0.0]
    # The trail heel lifts through the finish; the lead knee moves in on the backswing and the
    # trail knee in on the follow-through.
    follow = max(-turn, 0.0)
    feet = {
        "right": base + [-0.12 * body + 0.05 * body * follow, -0.02 * body - 0.04 * body * follow],
        "left": base + [0.12 * body, -0.02 * body],
    }
    knee_in = {"left": 0.035 * body * max(turn, 0.0), "right": -0.05 * body * follow}
    for side, sign in (("right", -1.0), ("left", 1.0)):
        hip = joints[J[f"{side}_hip"]]
        knee, ankle = _two_link(hip, feet[side], 0.255 * body, 0.255 * body, -sign)
        joints[J[f"{side}_knee"]] = knee + [-sign * knee_in[side], 0.0]
        joints[J[f"{side}_ankle"]] = ankle
    tilt = np.radians(8.0 + 6.0 * turn)
    spine = np.array([-np.sin(tilt), -np.cos(tilt)]) * 0.29 * body
    neck = pelvis + spine
    joints[J["neck"]] = neck
    joints[J["head"]] = neck + np.array([-np.sin(tilt * 0.5), -np.cos(tilt * 0.5)]) * 0.11 * body
    shoulder_w = 0.11 * body * max(np.cos(np.radians(p.shoulder_turn * abs(turn))), 0.25)
    drop = 0.02 * body * turn
    joints[J["right_shoulder"]] = neck + [-shoulder_w, 0.01 * body - drop]
    joints[J["left_shoulder"]] = neck + [shoulder_w, 0.01 * body + drop]
    centre = 0.5 * (joints[J["right_shoulder"]] + joints[J["left_shoulder"]])
    rad = np.radians(angle)
    arm = (0.19 + 0.17) * body * p.arm_reach
    grip = centre + arm * np.array([-np.sin(rad), np.cos(rad)])
    along = (grip - centre) / max(float(np.hypot(*(grip - centre))), 1e-9)
    for side, offset, sign in (("left", 0.0, -1.0), ("right", 0.035, 1.0)):
        shoulder = joints[J[f"{side}_shoulder"]]
        target = grip + along * offset * body
        bend = 0.19 * body, 0.17 * body
        # The elbows point down on either side of the swing, and cross the line from shoulder to
        # wrist smoothly (the forearms roll) through address and impact, rather than jumping
        # from one side to the other in a frame.
        bend_sign = sign * np.tanh(angle / _ELBOW_ROLL_DEG)
        elbow, wrist = _two_link(shoulder, target, bend[0], bend[1], bend_sign)
        joints[J[f"{side}_elbow"]] = elbow
        joints[J[f"{side}_wrist"]] = wrist
    hinge = np.radians(80.0 * np.clip(abs(angle) / 120.0, 0.0, 1.0) * np.sign(angle))
    club_dir = np.array(
        [
            along[0] * np.cos(hinge) - along[1] * np.sin(hinge),
            along[0] * np.sin(hinge) + along[1] * np.cos(hinge),
        ]
    )
    club_head = grip + club_dir * 0.48 * body
    return joints, club_head


def _jack_pose(t: float, period: float, body: float, base: FloatArray) -> FloatArray:
    phase = 0.5 - 0.5 * np.cos(2 * np.pi * t / period)
    joints = np.zeros((N_JOINTS, 2))
    pelvis = base + np.array([0.0, -0.53 * body])
    joints[J["pelvis"]] = pelvis
    for side, sign in (("right", -1.0), ("left", 1.0)):
        hip = pelvis + [sign * 0.085 * body, 0.0]
        joints[J[f"{side}_hip"]] = hip
        spread = np.radians(4.0 + 16.0 * phase)
        direction = np.array([sign * np.sin(spread), np.cos(spread)])
        joints[J[f"{side}_knee"]] = hip + direction * 0.25 * body
        joints[J[f"{side}_ankle"]] = hip + direction * 0.5 * body
    neck = pelvis + [0.0, -0.29 * body]
    joints[J["neck"]] = neck
    joints[J["head"]] = neck + [0.0, -0.11 * body]
    for side, sign in (("right", -1.0), ("left", 1.0)):
        shoulder = neck + [sign * 0.11 * body, 0.01 * body]
        joints[J[f"{side}_shoulder"]] = shoulder
        raise_angle = np.radians(10.0 + 160.0 * phase)
        direction = np.array([sign * np.sin(raise_angle), np.cos(raise_angle)])
        elbow = shoulder + direction * 0.19 * body
        joints[J[f"{side}_elbow"]] = elbow
        joints[J[f"{side}_wrist"]] = elbow + direction * 0.17 * body
    return joints


def make_background(width: int, height: int, seed: int = 0) -> NDArray[np.uint8]:
    """A static textured scene: sky, a tree line, mottled grass and a few posts (BGR)."""
    rng = np.random.default_rng(seed)
    image = np.zeros((height, width, 3), np.float32)
    horizon = int(0.32 * height)
    image[:horizon] = (235, 225, 215)
    image[horizon:] = (70, 150, 90)
    coarse = rng.normal(0.0, 1.0, (max(height // 16, 2), max(width // 16, 2), 3)).astype(np.float32)
    mottle = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    image[horizon:] += 14.0 * mottle[horizon:]
    fine = rng.normal(0.0, 6.0, (height, width, 1)).astype(np.float32)
    image[horizon:] += fine[horizon:]
    for _ in range(max(width // 20, 3)):
        x = int(rng.integers(0, width))
        r = int(rng.integers(width // 30 + 2, width // 12 + 4))
        shade = (40 + int(rng.integers(0, 30)), 100 + int(rng.integers(0, 40)), 50)
        cv2.circle(image, (x, horizon), r, shade, -1)
    for _ in range(3):
        x = int(rng.integers(0, width))
        cv2.rectangle(
            image, (x, horizon - height // 20), (x + 3, horizon + height // 12), (200, 200, 200), -1
        )
    cv2.line(image, (0, int(0.8 * height)), (width, int(0.74 * height)), (80, 175, 105), 3)
    return np.clip(image, 0, 255).astype(np.uint8)


def _capsule(
    img: NDArray[np.uint8], a: FloatArray, b: FloatArray, width: float, colour: tuple[int, int, int]
) -> None:
    pa = (round(float(a[0]) * 4), round(float(a[1]) * 4))
    pb = (round(float(b[0]) * 4), round(float(b[1]) * 4))
    cv2.line(img, pa, pb, colour, max(int(width), 1), cv2.LINE_AA, shift=2)


def draw_figure(
    image: NDArray[np.uint8],
    joints: FloatArray,
    body: float,
    look: Appearance,
    club_head: FloatArray | None = None,
) -> None:
    """Draw the figure of ``joints`` (15, 2) onto ``image`` in place."""
    j = joints
    for side in ("right", "left"):
        _capsule(image, j[J[f"{side}_hip"]], j[J[f"{side}_knee"]], 0.085 * body, look.trousers)
        _capsule(image, j[J[f"{side}_knee"]], j[J[f"{side}_ankle"]], 0.06 * body, look.trousers)
        foot = j[J[f"{side}_ankle"]] + [0.0, 0.025 * body]
        _capsule(image, j[J[f"{side}_ankle"]], foot, 0.05 * body, look.shoes)
    shoulders = (j[J["right_shoulder"]], j[J["left_shoulder"]])
    hips = (j[J["right_hip"]], j[J["left_hip"]])
    pad = 0.02 * body
    torso = np.array(
        [
            shoulders[0] + [-pad, -pad],
            shoulders[1] + [pad, -pad],
            hips[1] + [pad, 0.02 * body],
            hips[0] + [-pad, 0.02 * body],
        ]
    )
    cv2.fillPoly(image, [np.round(torso * 4).astype(np.int32)], look.shirt, cv2.LINE_AA, shift=2)
    _capsule(image, hips[0], hips[1], 0.05 * body, look.trousers)
    _capsule(image, j[J["neck"]], j[J["head"]], 0.05 * body, look.skin)
    centre = j[J["head"]]
    radius = round(0.058 * body * 4)
    c4 = (round(float(centre[0]) * 4), round(float(centre[1]) * 4))
    cv2.circle(image, c4, radius, look.skin, -1, cv2.LINE_AA, shift=2)
    cv2.ellipse(image, c4, (radius, radius), 0, 180, 360, look.hair, -1, cv2.LINE_AA, shift=2)
    if club_head is not None:
        grip = 0.5 * (j[J["left_wrist"]] + j[J["right_wrist"]])
        _capsule(image, grip, club_head, max(0.008 * body, 2.0), look.club)
    for side in ("right", "left"):
        _capsule(image, j[J[f"{side}_shoulder"]], j[J[f"{side}_elbow"]], 0.06 * body, look.shirt)
        _capsule(image, j[J[f"{side}_elbow"]], j[J[f"{side}_wrist"]], 0.045 * body, look.skin)
        _capsule(image, j[J[f"{side}_wrist"]], j[J[f"{side}_wrist"]] + 1e-3, 0.05 * body, look.skin)


def mirror_joints(joints: FloatArray, width: int) -> FloatArray:
    """Joints of the mirror image (x -> width - 1 - x), with left and right swapped.

    ``joints`` has shape (..., 15, 2).
    """
    mirrored = joints[..., list(MIRROR_PERMUTATION), :].copy()
    mirrored[..., 0] = (width - 1) - mirrored[..., 0]
    return mirrored


def render_clip(
    motion: str = "golf",
    *,
    swing: SwingParams | None = None,
    look: Appearance | None = None,
    width: int = 360,
    height: int = 480,
    fps: float = 30.0,
    duration_s: float | None = None,
    handed: str = "right",
    noise: float = 0.0,
    shake_px: float = 0.0,
    offset_px: tuple[float, float] = (0.0, 0.0),
    seed: int = 0,
    keep_frames: bool = True,
    loop: bool = False,
) -> tuple[SyntheticClip, Iterator[NDArray[np.uint8]]]:
    """Render a synthetic clip.

    Parameters
    ----------
    motion : {"golf", "jacks"}
    swing : SwingParams, optional
        Tempo and shape of the golf swing.
    width, height : int
        Frame size in pixels.
    fps : float
    duration_s : float, optional
        Clip length; defaults to the swing's duration (golf) or 3 s (jacks).
    handed : {"right", "left"}
        A left-handed golfer is the mirror image of a right-handed one.
    noise : float
        Standard deviation of per-pixel Gaussian sensor noise, in grey levels.
    shake_px : float
        Standard deviation of the camera's per-frame translation, in pixels.
    offset_px : (dx, dy)
        Where the athlete stands relative to the frame centre.
    seed : int
    keep_frames : bool
        Store the frames in ``clip.frames`` as they are generated.
    loop : bool
        Repeat the swing for the whole ``duration_s`` (events then describe the first one).

    Returns
    -------
    clip : SyntheticClip
        Ground truth (joints filled for every frame).
    frames : iterator of ndarray of shape (height, width, 3)
        The rendered frames, generated lazily.
    """
    if motion not in ("golf", "jacks"):
        raise InvalidInputError(f"motion must be 'golf' or 'jacks', got {motion!r}", field="motion")
    if handed not in ("right", "left"):
        raise InvalidInputError(f"handed must be 'right' or 'left', got {handed!r}", field="handed")
    if width < 64 or height < 64:
        raise InvalidInputError("width and height must be at least 64 pixels", field="size")
    if fps <= 0:
        raise InvalidInputError(f"fps must be positive, got {fps}", field="fps")
    swing = swing or SwingParams()
    look = look or Appearance()
    if duration_s is None:
        duration_s = swing.duration_s if motion == "golf" else 3.0
    n_frames = max(round(duration_s * fps), 1)
    body = look.body_height * height
    base = np.array([width / 2.0 + offset_px[0], 0.93 * height + offset_px[1]])
    rng = np.random.default_rng(seed)
    background = make_background(width, height, seed=seed)
    shake = np.zeros((n_frames, 2))
    if shake_px > 0:
        shake = rng.normal(0.0, shake_px, (n_frames, 2))
    joints = np.zeros((n_frames, N_JOINTS, 2))
    clubs = np.zeros((n_frames, 2))
    for i in range(n_frames):
        t = i / fps
        if loop and motion == "golf":
            t = t % swing.duration_s
        if motion == "golf":
            joints[i], clubs[i] = _golf_pose(t, swing, body, base)
        else:
            joints[i] = _jack_pose(t, 1.5, body, base)
    if handed == "left":
        joints = mirror_joints(joints, width)
        clubs[:, 0] = (width - 1) - clubs[:, 0]
    joints += shake[:, None, :]
    clip = SyntheticClip(
        joints=joints,
        fps=fps,
        size=(width, height),
        background=background,
        events=swing.events_s() if motion == "golf" else {},
        motion=motion,
        handed=handed,
    )

    def frames() -> Iterator[NDArray[np.uint8]]:
        frame_rng = np.random.default_rng(seed + 1)
        for i in range(n_frames):
            matrix = np.array([[1, 0, shake[i, 0]], [0, 1, shake[i, 1]]], dtype=np.float32)
            image = cv2.warpAffine(
                background, matrix, (width, height), borderMode=cv2.BORDER_REFLECT
            )
            figure_joints = joints[i]
            draw_figure(
                image, figure_joints, body, look, clubs[i] + shake[i] if motion == "golf" else None
            )
            if noise > 0:
                grain = frame_rng.normal(0.0, noise, image.shape)
                image = np.clip(image + grain, 0, 255).astype(np.uint8)
            if keep_frames:
                clip.frames.append(image)
            yield image

    return clip, frames()


def write_clip(path: str | os.PathLike[str], **kwargs: object) -> SyntheticClip:
    """Render a clip straight to an MP4 file (frames are not kept); returns its ground truth."""
    kwargs.setdefault("keep_frames", False)
    clip, frames = render_clip(**kwargs)  # type: ignore[arg-type]
    # MPEG-4 Part 2, as many phones record, and as the test clips were always written.
    write_video(path, frames, clip.fps, codec="mp4v")
    return clip
