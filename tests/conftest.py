"""Shared synthetic data: every test makes its own clips with the project's renderer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from coach_core.reference import Reference, build_reference
from coach_core.synthetic import SwingParams, SyntheticClip, render_clip


@dataclass
class Rendered:
    clip: SyntheticClip
    frames: list[np.ndarray]


def render(**kwargs: object) -> Rendered:
    clip, frames = render_clip(**kwargs)  # type: ignore[arg-type]
    return Rendered(clip, list(frames))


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
