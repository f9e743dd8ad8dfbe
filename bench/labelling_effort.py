"""What a ready reference costs a coach: clicks, with key frames on a budget and labels propagated.

    .venv/bin/python bench/labelling_effort.py [--clips NAME ...] [--budgets 6 8 12 16 24]
                                               [--no-real]

A script plays the coach on each reference. Key frames are proposed (the default budget); the
coach labels the first one, then every other key frame is proposed from the labelled ones
(:func:`coach_core.labelling.propose_labels`) and shown nearest in time to a labelled one
first. The coach confirms
a proposed point that lies within 0.1 torso lengths of the truth and places it otherwise; a joint
the truth has hidden costs a click unless the proposal hides it too. Each confirmed frame
re-propagates to the rest. Counted: the points placed or moved.

``--compare-flow`` plays the coach a second time on each reference with its labels propagated
by silhouette matching alone (no optical flow), and prints both with their ratio.

Truth is the renderer's joints on synthetic swings, and MediaPipe's landmarks (visibility 0.3 and
up; cached by ``bench/real_clips.py``) on the sample clip and on ``../shared/data/real/``.

The key frames are the default proposal (the thesis's rule), or ``--budget N`` of them.
Also printed:
- the seconds the key-frame proposal took, per clip and per 10 s of video;
- on the real clips, "a frame off": the clicks if each key frame (after the first, placed whole)
  were proposed as MediaPipe's own landmarks one frame before it, by the same rule. It is what
  the truth's motion over one frame, its noise and its visibility flicker leave to correct: no
  proposal carried over several frames can be expected to cost much less;
- no loss for it, on synthetic swings: PCK@0.2 of trials tracked against the coach's reference
  and against the same key frames labelled from the truth, side by side;
- per budget (``--budgets``): the accuracy and the clicks on the synthetic swings; with
  ``--real-curve``, on the real clips: agreement with MediaPipe (every key frame labelled from
  it) and clicks, beside the default proposal.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from accuracy import TRIALS, scores  # noqa: E402
from mediapipe_compare import mediapipe_labels  # noqa: E402
from real_clips import DATA, agreement, development_clips, mediapipe_joints  # noqa: E402

from coach_core.errors import LabelError  # noqa: E402
from coach_core.keyframes import KeyFrameOptions, associate, propose_keyframes  # noqa: E402
from coach_core.labelling import labelling_order, propose_labels  # noqa: E402
from coach_core.reference import (  # noqa: E402
    Reference,
    build_reference,
    build_reference_video,
    track_frames,
    track_video,
)
from coach_core.synthetic import SwingParams, render_clip  # noqa: E402
from coach_core.video import iter_frames, probe_video, working_scale  # noqa: E402

TOLERANCE = 0.1
#: Synthetic references: (name, swing parameters, seed).
SYNTHETIC = [
    ("synthetic default", SwingParams(), 1),
    ("synthetic long top", SwingParams(backswing_s=0.9, downswing_s=0.28), 11),
    ("synthetic short", SwingParams(backswing_s=0.6, downswing_s=0.22), 21),
]


@dataclasses.dataclass
class Session:
    """One coach's labelling of one reference."""

    clicks: int
    points: int
    frames: int
    order: list[int]


def torso_length(truth: np.ndarray) -> float:
    """Median neck-to-pelvis distance of the truth over the clip (pixels)."""
    lengths = np.linalg.norm(truth[:, 1] - truth[:, 8], axis=1)
    return float(np.nanmedian(lengths))


def corrections(proposed: np.ndarray, truth: np.ndarray, tolerance: float) -> np.ndarray:
    """Joints (15,) the coach must place or move: a proposal farther than ``tolerance`` from
    the truth, a proposal where the truth is hidden, or none where the truth is seen."""
    seen = np.isfinite(truth).all(axis=1)
    proposed_seen = np.isfinite(proposed).all(axis=1)
    error = np.linalg.norm(np.where(seen[:, None], truth, 0) - np.nan_to_num(proposed), axis=1)
    close = seen & proposed_seen & (error <= tolerance)
    return ~close & (seen | proposed_seen)


def one_frame_off(keys: list[int], truth: np.ndarray, *, tolerance: float = TOLERANCE) -> int:
    """Clicks if the first key frame were placed whole and every other were proposed as the
    truth of the frame before it (after it, for frame 0): what the truth's own motion over
    one frame, and its noise and visibility from frame to frame, leave to correct."""
    limit = tolerance * torso_length(truth)
    clicks = int(np.isfinite(truth[keys[0]]).all(axis=1).sum()) if keys else 0
    for k in keys[1:]:
        near = k - 1 if k > 0 else min(k + 1, truth.shape[0] - 1)
        clicks += int(corrections(truth[near], truth[k], limit).sum())
    return clicks


def play_coach(
    reference: Reference,
    truth: np.ndarray,
    *,
    tolerance: float = TOLERANCE,
    earlier: dict[str, Reference] | None = None,
) -> tuple[Reference, Session]:
    """Label every key frame of ``reference`` as the coach would; ``truth`` per clip frame."""
    keys = [int(k) for k in reference.keyframes.indices]
    limit = tolerance * torso_length(truth)
    labelled = dataclasses.replace(reference, labels={})
    clicks, order = 0, []
    while len(labelled.labels) < len(keys):
        try:
            proposals = propose_labels(labelled, earlier=earlier)
        except LabelError:  # nothing labelled yet, or only frames with every joint hidden
            frame = next(k for k in keys if k not in labelled.labels)
            proposed = np.full_like(truth[frame], np.nan)
        else:
            frame = labelling_order(proposals, labelled.labels)[0]
            proposed = proposals[frame].joints
        target = truth[frame]
        wrong = corrections(proposed, target, limit)
        clicks += int(wrong.sum())
        confirmed = proposed.copy()
        confirmed[wrong] = target[wrong]
        labelled.labels = {**labelled.labels, frame: confirmed}
        order.append(frame)
    points = int(sum(np.isfinite(truth[k]).all(axis=1).sum() for k in keys))
    return labelled, Session(clicks, points, len(keys), order)


def with_keyframes(reference: Reference, descriptors: list[Any], keys: list[int]) -> Reference:
    return dataclasses.replace(
        reference,
        keyframes=associate(descriptors, keys),
        descriptors={k: descriptors[k] for k in keys},
        labels={},
    )


def track_pck(reference: Reference, trials: list[tuple[Any, list[np.ndarray]]]) -> list[float]:
    out = []
    for clip, frames in trials:
        result = track_frames(
            reference, frames, fps=clip.fps, size=clip.size, background=clip.background
        )
        out.append(100 * float(scores(result.joints, clip.joints)["pck20"]))
    return out


def synthetic(
    budgets: list[int], budget: int | None, compare_flow: bool, without: list[int]
) -> list[int]:
    clicks = []
    trials = []
    for _, tempo, seed in TRIALS:
        swing = SwingParams(backswing_s=0.75 * tempo, downswing_s=0.25 * tempo)
        clip, frames = render_clip("golf", swing=swing, noise=2.0, shake_px=0.5, seed=seed)
        trials.append((clip, list(frames)))
    print("\n== synthetic swings (truth: the renderer's joints) ==")
    print(
        f"{'reference':<20} {'key':>4} {'clicks':>7} {'of':>5}   PCK@0.2 of the three trials: "
        "the coach's labels | the truth's, same key frames"
    )
    curve: dict[int, list[tuple[float, int]]] = {b: [] for b in budgets}
    for name, swing, seed in SYNTHETIC:
        clip, stream = render_clip("golf", swing=swing, noise=2.0, seed=seed)
        frames = list(stream)
        reference, descriptors = build_reference(
            frames, fps=clip.fps, background=clip.background,
            keyframe_options=KeyFrameOptions(budget=budget),
        )  # fmt: skip
        coached, session = play_coach(reference, clip.joints)
        clicks.append(session.clicks)
        if compare_flow:
            _, plain = play_coach(dataclasses.replace(reference, flow=None), clip.joints)
            without.append(plain.clicks)
        exact = dataclasses.replace(
            reference, labels={int(k): clip.joints[int(k)] for k in reference.keyframes.indices}
        )
        ours, theirs = track_pck(coached, trials), track_pck(exact, trials)
        if compare_flow:
            print(f"{name:<20} without flow: {without[-1]} clicks")
        print(
            f"{name:<20} {session.frames:>4} {session.clicks:>7} {session.points:>5}   "
            f"{' '.join(f'{v:5.1f}' for v in ours)} | {' '.join(f'{v:5.1f}' for v in theirs)}"
            f"   change {statistics.mean(ours) - statistics.mean(theirs):+.1f}",
            flush=True,
        )
        for size in budgets:
            keys = propose_keyframes(descriptors, budget=size).indices.tolist()
            budgeted = with_keyframes(reference, descriptors, keys)
            _, played = play_coach(budgeted, clip.joints)
            budgeted.labels = {k: clip.joints[k] for k in keys}
            curve[size].append((statistics.mean(track_pck(budgeted, trials)), played.clicks))
    if budgets:
        print("\nper budget (mean PCK@0.2 of the trials, truth labels; median clicks):")
        for size in budgets:
            pck = statistics.mean(v for v, _ in curve[size])
            cost = statistics.median(c for _, c in curve[size])
            print(f"  {size:>3} key frames: {pck:5.1f}%  {cost:4.0f} clicks")
    return clicks


def real(
    clips: list[Path], out_root: Path, budget: int | None, compare_flow: bool, without: list[int]
) -> list[int]:
    print("\n== real clips (truth: MediaPipe's landmarks, visibility >= 0.3) ==")
    print(
        f"{'clip':<34} {'key':>4} {'clicks':>7} {'of':>5} {'propose':>8} {'per 10 s':>9} "
        f"{'a frame off':>12}"
    )
    clicks: list[int] = []
    floors: list[int] = []
    for video in clips:
        mp, visibility = mediapipe_joints(video, out_root / video.stem / "mediapipe.json")
        truth = mp.copy()
        truth[visibility < 0.3] = np.nan
        start = time.perf_counter()
        reference = build_reference_video(video, keyframe_options=KeyFrameOptions(budget=budget))
        seconds = time.perf_counter() - start
        info = probe_video(video)
        duration = info.n_frames / info.fps
        n = min(truth.shape[0], reference.keyframes.association.size)
        padded = np.full((reference.keyframes.association.size, 15, 2), np.nan)
        padded[:n] = truth[:n]
        _, session = play_coach(reference, padded)
        clicks.append(session.clicks)
        floor = one_frame_off([int(k) for k in reference.keyframes.indices], padded)
        floors.append(floor)
        alone = ""
        if compare_flow:
            _, plain = play_coach(dataclasses.replace(reference, flow=None), padded)
            without.append(plain.clicks)
            alone = f"   without flow {plain.clicks} ({session.clicks / plain.clicks:.2f}x)"
        print(
            f"{video.name:<34} {session.frames:>4} {session.clicks:>7} {session.points:>5} "
            f"{seconds:7.1f}s {10 * seconds / duration:8.1f}s {floor:>12}{alone}",
            flush=True,
        )
    if floors:
        floor, cost = statistics.median(floors), statistics.median(clicks)
        print(
            "MediaPipe a frame off (each key frame proposed as its truth one frame before): "
            f"median {floor:.0f} clicks, against {cost:.0f}"
        )
    return clicks


def real_curve(clips: list[Path], out_root: Path, budgets: list[int]) -> None:
    """Agreement with MediaPipe (PCK@0.2 off key frames) per budget, every key frame labelled
    from MediaPipe, beside the thesis's full proposal: what the budget costs in accuracy."""
    print("\n== accuracy per budget on real clips (agreement with MediaPipe off key frames) ==")
    print("agreement % / clicks per budget, and for the thesis's full proposal (its key frames)")
    print(f"{'clip':<34} " + " ".join(f"{b:>10}" for b in budgets) + "     thesis")
    table: dict[int | str, list[float]] = {b: [] for b in [*budgets, "thesis"]}
    clicks: dict[int | str, list[int]] = {b: [] for b in [*budgets, "thesis"]}
    for video in clips:
        mp, visibility = mediapipe_joints(video, out_root / video.stem / "mediapipe.json")
        info = probe_video(video)
        scale = working_scale(info.width, info.height, 640)
        frames = list(iter_frames(video, max_side=640))
        base, descriptors = build_reference(frames, fps=info.fps, scale=scale)
        base.size = (info.width, info.height)
        row: list[str] = []
        choices: list[tuple[int | str, list[int]]] = [
            (b, propose_keyframes(descriptors, budget=b).indices.tolist()) for b in budgets
        ]
        choices.append(("thesis", propose_keyframes(descriptors).indices.tolist()))
        for name, keys in choices:
            reference = with_keyframes(base, descriptors, keys)
            reference.labels = mediapipe_labels(mp, visibility, keys)
            result = track_video(video, reference)
            value = 100 * agreement(result.joints, mp, keys)
            truth = mp.copy()
            truth[visibility < 0.3] = np.nan
            _, session = play_coach(dataclasses.replace(reference, labels={}), truth)
            table[name].append(value)
            clicks[name].append(session.clicks)
            row.append(f"{value:5.1f}/{session.clicks:<4}")
        print(f"{video.name:<34} " + " ".join(row) + f" ({len(choices[-1][1])})", flush=True)
    names: list[int | str] = [*budgets, "thesis"]
    for label, pick in (("median", statistics.median), ("worst", min)):
        cells = [f"{pick(table[n]):5.1f}/{statistics.median(clicks[n]):<4.0f}" for n in names]
        print(f"{label + ' (clicks: median)':<34} " + " ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", default=str(DATA / "real"))
    parser.add_argument("--sample", default=str(DATA / "golf_swing_dtl_30fps.mp4"))
    parser.add_argument("--clips", nargs="*", help="only these real clips")
    parser.add_argument("--budgets", nargs="*", type=int, default=[4, 6, 8, 12, 16, 24])
    parser.add_argument("--no-real", action="store_true", help="synthetic swings only")
    parser.add_argument("--budget", type=int, help="the coach labels budgeted key frames")
    parser.add_argument(
        "--real-curve", action="store_true", help="accuracy per budget on the real clips only"
    )
    parser.add_argument(
        "--compare-flow", action="store_true",
        help="also play the coach with labels propagated without optical flow, side by side",
    )  # fmt: skip
    parser.add_argument("--out", default=str(HERE / "out" / "real"))
    args = parser.parse_args()
    _, videos = development_clips(Path(args.data), Path(args.sample), args.clips)
    if args.real_curve:
        real_curve(videos, Path(args.out), args.budgets)
        return
    without: list[int] = []
    clicks = synthetic(args.budgets, args.budget, args.compare_flow, without)
    if not args.no_real:
        clicks += real(videos, Path(args.out), args.budget, args.compare_flow, without)
    print(
        f"\nclicks to a ready reference: median {statistics.median(clicks):.0f} over "
        f"{len(clicks)} references (target at most 60), worst {max(clicks)}"
    )
    if without:
        ratios = [c / w for c, w in zip(clicks, without, strict=True)]
        print(
            f"without optical flow, same references, same run: median "
            f"{statistics.median(without):.0f}, worst {max(without)}; with flow / without: "
            f"median {statistics.median(ratios):.2f}x"
        )


if __name__ == "__main__":
    main()
