"""The engine's inner kernels timed on the sample clip's own data, beside another checkout.

    .venv/bin/python bench/kernels.py [VIDEO] [--repeats 3] [--against DIR]

From the clip (the real sample clip by default), once, in this process: 24 frames spread over
it at the working size (the stack a background estimate takes), the Canny edge pixels of every
tenth frame, and the silhouette descriptors of the key frames its reference proposes. Then, each
run in a fresh process, it times on those same inputs:

- ``temporal_median``: the median of the 24 frames;
- ``abs_diff_max``: their differences from that median;
- ``estimate_background``: the whole plate from the 24 frames;
- ``point_costs`` and ``greedy_match``: every pair of key frames (as the proposal compares them);
- ``_grid_sample``: the edge points kept of each frame's edge pixels, 200 and 320 of them.

Prints the median milliseconds per call of each. ``--against DIR`` runs a second checkout (for
example ``git worktree add /tmp/base <commit>``) alternately with this one, each going first
in turn. It prints the ratio of the medians and whether both gave the same output to the bit
(a digest of every result).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pickle
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _trees import checkouts, in_turn, run_in  # noqa: E402

DEFAULT_VIDEO = HERE.parent.parent / "shared" / "data" / "golf_swing_dtl_30fps.mp4"
KERNELS = [
    "temporal_median", "abs_diff_max", "estimate_background", "point_costs", "greedy_match",
    "_grid_sample",
]  # fmt: skip


def inputs(video: Path) -> dict[str, Any]:
    """What every kernel is timed on, made once by this checkout."""
    import cv2
    import numpy as np

    from coach_core.reference import build_reference_video
    from coach_core.video import WORKING_SIZE, read_video, sample_indices

    _, frames = read_video(video, max_side=WORKING_SIZE)
    stack = np.stack([frames[i] for i in sample_indices(len(frames), 24)])
    edges = [np.nonzero(cv2.Canny(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), 50, 150)) for f in frames]
    reference = build_reference_video(video)
    return {
        "stack": stack,
        "edges": [(xs, ys) for ys, xs in edges[::10]],
        "descriptors": list(reference.descriptors.values()),
    }


def worker(data_path: Path) -> None:
    import numpy as np

    import coach_core
    from coach_core.background import abs_diff_max, estimate_background, temporal_median
    from coach_core.shape_matching import greedy_match, point_costs
    from coach_core.silhouettes import _grid_sample

    data = pickle.loads(data_path.read_bytes())
    stack, descriptors = data["stack"], data["descriptors"]
    pairs = [(a, b) for a in descriptors for b in descriptors]
    median = temporal_median(stack)
    costs = [point_costs(a, b) for a, b in pairs]
    calls: dict[str, Callable[[], list[Any]]] = {
        "temporal_median": lambda: [temporal_median(stack)],
        "abs_diff_max": lambda: [abs_diff_max(stack, median)],
        "estimate_background": lambda: list(estimate_background(stack)),
        "point_costs": lambda: [point_costs(a, b) for a, b in pairs],
        "greedy_match": lambda: [part for c in costs for part in greedy_match(c, 0.45)],
        "_grid_sample": lambda: [
            _grid_sample(xs, ys, n) for xs, ys in data["edges"] for n in (200, 320)
        ],
    }
    # Calls per timing, where a timing makes more than one.
    counts = {"point_costs": len(pairs), "greedy_match": len(costs)}
    counts["_grid_sample"] = 2 * len(data["edges"])
    out: dict[str, Any] = {"engine": str(Path(coach_core.__file__).resolve())}
    for name in KERNELS:
        results = calls[name]()  # once untimed: caches, first use of the libraries
        digest = hashlib.sha256()
        for result in results:
            digest.update(np.ascontiguousarray(result).tobytes())
        times = []
        for _ in range(5):
            start = time.perf_counter()
            calls[name]()
            times.append(time.perf_counter() - start)
        out[name] = {
            "ms": 1000 * statistics.median(times) / counts.get(name, 1),
            "digest": digest.hexdigest(),
        }
    print(json.dumps(out))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("video", nargs="?", default=str(DEFAULT_VIDEO))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--against", type=Path, help="a second checkout, run alternately")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        worker(args.worker)
        return
    trees = checkouts(args.against)
    with tempfile.TemporaryDirectory() as folder:
        data_path = Path(folder) / "inputs.pickle"
        data_path.write_bytes(pickle.dumps(inputs(Path(args.video))))
        runs: dict[str, list[dict[str, Any]]] = {name: [] for name, _ in trees}
        for run in range(args.repeats):
            for name, tree in in_turn(trees, run):
                runs[name].append(run_in(tree, Path(__file__), "--worker", str(data_path)))
    print(f"clip: {args.video}; ms per call, median of {args.repeats} runs (each of 5 timings)")
    header = f"{'kernel':<22} {'this':>9}"
    if args.against:
        header += f" {'against':>9} {'ratio':>7}  same output"
    print(header)
    for kernel in KERNELS:
        this = statistics.median(r[kernel]["ms"] for r in runs["this"])
        line = f"{kernel:<22} {this:9.3f}"
        if args.against:
            other = statistics.median(r[kernel]["ms"] for r in runs["against"])
            digests = {r[kernel]["digest"] for rs in runs.values() for r in rs}
            line += f" {other:9.3f} {this / other:6.2f}x  {'yes' if len(digests) == 1 else 'no'}"
        print(line)


if __name__ == "__main__":
    main()
