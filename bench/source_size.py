"""What a large source costs per frame: the same swing tracked from 480p, 1080p and edited-size
files.

    .venv/bin/python bench/source_size.py [--repeats 5] [--seconds 4]

Renders one synthetic swing at 360x640, at 1080x1920 (portrait, as phones film a swing; H.264
files, as phones write them) and at 962x1710 (a phone clip cropped in an editor: not a whole
multiple of the working size), proposes key frames on the small one and labels them from
the renderer's truth, then tracks each file against that reference, alternately, ``--repeats``
times. Both are tracked at the 640 px working size, so what differs is decoding the source and
bringing it to that size. Prints the median milliseconds per frame of each, the cost by stage,
and their ratio (target: 1080p at most 1.2x the 480p cost per frame).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import coach_core
from coach_core.reference import build_reference_video, track_video
from coach_core.synthetic import render_clip
from coach_core.tracking import StageTimes
from coach_core.video import write_video

SIZES = {"480p": (360, 640), "1080p": (1080, 1920), "edited": (962, 1710)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="source-size-"))
    clips = {}
    for name, (width, height) in SIZES.items():
        clip, frames = render_clip(width=width, height=height, duration_s=args.seconds, seed=2,
                                   keep_frames=False, loop=True)  # fmt: skip
        write_video(folder / f"{name}.mp4", frames, clip.fps)
        clips[name] = clip
    truth, frames = render_clip(width=360, height=640, seed=1, keep_frames=False)
    write_video(folder / "reference.mp4", frames, truth.fps)
    reference = build_reference_video(folder / "reference.mp4")
    labels = {int(k): truth.joints[int(k)] for k in reference.keyframes.indices}
    reference = dataclasses.replace(reference, labels=labels)
    per_frame: dict[str, list[float]] = {name: [] for name in SIZES}
    stages: dict[str, list[dict[str, float]]] = {name: [] for name in SIZES}
    for _ in range(args.repeats):
        for name in SIZES:
            timings = StageTimes()
            start = time.perf_counter()
            result = track_video(folder / f"{name}.mp4", reference, timings=timings)
            n = result.joints.shape[0]
            per_frame[name].append(1000 * (time.perf_counter() - start) / n)
            stages[name].append({k: 1000 * v / n for k, v in timings.seconds.items()})
    for name in SIZES:
        cost = statistics.median(per_frame[name])
        by_stage = {
            stage: statistics.median(s[stage] for s in stages[name]) for stage in stages[name][0]
        }
        parts = ", ".join(f"{stage} {ms:.1f}" for stage, ms in by_stage.items())
        print(f"{name:>6} ({SIZES[name][0]}x{SIZES[name][1]}): {cost:.1f} ms a frame, median of "
              f"{args.repeats} (range {min(per_frame[name]):.1f}-{max(per_frame[name]):.1f}); "
              f"by stage (ms): {parts}")  # fmt: skip
    print(f"engine: {Path(coach_core.__file__).parent.parent}")
    ratio = statistics.median(per_frame["1080p"]) / statistics.median(per_frame["480p"])
    edited = statistics.median(per_frame["edited"]) / statistics.median(per_frame["480p"])
    print(f"1080p / 480p per frame: {ratio:.2f}x (target at most 1.2x); edited / 480p: "
          f"{edited:.2f}x")  # fmt: skip


if __name__ == "__main__":
    main()
