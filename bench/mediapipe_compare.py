"""Speed and agreement against MediaPipe Pose on the real sample clip, side by side in one run.

    .venv/bin/python bench/mediapipe_compare.py [VIDEO] [--repeats 3] [--against DIR]

Creates (once) a virtualenv with mediapipe==0.10.14 under bench/.venv-mediapipe (MediaPipe pulls
its own OpenCV build, so it cannot share the project's environment), then on the same clip:

1. runs MediaPipe Pose, model complexity 1, and measures its frames/s (decode + inference);
2. proposes the clip's key frames with the engine and labels them from MediaPipe's landmarks;
3. tracks every frame with the engine and measures its frames/s (decode, background estimate,
   silhouettes, matching, transfer, refinement: everything a trial costs), split by stage;
4. compares the engine's joints with MediaPipe's per-frame landmarks: PCK@0.2 of MediaPipe's
   torso length, per joint, worst joints named.

Prints medians over the repeats and the ratio; writes the labelled reference folder, the joints
and an overlay video to bench/out/sample/.

``--against DIR`` also tracks the same clip against the same reference with a second checkout
(a baseline, for example ``git worktree add /tmp/base <commit>``), in one process as in step 3,
alternately with this one, each run in a fresh process and each tree going first in turn, and
prints both trees' frames/s, their ratio and each one's ratio to MediaPipe. Each run checks that
it imported the engine of the checkout it was meant for.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from _trees import in_turn, run_in

from coach_core.documents import joints_document as result_document
from coach_core.pipeline import write_overlay
from coach_core.reference import Reference, build_reference_video, save_reference, track_video
from coach_core.skeleton import JOINT_NAMES
from coach_core.tracking import StageTimes

HERE = Path(__file__).resolve().parent
DEFAULT_VIDEO = HERE.parent.parent / "shared" / "data" / "golf_swing_dtl_30fps.mp4"
MEDIAPIPE = "mediapipe==0.10.14"


def mediapipe_python() -> Path:
    override = os.environ.get("MEDIAPIPE_PYTHON")
    if override:
        return Path(override)
    venv = HERE / ".venv-mediapipe"
    python = venv / "bin" / "python"
    if not python.exists():
        print(f"creating {venv} with {MEDIAPIPE} (once)...", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "--quiet", MEDIAPIPE], check=True)
    return python


def run_mediapipe(video: Path, repeats: int) -> dict[str, Any]:
    completed = subprocess.run(
        [str(mediapipe_python()), str(HERE / "_mediapipe_pose.py"), str(video), str(repeats)],
        check=True,
        capture_output=True,
        text=True,
    )
    result: dict[str, Any] = json.loads(completed.stdout.strip().splitlines()[-1])
    return result


def mediapipe_labels(
    joints: np.ndarray, visibility: np.ndarray, keys: list[int]
) -> dict[int, np.ndarray]:
    """Key-frame labels from MediaPipe's landmarks, a joint it calls not visible left out."""
    labels = {}
    for k in keys:
        frame = joints[min(k, joints.shape[0] - 1)].copy()
        frame[visibility[min(k, visibility.shape[0] - 1)] < 0.3] = np.nan
        labels[k] = frame
    return labels


def mediapipe_reference(
    video: Path, joints: np.ndarray, visibility: np.ndarray, out: Path
) -> tuple[Reference, float]:
    """The clip's key frames proposed and labelled from MediaPipe, saved to ``out/reference``;
    and the seconds the proposal took."""
    start = time.perf_counter()
    reference = build_reference_video(video)
    seconds = time.perf_counter() - start
    keys = [int(k) for k in reference.keyframes.indices]
    reference.labels = mediapipe_labels(joints, visibility, keys)
    save_reference(reference, out / "reference")
    return reference, seconds


def track_worker(reference_dir: Path, video: Path) -> None:
    """One timed tracking run in this process (``--against``'s side-by-side runs)."""
    import coach_core
    from coach_core.reference import load_reference

    reference = load_reference(reference_dir)
    start = time.perf_counter()
    result = track_video(video, reference, pipeline=False)
    seconds = time.perf_counter() - start
    engine = str(Path(coach_core.__file__).resolve())
    print(json.dumps({"fps": result.joints.shape[0] / seconds, "engine": engine}))


def track_in(tree: Path, reference_dir: Path, video: Path) -> float:
    """Frames/s of one tracking run by the checkout ``tree``, in a fresh process that must have
    imported that checkout's engine."""
    result = run_in(
        tree, Path(__file__), "--track-worker", str(reference_dir.resolve()), str(video.resolve())
    )
    return float(result["fps"])


def side_by_side(baseline: Path, reference_dir: Path, video: Path, repeats: int, mp: float) -> None:
    trees = {"this tree": HERE.parent, "baseline": baseline.resolve()}
    rates: dict[str, list[float]] = {name: [] for name in trees}
    for run in range(repeats):
        for name in in_turn(list(trees), run):
            rates[name].append(track_in(trees[name], reference_dir, video))
    print(f"\n== side by side, one process, fresh process per run ({repeats} runs each) ==")
    for name, values in rates.items():
        median = statistics.median(values)
        print(f"{name:<9} {median:7.1f} frames/s   runs {[round(r, 1) for r in values]}   "
              f"{median / mp:.2f}x MediaPipe")  # fmt: skip
    ratio = statistics.median(rates["this tree"]) / statistics.median(rates["baseline"])
    print(f"this tree / baseline: {ratio:.2f}x")


def main() -> None:
    if len(sys.argv) == 4 and sys.argv[1] == "--track-worker":
        track_worker(Path(sys.argv[2]), Path(sys.argv[3]))
        return
    parser = argparse.ArgumentParser()
    parser.add_argument("video", nargs="?", default=str(DEFAULT_VIDEO))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=str(HERE / "out" / "sample"))
    parser.add_argument("--against", type=Path, help="a baseline checkout, timed beside this one")
    args = parser.parse_args()
    video = Path(args.video)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"clip: {video}")

    mp = run_mediapipe(video, args.repeats)
    mp_joints = np.array(
        [[[np.nan, np.nan] if p[0] is None else p for p in frame] for frame in mp["joints"]],
        dtype=float,
    )
    mp_visibility = np.asarray(mp["visibility"])

    reference, reference_seconds = mediapipe_reference(video, mp_joints, mp_visibility, out)
    keys = [int(k) for k in reference.keyframes.indices]

    rates, result, serial = [], None, StageTimes()
    for _ in range(args.repeats):
        timings = StageTimes()
        start = time.perf_counter()
        result = track_video(video, reference, timings=timings, pipeline=False)
        rates.append(result.joints.shape[0] / (time.perf_counter() - start))
        serial = timings
    assert result is not None
    # The same runs with decoding and silhouettes in a second thread (stages then overlap).
    piped = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        track_video(video, reference, pipeline=True)
        piped.append(result.joints.shape[0] / (time.perf_counter() - start))
    # And in a second process (the service's way): its server process starts once per
    # tracking process, timed apart; then as many runs.
    start = time.perf_counter()
    track_video(video, reference, pipeline="process")
    first_split = result.joints.shape[0] / (time.perf_counter() - start)
    split = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        track_video(video, reference, pipeline="process")
        split.append(result.joints.shape[0] / (time.perf_counter() - start))
    (out / "joints.json").write_text(json.dumps(result_document(result)))
    write_overlay(str(video), result, str(out / "overlay.mp4"))

    ours = statistics.median(rates)
    theirs = statistics.median(mp["fps_runs"])
    n = result.joints.shape[0]
    print(
        f"\nframes: {n}; key frames proposed: {len(keys)} {keys} "
        f"(reference built in {reference_seconds:.1f} s, once per reference)"
    )
    print(f"\n== speed (frames/s, median of {args.repeats} runs, same clip and machine) ==")
    mp_runs = [round(r, 1) for r in mp["fps_runs"]]
    print(f"MediaPipe Pose (complexity 1): {theirs:7.1f}   runs {mp_runs}")
    print(f"key-framed silhouette engine:  {ours:7.1f}   runs {[round(r, 1) for r in rates]}")
    print(f"ratio engine / MediaPipe:      {ours / theirs:7.2f}x")
    print(
        f"engine, two-thread pipeline:   {statistics.median(piped):7.1f}   "
        f"runs {[round(r, 1) for r in piped]}"
    )
    print(
        f"engine, two-process pipeline:  {statistics.median(split):7.1f}   "
        f"runs {[round(r, 1) for r in split]} ({statistics.median(split) / theirs:.2f}x "
        f"MediaPipe; {first_split:.1f} on the first run, which starts its server process)"
    )
    print("\ncost by stage, last single-threaded run (ms per frame):")
    for stage, seconds in serial.seconds.items():
        print(f"  {stage:<22} {seconds / n * 1000:6.2f}")
    print(f"  {'total':<22} {sum(serial.seconds.values()) / n * 1000:6.2f}")

    torso = np.linalg.norm(mp_joints[:, 1] - mp_joints[:, 8], axis=1)
    error = np.linalg.norm(result.joints - mp_joints, axis=2)
    valid = np.isfinite(error) & np.isfinite(torso)[:, None]
    within = (error < 0.2 * torso[:, None]) & valid
    overall = within.sum() / valid.sum()
    print("\n== agreement with MediaPipe's per-frame landmarks (PCK@0.2 of its torso length) ==")
    print(
        f"all joints: {100 * overall:.1f}%   (frames where MediaPipe found a pose: "
        f"{int(np.isfinite(torso).sum())}/{n})"
    )
    tracked_only = np.ones(n, dtype=bool)
    tracked_only[keys] = False
    share = within[tracked_only].sum() / valid[tracked_only].sum()
    print(f"frames that are not key frames (whose labels are MediaPipe's own): {100 * share:.1f}%")
    per_joint = within.sum(axis=0) / np.maximum(valid.sum(axis=0), 1)
    order = np.argsort(per_joint)
    for j in order:
        print(
            f"  {JOINT_NAMES[j]:<15} {100 * per_joint[j]:5.1f}%   "
            f"median error {np.nanmedian(error[:, j]):5.1f} px"
        )
    worst = ", ".join(JOINT_NAMES[j] for j in order[:3])
    print(f"worst joints: {worst}")
    print(f"\nwritten: {out}/reference (labels.json from MediaPipe), joints.json, overlay.mp4")
    if args.against is not None:
        side_by_side(args.against, out / "reference", video, args.repeats, theirs)


if __name__ == "__main__":
    main()
