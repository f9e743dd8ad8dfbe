"""Tracking accuracy on synthetic swings with known joints.

    .venv/bin/python bench/accuracy.py

A reference swing is rendered, its proposed key frames are labelled from the renderer's truth,
and trials are tracked: at the reference's tempo, slower and faster, with sensor noise and camera
shake; each with the background plate given and with the background estimated from the trial
itself (reference and trial alike). Prints PCK@0.1 and PCK@0.2 of the torso length, the wrists'
PCK@0.2 and the mean error per joint, and the change against the same-tempo trial.
"""

from __future__ import annotations

import numpy as np

from coach_core.reference import build_reference, track_frames
from coach_core.skeleton import JOINT_INDEX, JOINT_NAMES
from coach_core.synthetic import SwingParams, render_clip

TRIALS = [
    ("same tempo", 1.0, 2),
    ("slower (x1.33)", 1.33, 3),
    ("faster (x0.8)", 0.8, 4),
]


def scores(estimate: np.ndarray, truth: np.ndarray) -> dict[str, float | np.ndarray]:
    torso = np.linalg.norm(truth[:, 1] - truth[:, 8], axis=1)
    error = np.linalg.norm(estimate - truth, axis=2)
    wrists = [JOINT_INDEX["right_wrist"], JOINT_INDEX["left_wrist"]]
    return {
        "pck10": float((error < 0.1 * torso[:, None]).mean()),
        "pck20": float((error < 0.2 * torso[:, None]).mean()),
        "wrists20": float((error[:, wrists] < 0.2 * torso[:, None]).mean()),
        "per_joint": error.mean(axis=0),
    }


def main() -> None:
    reference_clip, stream = render_clip("golf", noise=2.0, seed=1)
    reference_frames = list(stream)
    for mode in ("plate", "estimated"):
        plate = reference_clip.background if mode == "plate" else None
        reference, _ = build_reference(reference_frames, fps=reference_clip.fps, background=plate)
        reference.labels = {
            int(k): reference_clip.joints[int(k)] for k in reference.keyframes.indices
        }
        print(f"\n== background {mode}; {len(reference.keyframes.indices)} key frames ==")
        print(f"{'trial':<16} {'PCK@0.1':>8} {'PCK@0.2':>8} {'wrists@0.2':>11} {'vs same':>8}")
        baseline = None
        per_joint = []
        for name, tempo, seed in TRIALS:
            swing = SwingParams(backswing_s=0.75 * tempo, downswing_s=0.25 * tempo)
            clip, frames = render_clip("golf", swing=swing, noise=2.0, shake_px=0.5, seed=seed)
            trial_frames = list(frames)
            result = track_frames(
                reference,
                trial_frames,
                fps=clip.fps,
                size=clip.size,
                background=clip.background if mode == "plate" else None,
                background_samples=None if mode == "plate" else trial_frames[::2],
            )
            s = scores(result.joints, clip.joints)
            baseline = s["pck20"] if baseline is None else baseline
            change = 100 * (s["pck20"] - baseline)
            print(
                f"{name:<16} {100 * s['pck10']:7.1f}% {100 * s['pck20']:7.1f}% "
                f"{100 * s['wrists20']:10.1f}% {change:+7.1f}"
            )
            per_joint.append(s["per_joint"])
        mean_error = np.mean(per_joint, axis=0)
        print("mean error per joint (px, over the three trials; body height 374 px):")
        print(
            "  " + ", ".join(f"{n} {e:.1f}" for n, e in zip(JOINT_NAMES, mean_error, strict=True))
        )


if __name__ == "__main__":
    main()
