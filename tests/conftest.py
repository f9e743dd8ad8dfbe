"""Shared synthetic data: every test makes its own clips with the project's renderer."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pytest

from coach_core.reference import Reference, build_reference
from coach_core.synthetic import SwingParams, SyntheticClip, render_clip


@dataclass
class Rendered:
    clip: SyntheticClip
    frames: list[np.ndarray]


def write_mp4(path: Path, frames: Sequence[np.ndarray], times: Sequence[float]) -> None:
    """An MP4 with its index at the front whose frames are stamped at ``times`` seconds, as
    PyAV writes it: variable frame rates, and files whose header outlives a cut tail."""
    import av

    height, width = frames[0].shape[:2]
    with av.open(str(path), "w", options={"movflags": "faststart"}) as container:
        stream = container.add_stream("mpeg4", rate=30)
        stream.width, stream.height = width, height
        stream.pix_fmt = "yuv420p"
        stream.codec_context.time_base = Fraction(1, 1000)
        stream.time_base = Fraction(1, 1000)
        for image, t in zip(frames, times, strict=True):
            frame = av.VideoFrame.from_ndarray(image, format="bgr24")
            frame.pts = round(t * 1000)
            frame.time_base = Fraction(1, 1000)
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def render(**kwargs: object) -> Rendered:
    clip, frames = render_clip(**kwargs)  # type: ignore[arg-type]
    return Rendered(clip, list(frames))


def another_shot(rendered: Rendered, zoom: float = 1.25) -> tuple[list[np.ndarray], np.ndarray]:
    """``rendered`` (drawn without camera shake) as another camera shows it: the athlete before
    another scene (the plate upside down: sky below, grass above), the picture zoomed ``zoom``
    times about its centre; and the joints where that shot shows them."""
    plate = rendered.clip.background
    height, width = plate.shape[:2]
    scene = cv2.flip(plate, 0)
    warp = np.array([[zoom, 0.0, (1 - zoom) * width / 2], [0.0, zoom, (1 - zoom) * height / 2]])
    frames = []
    for frame in rendered.frames:
        athlete = np.abs(frame.astype(np.int16) - plate).max(axis=2) > 12
        composed = np.where(athlete[..., None], frame, scene).astype(np.uint8)
        frames.append(cv2.warpAffine(composed, warp, (width, height), flags=cv2.INTER_LINEAR))
    joints = (rendered.clip.joints - [width / 2, height / 2]) * zoom + [width / 2, height / 2]
    return frames, joints


@pytest.fixture(scope="session")
def reference_clip() -> Rendered:
    return render(motion="golf", noise=2.0, seed=1)


@pytest.fixture(scope="session")
def labelled_reference(reference_clip: Rendered) -> Reference:
    reference, _ = build_reference(
        reference_clip.frames,
        fps=reference_clip.clip.fps,
        background=reference_clip.clip.background,
    )
    reference.labels = {
        int(k): reference_clip.clip.joints[int(k)] for k in reference.keyframes.indices
    }
    return reference


@pytest.fixture(scope="session")
def trial_clip() -> Rendered:
    return render(motion="golf", noise=2.0, shake_px=0.5, seed=2)


@pytest.fixture(scope="session")
def slow_trial_clip() -> Rendered:
    swing = SwingParams(backswing_s=1.0, downswing_s=0.33)
    return render(motion="golf", swing=swing, noise=2.0, seed=3)


def pck(
    estimate: np.ndarray, truth: np.ndarray, share: float, joints: list[int] | None = None
) -> float:
    """Share of ``joints`` (default all) within ``share`` of the true torso length (neck to
    pelvis) of their true position."""
    torso = np.linalg.norm(truth[:, 1] - truth[:, 8], axis=1)
    error = np.linalg.norm(estimate - truth, axis=2)
    if joints is not None:
        error = error[:, joints]
    return float((error < share * torso[:, None]).mean())
