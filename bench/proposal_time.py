"""What proposing a reference's key frames costs, clip by clip, beside another checkout.

    .venv/bin/python bench/proposal_time.py [--clips NAME ...] [--repeats 3] [--against DIR]

For the sample clip and every clip of ``../shared/data/real/``, times
:func:`coach_core.reference.build_reference_video` (decode, background, silhouettes, the
thesis's key-frame rule) as the service's reference job runs it, each run in a fresh process.
Prints the median seconds per clip, the same per 10 s of video (target: under 5 s), and their
median over the clips. ``--against DIR`` runs a second checkout (a baseline, for example
``git worktree add /tmp/base <commit>``) alternately with this one, run by run, each going
first in turn, and prints the ratio of the medians and whether both proposed the same key
frames. Each run checks that it imported the engine of the checkout it was meant for. The
times include each fresh process's first use of its libraries, as a worker's first job does.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _trees import checkouts, in_turn, run_in  # noqa: E402

DATA = HERE.parent.parent / "shared" / "data"


def run_once(tree: Path, video: Path) -> dict[str, object]:
    """One proposal of ``video`` by the checkout ``tree``, in a process of its own (which
    must have imported that checkout's engine, not another one installed)."""
    return run_in(tree, Path(__file__), "--worker", str(video.resolve()))


def worker(video: Path) -> None:
    import time

    import coach_core
    from coach_core.reference import build_reference_video
    from coach_core.video import probe_video

    start = time.perf_counter()
    reference = build_reference_video(video)
    seconds = time.perf_counter() - start
    duration = probe_video(video).duration_s
    keys = [int(k) for k in reference.keyframes.indices]
    engine = str(Path(coach_core.__file__).resolve())
    print(json.dumps({"seconds": seconds, "duration": duration, "keys": keys, "engine": engine}))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", default=str(DATA / "real"))
    parser.add_argument("--sample", default=str(DATA / "golf_swing_dtl_30fps.mp4"))
    parser.add_argument("--clips", nargs="*", help="only these clip names")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--against", type=Path, help="a second checkout, run alternately")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        worker(args.worker)
        return
    # Here, not at the top: a worker imports the checkout it times, which may lack what the
    # other benches use.
    from real_clips import development_clips

    _, videos = development_clips(Path(args.data), Path(args.sample), args.clips)
    trees = checkouts(args.against)
    header = f"{'clip':<34} {'video':>6} {'this':>7} {'per 10 s':>9}"
    if args.against:
        header += f" {'against':>8} {'per 10 s':>9} {'ratio':>6}  same keys"
    print(header)
    per_10s: dict[str, list[float]] = {name: [] for name, _ in trees}
    ratios = []
    for video in videos:
        runs: dict[str, list[dict[str, object]]] = {name: [] for name, _ in trees}
        for repeat in range(args.repeats):
            # Each tree goes first in turn (the first run of a clip reads it from disk).
            for name, tree in in_turn(trees, repeat):
                runs[name].append(run_once(tree, video))
        duration = float(runs["this"][0]["duration"])  # type: ignore[arg-type]
        medians = {
            name: statistics.median(float(r["seconds"]) for r in rs)  # type: ignore[arg-type]
            for name, rs in runs.items()
        }
        line = f"{video.name:<34} {duration:5.1f}s {medians['this']:6.2f}s"
        line += f" {10 * medians['this'] / duration:8.2f}s"
        per_10s["this"].append(10 * medians["this"] / duration)
        if args.against:
            same = runs["this"][0]["keys"] == runs["against"][0]["keys"]
            ratio = medians["this"] / medians["against"]
            ratios.append(ratio)
            per_10s["against"].append(10 * medians["against"] / duration)
            line += f" {medians['against']:7.2f}s {10 * medians['against'] / duration:8.2f}s"
            line += f" {ratio:5.2f}x  {'yes' if same else 'NO'}"
        print(line, flush=True)
    this = statistics.median(per_10s["this"])
    summary = f"per 10 s of video, median over {len(videos)} clips: this {this:.2f} s"
    if args.against:
        summary += (
            f", against {statistics.median(per_10s['against']):.2f} s; "
            f"ratio this / against: median {statistics.median(ratios):.2f}x"
        )
    print(summary + " (target: under 5 s)")


if __name__ == "__main__":
    main()
