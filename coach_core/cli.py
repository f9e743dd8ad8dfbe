"""The ``coach`` command line: propose key frames, track trials, render demo clips."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from .errors import CoachError, InvalidInputError
from .skeleton import JOINT_NAMES
from .video import WORKING_SIZE

# The analysis is imported by the commands that run it, so that ``coach --help`` and a mistyped
# command answer at once (SciPy and the rest take about a second to load).
if TYPE_CHECKING:
    from .assess import Assessment, Motion
    from .tracking import TrackResult


class Progress:
    """A one-line progress bar on stderr, for clips long enough to wait for."""

    def __init__(self, label: str, enabled: bool = True) -> None:
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()
        self.first: tuple[float, int] | None = None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        share = min(done / total, 1.0)
        bar = "#" * int(30 * share)
        if self.first is None:  # the rate is timed from the first report, after set-up
            self.first = (time.perf_counter(), done)
        elapsed = time.perf_counter() - self.first[0]
        rate = (done - self.first[1]) / elapsed if elapsed > 0 else 0.0
        left = f", {(total - done) / rate:4.0f} s left" if rate > 0 and done < total else ""
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {done}/{total} {rate:5.1f} frames/s{left}   ")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def read_json(path: str | Path, what: str) -> Any:
    """A JSON file's content, or a CoachError naming the file and the problem."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise CoachError(f"no such file: {path}", field=what) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CoachError(f"{path} is not valid JSON ({error})", field=what) from None


def _read_image(path: str | None) -> np.ndarray | None:
    if path is None:
        return None
    image: np.ndarray | None = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise CoachError(f"cannot read background image {path}", field="background")
    return image


def _write_json(path: str, document: Any, indent: int | None = None) -> None:
    """Write a JSON document, creating its folder."""
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(document, indent=indent))
    except OSError as error:
        raise InvalidInputError(f"cannot write {path}: {error.strerror}", field="out") from None


def cmd_keyframes(args: argparse.Namespace) -> int:
    from .keyframes import KeyFrameOptions
    from .reference import build_reference_video, labels_document, save_reference
    from .video import iter_frames

    reference = build_reference_video(
        args.video,
        background=_read_image(args.background),
        progress=Progress("silhouettes", not args.quiet),
        max_side=args.max_side,
        keyframe_options=KeyFrameOptions(
            budget=args.budget, gamma=args.gamma, max_keyframes=args.max_keyframes
        ),
    )
    folder = save_reference(reference, args.out)
    wanted = {int(k) for k in reference.keyframes.indices}
    keys = sorted(wanted)
    for i, frame in zip(keys, iter_frames(args.video, only=keys), strict=False):
        cv2.imwrite(str(folder / f"keyframe_{i:05d}.png"), frame)
    template = labels_document({k: np.full((len(JOINT_NAMES), 2), np.nan) for k in sorted(wanted)})
    (folder / "labels.template.json").write_text(json.dumps(template, indent=1))
    print(f"{len(wanted)} key frames (gamma {reference.keyframes.gamma:.3f}): {sorted(wanted)}")
    print(f"thumbnails and labels.template.json in {folder}; fill in labels.json there to track")
    return 0


def cmd_propose(args: argparse.Namespace) -> int:
    from .labelling import labelling_order, propose_labels
    from .reference import labels_document, load_reference

    folder = Path(args.reference)
    labels = read_json(args.labels, "labels") if args.labels else None
    reference = load_reference(folder, labels=labels)
    proposals = propose_labels(reference)
    merged = {**reference.labels, **{frame: p.joints for frame, p in proposals.items()}}
    _write_json(str(folder / "labels.proposed.json"), labels_document(merged), indent=1)
    print(
        f"{len(reference.labels)} key frames labelled, {len(proposals)} proposed: "
        f"{folder / 'labels.proposed.json'} (check it, then save it as labels.json)"
    )
    for frame in labelling_order(proposals, reference.labels):
        proposal = proposals[frame]
        doubtful = [
            JOINT_NAMES[j] for j in np.argsort(proposal.confidence) if proposal.confidence[j] < 0.35
        ]
        print(
            f"  key frame {frame}: from {proposal.source}, confidence "
            f"{float(np.mean(proposal.confidence)):.2f}"
            + (f"; check {', '.join(doubtful)}" if doubtful else "")
        )
    return 0


def cmd_track(args: argparse.Namespace) -> int:
    from .pipeline import track_trial, write_overlay
    from .reference import load_reference

    labels = read_json(args.labels, "labels") if args.labels else None
    reference = load_reference(args.reference, labels=labels)
    tracked = track_trial(
        args.video,
        reference,
        background=_read_image(args.background),
        max_side=args.max_side,
        progress=Progress("tracking", not args.quiet),
        # One trial: decoding and silhouettes get a process of their own.
        pipeline="process" if (os.cpu_count() or 1) > 1 else False,
    )
    _write_json(args.out, tracked.document)
    _print_tracking(tracked.result)
    print(f"joints written to {args.out}")
    if args.overlay:
        count = write_overlay(args.video, tracked.result, args.overlay)
        print(f"overlay of {count} frames written to {args.overlay}")
    return 0


def _print_tracking(result: TrackResult) -> None:
    for warning in result.warnings:
        print(f"warning: {warning}")
    measured = 1.0 - float(result.undecidable.mean())
    print(
        f"tracked {result.joints.shape[0]} frames; "
        f"{100 * measured:.1f}% of joints measured, the rest filled"
    )


def cmd_analyse(args: argparse.Namespace) -> int:
    from .pipeline import analyse_trial, write_videos
    from .reference import load_reference

    out = Path(args.out)
    reference = load_reference(args.reference)
    analysis = analyse_trial(
        args.video,
        reference,
        _compared(args.compare),
        motion=args.motion,
        primary=args.primary,
        plots=out,
        max_side=args.max_side,
        progress=Progress("tracking", not args.quiet),
        pipeline="process" if (os.cpu_count() or 1) > 1 else False,
    )
    tracked, assessed = analysis.tracked, analysis.assessed
    _write_json(str(out / "joints.json"), tracked.document)
    _print_tracking(tracked.result)
    if assessed.assessment is None:
        print(f"no assessment: {assessed.error}")
    else:
        _write_json(str(out / "assessment.json"), assessed.assessment.document(), indent=1)
        _print_assessment(assessed.assessment, [])
    written = write_videos(args.video, tracked.result, out, assessment=assessed.assessment)
    files = ["joints.json"] + (["assessment.json"] if assessed.assessment else [])
    files += [p.name for p in assessed.plots] + [f"{name}.mp4" for name in written]
    print(f"{', '.join(files)} written to {out}")
    return 0


def _compared(paths: list[str] | None) -> dict[str, Motion]:
    """Reference joints documents by name (their file's stem), from files or folders of them;
    a file that is not one is passed over."""
    from .documents import read_motion

    references: dict[str, Motion] = {}
    for given in paths or []:
        path = Path(given)
        for file in sorted(path.glob("*.json")) if path.is_dir() else [path]:
            try:
                references[file.stem] = read_motion(file)
            except CoachError:
                continue
    return references


def cmd_demo(args: argparse.Namespace) -> int:
    """Synthetic reference and trial written as videos; the reference's key frames proposed
    and labelled from the truth, the trial tracked, scored against its truth."""
    from .pipeline import track_trial, write_overlay
    from .reference import build_reference_video, save_reference
    from .skeleton import JOINT_NAMES
    from .synthetic import SwingParams, render_clip
    from .video import write_video

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ref_clip, ref_stream = render_clip("golf", noise=2.0, seed=1)
    ref_frames = list(ref_stream)
    write_video(out / "reference.mp4", iter(ref_frames), ref_clip.fps)
    # The renderer's joints of every reference frame, as labels (the walk-through labels the
    # service's key frames from it, as a coach would by hand).
    true_joints = {
        str(i): {n: [round(float(v), 2) for v in frame[j]] for j, n in enumerate(JOINT_NAMES)}
        for i, frame in enumerate(ref_clip.joints)
    }
    (out / "reference_truth.json").write_text(
        json.dumps({"fps": ref_clip.fps, "joints": true_joints})
    )
    # The reference and the trial go the way a user's clips do: from their video files, each
    # with its background estimated from the clip itself.
    reference = build_reference_video(out / "reference.mp4")
    reference.labels = {int(k): ref_clip.joints[int(k)] for k in reference.keyframes.indices}
    save_reference(reference, out / "reference")
    swing = SwingParams(backswing_s=0.75 * args.tempo, downswing_s=0.25 * args.tempo)
    trial_clip, trial_stream = render_clip("golf", swing=swing, noise=2.0, shake_px=0.5, seed=2)
    write_video(out / "trial.mp4", trial_stream, trial_clip.fps)
    tracked = track_trial(out / "trial.mp4", reference)
    result = tracked.result
    (out / "joints.json").write_text(json.dumps(tracked.document))
    write_overlay(out / "trial.mp4", result, out / "overlay.mp4")
    truth = trial_clip.joints
    torso = np.linalg.norm(truth[:, 1] - truth[:, 8], axis=1)
    error = np.linalg.norm(result.joints - truth, axis=2)
    pck = float((error < 0.2 * torso[:, None]).mean())
    print(
        f"{len(reference.keyframes.indices)} key frames; trial tracked: PCK@0.2 {100 * pck:.1f}%, "
        f"mean error {error.mean():.1f} px"
    )
    print(f"reference.mp4 (and its true joints, reference_truth.json), trial.mp4, joints.json and "
          f"overlay.mp4 in {out}")  # fmt: skip
    return 0


def cmd_assess(args: argparse.Namespace) -> int:
    from .documents import motion_from_document
    from .pipeline import assess_trial

    tracked = read_json(args.joints, "joints")
    trial = motion_from_document(tracked, args.joints)
    # What the video's decoding worked around (a header's wrong frame count, say).
    video_warnings = (
        [str(w) for w in tracked.get("warnings") or []] if isinstance(tracked, dict) else []
    )
    assessed = assess_trial(
        trial, _compared(args.reference), motion=args.motion, primary=args.primary,
        plots=args.plots,
    )  # fmt: skip
    if assessed.assessment is None:
        raise CoachError(assessed.error or "no assessment", field="joints")
    _write_json(args.out, assessed.assessment.document(), indent=1)
    _print_assessment(assessed.assessment, video_warnings)
    if assessed.plots:
        print("plots: " + ", ".join(str(p) for p in assessed.plots))
    print(f"assessment written to {args.out}")
    return 0


def _print_assessment(assessment: Assessment, warnings: list[str]) -> None:
    from .backswing import shown

    ev = assessment.events
    for warning in warnings + list(assessment.warnings):
        print(f"warning: {warning}")
    print("events (frame shown, sub-frame, s): " + ", ".join(
        f"{n} {ev.shown[n]} ({f:.2f}, {ev.seconds[n]:.3f})"
        for n, f in ev.frames.items()))  # fmt: skip
    if ev.top_pause is not None:
        print(f"the hands rest at the top from frame {ev.top_pause[0]:.0f} to "
              f"{ev.top_pause[1]:.0f} ({ev.top_pause_s:.3f} s); the top is its end")  # fmt: skip
    tempo = ev.tempo
    print(f"tempo: backswing {tempo.backswing_s:.3f} s, downswing {tempo.downswing_s:.3f} s, "
          f"ratio {tempo.ratio:.2f}:1")  # fmt: skip
    view = assessment.view
    print(f"view: {view.view} ({view.view_confidence:.2f}), {view.handed}-handed "
          f"({view.handed_confidence:.2f})")  # fmt: skip
    if assessment.view_mismatch:
        print(f"warning: {assessment.view_mismatch}")
    theirs = assessment.reference_metrics
    for metric in assessment.metrics.values():
        extra = f" ({metric.reason})" if metric.reason else f" (confidence {metric.confidence:.2f})"
        if metric.doubt:
            extra += f": {metric.doubt}"
        if metric.name in theirs and theirs[metric.name].value is not None:
            extra += f"; reference {shown(theirs[metric.name].value, metric.unit)}"
        print(f"  {metric.label or metric.name:<28} {shown(metric.value, metric.unit)}{extra}")
    if assessment.similarity:
        s = assessment.similarity
        ranking = ", ".join(f"{n} {d:.4f}" for n, d in s.ranking)
        print(f"similarity ({s.measure}), nearest first: {ranking}; rank {s.rank}")
        joints = ", ".join(f"{k} {100 * v:.0f}%" for k, v in list(s.difference.joints.items())[:3])
        phases = ", ".join(f"{k} {100 * v:.0f}%" for k, v in s.difference.phases.items())
        print(f"  differs most in: {joints}; by phase: {phases}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="coach", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    keyframes = sub.add_parser("keyframes", help="propose key frames of a reference clip")
    keyframes.add_argument("video")
    keyframes.add_argument("--out", required=True, help="reference folder to write")
    keyframes.add_argument("--background", help="background plate image (optional)")
    keyframes.add_argument(
        "--max-keyframes", type=int, default=40, help="at most this many key frames (default 40)"
    )
    keyframes.add_argument(
        "--budget",
        type=int,
        help="exactly this many key frames, chosen to cover the poses: fewer to label, at a "
        "cost in accuracy (bench/labelling_effort.py)",
    )
    keyframes.add_argument("--gamma", type=float, help="similarity threshold (default: automatic)")
    keyframes.add_argument("--max-side", type=int, default=WORKING_SIZE, help="working resolution")
    keyframes.add_argument("--quiet", action="store_true", help="no progress bar")
    keyframes.set_defaults(run=cmd_keyframes)

    propose = sub.add_parser(
        "propose", help="propose the joints of a reference's unlabelled key frames"
    )
    propose.add_argument("reference", help="reference folder with a partial labels.json")
    propose.add_argument("--labels", help="labels JSON (default: the folder's labels.json)")
    propose.set_defaults(run=cmd_propose)

    track = sub.add_parser("track", help="track a trial against a labelled reference")
    track.add_argument("video")
    track.add_argument("--reference", required=True, help="reference folder (from 'keyframes')")
    track.add_argument("--labels", help="labels JSON (default: REFERENCE/labels.json)")
    track.add_argument("--background", help="background plate image (optional)")
    track.add_argument("--out", required=True, help="joints JSON to write")
    track.add_argument("--overlay", help="write the trial with joints drawn to this MP4")
    track.add_argument("--max-side", type=int, default=WORKING_SIZE, help="working resolution")
    track.add_argument("--quiet", action="store_true", help="no progress bar")
    track.set_defaults(run=cmd_track)

    assess_cmd = sub.add_parser("assess", help="events, tempo, metrics and similarity of a trial")
    assess_cmd.add_argument("joints", help="trial joints JSON (from 'coach track')")
    assess_cmd.add_argument(
        "--reference", action="append", help="reference joints JSON, or a folder of them"
    )
    assess_cmd.add_argument("--primary", help="reference to measure the pace against")
    assess_cmd.add_argument("--motion", choices=["golf", "other"], default="golf")
    assess_cmd.add_argument(
        "--out",
        default="assessment.json",
        help="assessment JSON to write (default: assessment.json in the working folder)",
    )
    assess_cmd.add_argument("--plots", help="folder for hand_height.png and pace.png")
    assess_cmd.set_defaults(run=cmd_assess)

    analyse = sub.add_parser(
        "analyse", help="track and assess a trial, with its plots and overlay, in one go"
    )
    analyse.add_argument("video")
    analyse.add_argument("--reference", required=True, help="labelled reference folder")
    analyse.add_argument(
        "--compare", action="append",
        help="a reference's joints JSON (from 'track'), or a folder of them, to compare with",
    )  # fmt: skip
    analyse.add_argument("--primary", help="compared reference to measure the pace against")
    analyse.add_argument("--motion", choices=["golf", "other"], default="golf")
    analyse.add_argument("--out", required=True, help="folder for everything written")
    analyse.add_argument("--max-side", type=int, default=WORKING_SIZE, help="working resolution")
    analyse.add_argument("--quiet", action="store_true", help="no progress bar")
    analyse.set_defaults(run=cmd_analyse)

    demo = sub.add_parser("demo", help="track a synthetic swing end to end and score it")
    demo.add_argument("--out", default="out/demo")
    demo.add_argument("--tempo", type=float, default=1.0, help="trial swing duration / reference's")
    demo.set_defaults(run=cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except CoachError as error:
        where = f" [{error.field}]" if error.field else ""
        print(f"coach: error{where}: {error.message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
