"""Peak memory tracking a long high-resolution trial.

    .venv/bin/python bench/memory.py [--seconds 60]

Renders a 60 s 1280x720 synthetic trial (repeated swings) and a short reference at the same
size to bench/out/memory/, labels the reference's key frames from the renderer's truth, then
tracks the trial in a fresh process per setting and prints that process's peak RSS, next to the
RSS of a process that only imports the engine (the floor). Target: under 400 MB at the default
working resolution.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHILD = r"""
import json, sys, time
from coach_core.reference import load_reference, track_video
mode, video, reference_dir, max_side = sys.argv[1:5]
if mode == "track":
    reference = load_reference(reference_dir)
    start = time.perf_counter()
    result = track_video(video, reference, max_side=None if max_side == "none" else int(max_side))
    seconds = time.perf_counter() - start
    frames = result.joints.shape[0]
else:
    seconds, frames = 0.0, 0
# VmHWM, not ru_maxrss: the latter carries the parent's peak across exec.
with open("/proc/self/status") as status:
    peak_mb = next(int(l.split()[1]) for l in status if l.startswith("VmHWM")) / 1024
print(json.dumps({"peak_mb": peak_mb, "seconds": seconds, "frames": frames}))
"""


def child(mode: str, video: Path, reference: Path, max_side: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, mode, str(video), str(reference), max_side],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    from coach_core.reference import build_reference, save_reference
    from coach_core.synthetic import render_clip, write_clip
    from coach_core.video import working_scale

    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    out = HERE / "out" / "memory"
    out.mkdir(parents=True, exist_ok=True)
    width, height = 1280, 720
    trial = out / f"trial_{int(args.seconds)}s_{width}x{height}.mp4"
    if not trial.exists():
        print(f"rendering {trial.name}...", flush=True)
        write_clip(trial, motion="golf", width=width, height=height, duration_s=args.seconds,
                   loop=True, shake_px=0.5, seed=2)  # fmt: skip
    reference_dir = out / "reference"
    max_side = 640
    scale = working_scale(width, height, max_side)
    clip, stream = render_clip("golf", width=width, height=height, seed=1)
    import cv2

    frames = [cv2.resize(f, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) for f in stream]
    reference, _ = build_reference(frames, fps=clip.fps, scale=scale)
    reference.size = (width, height)
    reference.labels = {int(k): clip.joints[int(k)] for k in reference.keyframes.indices}
    save_reference(reference, reference_dir)

    floor = child("import", trial, reference_dir, "none")
    print(f"\ntrial: {trial.name}  ({args.seconds:.0f} s, {width}x{height})")
    print(f"{'setting':<34} {'peak RSS':>9} {'frames/s':>9}")
    print(f"{'import only (floor)':<34} {floor['peak_mb']:7.0f} MB")
    result = child("track", trial, reference_dir, str(max_side))
    rate = result["frames"] / result["seconds"]
    print(f"{f'track, working side {max_side} px':<34} {result['peak_mb']:7.0f} MB {rate:9.1f}")
    full = child("track", trial, reference_dir, "none")
    full_rate = full["frames"] / full["seconds"]
    print(
        f"{'track, full 1280x720':<34} {full['peak_mb']:7.0f} MB {full_rate:9.1f}  "
        "(reference at 640 px: joints only, for the memory figure)"
    )
    verdict = "meets" if result["peak_mb"] < 400 else "misses"
    print(
        f"\ntarget peak RSS < 400 MB at the default working resolution: {verdict} "
        f"({result['peak_mb']:.0f} MB, {result['frames']} frames)"
    )


if __name__ == "__main__":
    main()
