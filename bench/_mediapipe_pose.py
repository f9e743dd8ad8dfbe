"""Run MediaPipe Pose over a video; runs inside the benchmark's own MediaPipe virtualenv.

Prints one JSON object: per-frame landmarks mapped to the project's 15 joints, their
visibility, and the frames per second measured here (decode + inference, model load excluded).
Only mediapipe, cv2 and numpy are imported: this file never imports the project.
"""

from __future__ import annotations

import json
import sys
import time

import cv2
import mediapipe as mp
import numpy as np

# MediaPipe landmark indices for the 15 joints, in the project's order; a pair is a midpoint.
MAPPING = [
    (7, 8),  # head: between the ears
    (11, 12),  # neck: between the shoulders
    12,
    14,
    16,  # right shoulder, elbow, wrist
    11,
    13,
    15,  # left shoulder, elbow, wrist
    (23, 24),  # pelvis: between the hips
    24,
    26,
    28,  # right hip, knee, ankle
    23,
    25,
    27,  # left hip, knee, ankle
]


def main(path: str, repeats: int) -> None:
    pose_cls = mp.solutions.pose.Pose
    best = None
    rates = []
    for _ in range(repeats):
        capture = cv2.VideoCapture(path)
        joints, visibility = [], []
        with pose_cls(model_complexity=1, static_image_mode=False) as pose:
            ok, frame = capture.read()
            pose.process(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))  # warm up: model load
            capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            start = time.perf_counter()
            while True:
                ok, frame = capture.read()
                if not ok:
                    break
                height, width = frame.shape[:2]
                result = pose.process(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
                if result.pose_landmarks is None:
                    joints.append([[None, None]] * 15)
                    visibility.append([0.0] * 15)
                    continue
                marks = result.pose_landmarks.landmark
                xy = np.array([[m.x * width, m.y * height] for m in marks])
                vis = np.array([m.visibility for m in marks])
                row, row_vis = [], []
                for entry in MAPPING:
                    index = list(entry) if isinstance(entry, tuple) else [entry]
                    row.append(xy[index].mean(axis=0).round(2).tolist())
                    row_vis.append(float(vis[index].min()))
                joints.append(row)
                visibility.append(row_vis)
            elapsed = time.perf_counter() - start
        capture.release()
        rates.append(len(joints) / elapsed)
        best = (joints, visibility)
    assert best is not None
    print(json.dumps({"joints": best[0], "visibility": best[1], "fps_runs": rates}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 1)
