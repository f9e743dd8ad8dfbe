"""How far the figures of ``bench/real_clips.py`` move with a change that should not matter.

    .venv/bin/python bench/real_clips_noise.py [--counts 20 24 32 40 48] [--clips NAME ...]
                                               [--out bench/out/noise] [--reuse]

A trial's background is estimated from frames sampled over it (``track_video``'s
``background_frames``, 24 by default). Which frames, and how many, should not change where the
events fall; in practice every silhouette changes a little, and with it the joints and the
events near a tolerance's edge. So ``bench/real_clips.py`` is run once per count of samples
(``--background-frames``), each into its own folder under ``--out`` (MediaPipe's landmarks
copied from the plain run's folder, ``bench/out/real``, where it has them), and its totals are
printed per count, then their least, median and largest value: the band within which a change
of the analysis moves a figure by chance. Clips whose top or impact is hit in some runs and
missed in others are named. ``--reuse`` re-assesses the joints each run tracked before (as
``bench/real_clips.py --reuse`` does): a change of the event logic alone, judged on all of them.
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: The totals read off a run's summary, and the pattern each is read with.
TOTALS: tuple[tuple[str, str], ...] = (
    ("top", r"^tracked  : top (\d+)/"),
    ("impact", r"^tracked  : top \d+/\d+, impact (\d+)/"),
    ("tempo", r"^tracked  : .*tempo (\d+)/"),
    ("address", r"^tracked  : .*address median \|error\| ([\d.]+)"),
    ("finish", r"^tracked  : .*finish ([\d.]+) frames"),
    ("agreement median", r"^agreement .*median ([\d.]+)%"),
    ("agreement worst", r"^agreement .*worst ([\d.]+)%"),
    ("slowed copy tempo off", r"^2x slowed copy, tracked: .*\(([-+\d.]+)%\)"),
)
ROW = re.compile(r"^(\S+\.mp4)\s+\d+\s+\S+\s+(\S+)\s+(\S+)\s")


def run(count: int, out: Path, clips: list[str] | None, reuse: bool) -> str:
    """The summary ``bench/real_clips.py`` prints with ``count`` background samples (the
    joints it tracked before re-assessed, with ``reuse``)."""
    plain = HERE / "out" / "real"
    for cache in plain.glob("*/mediapipe.json"):
        target = out / cache.parent.name / cache.name
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(cache, target)
    command = [sys.executable, str(HERE / "real_clips.py"), "--out", str(out)]
    command += ["--background-frames", str(count)]
    if clips:
        command += ["--clips", *clips]
    if reuse:
        command.append("--reuse")
    done = subprocess.run(command, capture_output=True, text=True)
    log = out / ("reuse.log" if reuse else "run.log")  # a re-assessment keeps the run's own log
    log.write_text(done.stdout + done.stderr)
    if done.returncode != 0:
        raise SystemExit(f"real_clips.py with {count} samples failed; see {log}")
    return done.stdout.split("== summary ==", 1)[-1]


def totals(summary: str) -> dict[str, float]:
    found: dict[str, float] = {}
    for name, pattern in TOTALS:
        match = re.search(pattern, summary, re.MULTILINE)
        if match:
            found[name] = float(match.group(1))
    return found


def hits(summary: str) -> dict[str, tuple[bool, bool]]:
    """Each labelled clip's top and impact: hit or not (a miss is marked ``!``)."""
    rows: dict[str, tuple[bool, bool]] = {}
    for line in summary.splitlines():
        match = ROW.match(line)
        if match and match.group(2) != "-":
            rows[match.group(1)] = (
                not match.group(2).endswith("!"),
                not match.group(3).endswith("!"),
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--counts", type=int, nargs="+", default=[20, 24, 32, 40, 48])
    parser.add_argument("--clips", nargs="*", help="only these clip names")
    parser.add_argument("--out", type=Path, default=HERE / "out" / "noise")
    parser.add_argument(
        "--reuse", action="store_true",
        help="re-assess the joints each count's run tracked before: a change of the event "
        "logic judged on every run's joints",
    )  # fmt: skip
    args = parser.parse_args()
    if any(count < 3 for count in args.counts):
        parser.error("--counts: a background needs at least 3 samples")
    runs: dict[int, tuple[dict[str, float], dict[str, tuple[bool, bool]]]] = {}
    for count in args.counts:
        print(f"running bench/real_clips.py --background-frames {count} ...", flush=True)
        summary = run(count, args.out / f"samples-{count}", args.clips, args.reuse)
        runs[count] = (totals(summary), hits(summary))

    width = max(len(name) for name, _ in TOTALS)
    print(f"\n{'background samples':<{width}} " + " ".join(f"{c:>6}" for c in runs), end="")
    print(f" | {'least':>6} {'median':>6} {'most':>6}")
    for name, _ in TOTALS:
        values = [runs[c][0].get(name) for c in runs]
        shown = " ".join(f"{v:>6g}" if v is not None else f"{'-':>6}" for v in values)
        known = [v for v in values if v is not None]
        band = f"{min(known):>6g} {statistics.median(known):>6g} {max(known):>6g}" if known else ""
        print(f"{name:<{width}} {shown} | {band}")
    clips = sorted({clip for _, rows in runs.values() for clip in rows})
    for event, index in (("top", 0), ("impact", 1)):
        flips = [
            f"{clip} ({sum(runs[c][1][clip][index] for c in runs if clip in runs[c][1])}/"
            f"{sum(clip in runs[c][1] for c in runs)})"
            for clip in clips
            if len({runs[c][1][clip][index] for c in runs if clip in runs[c][1]}) > 1
        ]
        print(f"{event} hit in some runs only (runs hit): {', '.join(flips) or 'none'}")


if __name__ == "__main__":
    main()
