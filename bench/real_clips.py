"""The whole pipeline on real clips with hand-made event labels, as a user runs it.

    .venv/bin/python bench/real_clips.py [--data ../shared/data/real] [--clips NAME ...]
                                         [--reuse] [--mirror | --replay | --replay-shot]
                                         [--out bench/out/real]
                                         [--background-frames N]

For every clip of the development set (``labels.json`` beside the clips, GolfDB's event
definitions) and the sample clip:

1. MediaPipe Pose (complexity 1, its own virtualenv, as ``bench/mediapipe_compare.py``) gives
   per-frame landmarks (cached in the output folder, keyed by the clip's size and time);
2. the clip's key frames are proposed and labelled from MediaPipe's landmarks, and the clip is
   tracked against that reference and assessed (``coach keyframes``, ``track``, ``assess``);
3. the same assessment runs on MediaPipe's own joints, so the event logic and the tracking are
   judged apart.

Printed per clip and in total: key frames, swings found, refusals and warnings, address and
finish errors, top and impact hits within GolfDB's tolerance (``max(round((impact - address) /
30), 1)`` frames), tempo against the labels' ratio (a hit within 10%, or within the band the
labels' stated uncertainties allow), view and handedness, and agreement with MediaPipe (PCK@0.2
of its torso length) on frames that are not key frames. ``--reuse`` re-assesses the joints an
earlier run tracked, to judge a change of the event logic alone. ``--mirror`` runs the same on
mirrored copies of the clips (left-handed swings, re-encoded): a check of what the event logic
and the tracking assume of a side, and of how near a tolerance's edge each event lies.
``--replay`` runs the same on copies followed by their own replay at half
speed (every frame shown twice, as a broadcast or a phone's slow-motion export shows a swing
again): the clip then holds two swings, of which the one in real time is analysed, at the
frames its labels name; a check that what follows a swing leaves its events where they were.
``--replay-shot`` makes that replay another shot, as a broadcast cuts to another camera: the
picture zoomed 1.3x about its centre. Each copy is tracked against the reference proposed on the
clip alone (the plain run's, as a coach records a reference once), so that only the trial holds
the cut.
Each clip of the one pair of one scene and one swing (``jpan05_testvideo1`` and its 2x slowed
copy) is also tracked against the other's reference, as a coach's trials are tracked against a
reference recorded once: agreement with MediaPipe on every frame, and the tempo.
``--background-frames N`` tracks with N frames sampled for each trial's background estimate
instead of ``track_video``'s default: a small change of the tracking, to see how far the events
move with it (use another ``--out`` to keep the default run's joints).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from mediapipe_compare import mediapipe_reference, run_mediapipe  # noqa: E402

from coach_core.assess import Motion, assess  # noqa: E402
from coach_core.documents import joints_document as result_document  # noqa: E402
from coach_core.documents import motion_from_document  # noqa: E402
from coach_core.errors import CoachError  # noqa: E402
from coach_core.motion import (  # noqa: E402
    ChangeCounter,
    athlete_motion,
    club_motion,
    lagged_athlete_motion,
    repeated_frames,
)
from coach_core.postprocess import fill_gaps  # noqa: E402
from coach_core.reference import load_reference, track_video  # noqa: E402
from coach_core.video import iter_frames, probe_and_spool, probe_video, write_video  # noqa: E402

DATA = HERE.parent.parent / "shared" / "data"
VIEWS = {"face_on": "face-on", "down_the_line": "down-the-line"}


@dataclass
class Outcome:
    """What one assessment (tracked or MediaPipe's joints) gave against the labels."""

    events: dict[str, float] = field(default_factory=dict)
    shown: dict[str, int | None] = field(default_factory=dict)
    tempo: float | None = None
    view: str | None = None
    handed: str | None = None
    swings: int | None = None
    error: str | None = None
    warnings: list[str] = field(default_factory=list)


def mediapipe_joints(video: Path, cache: Path) -> tuple[np.ndarray, np.ndarray]:
    """MediaPipe's 15 joints (NaN where it found none) and their visibility, cached."""
    stamp = [video.stat().st_size, int(video.stat().st_mtime)]
    if cache.exists():
        stored = json.loads(cache.read_text())
        if stored.get("stamp") == stamp:
            return np.asarray(stored["joints"], dtype=float), np.asarray(stored["visibility"])
    mp = run_mediapipe(video, 1)
    joints = np.array(
        [[[np.nan, np.nan] if p[0] is None else p for p in frame] for frame in mp["joints"]],
        dtype=float,
    )
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(
        json.dumps({"stamp": stamp, "joints": mp["joints"], "visibility": mp["visibility"]})
    )
    return joints, np.asarray(mp["visibility"])


def run_assessment(motion: Motion) -> Outcome:
    try:
        assessment = assess(motion, {})
    except CoachError as error:
        return Outcome(error=f"{type(error).__name__}: {error.message}")
    except Exception as error:  # a traceback is a defect: counted and shown, not hidden
        traceback.print_exc()
        return Outcome(error=f"TRACEBACK {type(error).__name__}: {error}")
    ev = assessment.events
    swings = getattr(assessment, "swings", None)
    return Outcome(
        events=dict(ev.frames),
        shown=dict(ev.shown),
        tempo=ev.tempo.ratio,
        view=assessment.view.view,
        handed=assessment.view.handed,
        swings=None if swings is None else len(swings),
        warnings=list(getattr(assessment, "warnings", [])),
    )


def label_tempo_band(label: dict[str, Any]) -> tuple[float, float, float]:
    """The labels' tempo ratio and the band their stated uncertainties allow."""
    a, t, i = label["address"], label["top"], label["impact"]
    du, tu, iu = 1, label.get("top_uncertainty", 1), label.get("impact_uncertainty", 1)
    ratios = [
        (t + st * tu - (a + sa * du)) / (i + si * iu - (t + st * tu))
        for sa in (-1, 1)
        for st in (-1, 1)
        for si in (-1, 1)
        if i + si * iu > t + st * tu
    ]
    return (t - a) / (i - t), min(ratios), max(ratios)


def score(
    outcome: Outcome, label: dict[str, Any] | None, sub_frame: bool = False
) -> dict[str, Any]:
    """Errors against the labels (frames), hits and tempo error: of the frames shown as the
    events (GolfDB's labels and its scoring are of frames), or of the ``sub_frame`` times."""
    row: dict[str, Any] = {}
    if label is None or outcome.error is not None:
        return row
    tolerance = max(round((label["impact"] - label["address"]) / 30), 1)
    row["tolerance"] = tolerance
    events = outcome.events if sub_frame else outcome.shown
    for name in ("address", "top", "impact", "finish"):
        if label.get(name) is not None and events.get(name) is not None:
            row[name] = events[name] - label[name]
    row["top_hit"] = abs(row["top"]) <= tolerance if "top" in row else False
    row["impact_hit"] = abs(row["impact"]) <= tolerance if "impact" in row else False
    ratio, low, high = label_tempo_band(label)
    if outcome.tempo is not None and np.isfinite(outcome.tempo):
        row["tempo_error"] = outcome.tempo / ratio - 1
        row["tempo_hit"] = abs(row["tempo_error"]) <= 0.10 or low <= outcome.tempo <= high
    else:
        row["tempo_hit"] = False
    row["view_ok"] = outcome.view == VIEWS.get(label.get("view", ""), label.get("view"))
    row["handed_ok"] = outcome.handed == label.get("handed")
    return row


def agreement(joints: np.ndarray, mp: np.ndarray, keys: list[int]) -> float:
    """PCK@0.2 of MediaPipe's torso length on frames that are not key frames."""
    n = min(joints.shape[0], mp.shape[0])
    torso = np.linalg.norm(mp[:n, 1] - mp[:n, 8], axis=1)
    error = np.linalg.norm(joints[:n] - mp[:n], axis=2)
    valid = np.isfinite(error) & np.isfinite(torso)[:, None]
    valid[[k for k in keys if k < n]] = False
    within = (error < 0.2 * torso[:, None]) & valid
    return float(within.sum() / max(valid.sum(), 1))


def track_clip(
    video: Path, out: Path, mp: np.ndarray, vis: np.ndarray, reuse: bool,
    options: dict[str, Any] | None = None, reference_from: Path | None = None,
) -> dict[str, Any]:  # fmt: skip
    """Key frames, labels from MediaPipe, tracking: the joints document and what it cost. The
    reference is proposed on ``reference_from`` when given (with the MediaPipe landmarks cached
    in its output folder, ``out``'s namesake under the plain run's), on ``video`` otherwise."""
    joints_file = out / "joints.json"
    if reuse and joints_file.exists():
        document: dict[str, Any] = json.loads(joints_file.read_text())
        # The image evidence again, as the tracker now counts it.
        joints = np.asarray(document["joints"], dtype=float)
        counts = change_counts(video, document.get("camera_shift"))
        size = tuple(document["size"])
        document["motion"] = athlete_motion(counts.grids, joints, size).tolist()
        document["club_motion"] = club_motion(counts.grids, joints, size).tolist()
        document["repeated_frames"] = np.flatnonzero(repeated_frames(counts.raw)).tolist()
        document["lagged_motion"] = lagged_motion(counts, joints, size)
        return document
    if reference_from is None:
        reference, propose_s = mediapipe_reference(video, mp, vis, out)
    else:
        plain = out.parents[1] / out.name
        ref_mp, ref_vis = mediapipe_joints(reference_from, plain / "mediapipe.json")
        reference, propose_s = mediapipe_reference(reference_from, ref_mp, ref_vis, out)
    keys = [int(k) for k in reference.keyframes.indices]
    start = time.perf_counter()
    result = track_video(video, reference, **(options or {}))
    document = result_document(result)
    document["bench"] = {
        "keyframes": keys,
        "propose_s": propose_s,
        "track_s": time.perf_counter() - start,
    }
    joints_file.write_text(json.dumps(document))
    return document


def cross_track(
    video: Path, out: Path, reference_dir: Path, reuse: bool, options: dict[str, Any]
) -> str:
    """``video`` tracked against another clip's reference (``reference_dir``, of the same
    scene and athlete, as a coach's trials are tracked against a reference recorded once):
    agreement with MediaPipe on every frame and the tempo assessed, as printed; the joints are
    kept beside the clip's own, and re-assessed with ``reuse``."""
    joints_file = out / f"joints-against-{reference_dir.parent.name}.json"
    try:
        if reuse and joints_file.exists():
            document: dict[str, Any] = json.loads(joints_file.read_text())
        else:
            document = result_document(track_video(video, load_reference(reference_dir), **options))
            joints_file.write_text(json.dumps(document))
        outcome = run_assessment(motion_from_document(document, video.name))
    except CoachError as error:
        return f"refused: {type(error).__name__}: {error.message}"
    mp, _ = mediapipe_joints(video, out / "mediapipe.json")
    pck = agreement(np.asarray(document["joints"], dtype=float), mp, [])
    tempo = "-" if outcome.tempo is None else f"{outcome.tempo:.2f}"
    return f"{100 * pck:.1f}%, tempo {tempo}"


def change_counts(video: Path, shifts: list[list[float]] | None = None) -> ChangeCounter:
    """The frame changes the tracker counts, for joints tracked elsewhere, with the camera
    drift the tracker measured (full-resolution pixels) undone. The clip is probed as the
    tracker probes it, once: its cuts found and its frames kept for the count."""
    info, _, spooled = probe_and_spool(video, 0, max_side=640)
    scale = min(640 / max(info.width, info.height), 1.0)
    counter = ChangeCounter(cuts=info.cuts)
    frames = spooled() if spooled is not None else iter_frames(video, max_side=640)
    try:
        for i, frame in enumerate(frames):
            shift = (0.0, 0.0) if not shifts or i >= len(shifts) else tuple(shifts[i])
            counter.add(frame, (shift[0] * scale, shift[1] * scale))
    finally:
        if spooled is not None:
            spooled.remove()
    return counter


def lagged_motion(
    counts: ChangeCounter, joints: np.ndarray, size: tuple[int, int]
) -> dict[str, list[float]]:
    """The change around the athlete over each counted lag, as a joints document holds it."""
    return {str(lag): m.tolist() for lag, m in lagged_athlete_motion(counts, joints, size).items()}


def _copy_once(
    video: Path, folder: Path, frames: Callable[[], Iterator[np.ndarray]], **encoding: Any
) -> Path:
    """``frames`` (made from ``video``) written as ``video``'s name in ``folder``, once: a copy
    already there is kept; one cut short (an interrupted run) never takes the name."""
    out = folder / video.name
    if out.exists():
        return out
    folder.mkdir(parents=True, exist_ok=True)
    partial = out.with_suffix(".part.mp4")
    if write_video(partial, frames(), probe_video(video).fps, **encoding) == 0:
        raise SystemExit(f"{video} has no frame to copy")
    partial.rename(out)
    return out


def mirrored(video: Path, folder: Path) -> Path:
    """A left-right mirrored copy of ``video`` in ``folder`` (made once): the same swing by a
    golfer of the other hand, with the same decoded frames, re-encoded."""

    def flipped() -> Iterator[np.ndarray]:
        return (cv2.flip(frame, 1) for frame in iter_frames(video, max_side=None))

    return _copy_once(video, folder, flipped, codec="mp4v")


def with_replay(video: Path, folder: Path) -> Path:
    """``video`` followed by its own replay at half speed, every frame shown twice, in
    ``folder`` (made once): a broadcast's or a phone's slow-motion replay after the swing. The
    swing in real time keeps the frames its labels name."""

    def replayed() -> Iterator[np.ndarray]:
        slowed = (f for frame in iter_frames(video, max_side=None) for f in (frame, frame))
        return itertools.chain(iter_frames(video, max_side=None), slowed)

    return _copy_once(video, folder, replayed, crf=18)


def with_replay_shot(video: Path, folder: Path, zoom: float = 1.3) -> Path:
    """``video`` followed by its own replay at half speed seen as another shot, the picture
    zoomed ``zoom`` times about its centre, in ``folder`` (made once)."""

    def zoomed(frame: np.ndarray) -> np.ndarray:
        height, width = frame.shape[:2]
        h, w = round(height / zoom), round(width / zoom)
        y, x = (height - h) // 2, (width - w) // 2
        enlarged: np.ndarray = cv2.resize(
            frame[y : y + h, x : x + w], (width, height), interpolation=cv2.INTER_LINEAR
        )
        return enlarged

    def replayed() -> Iterator[np.ndarray]:
        slowed = (f for frame in iter_frames(video, max_side=None) for f in (zoomed(frame),) * 2)
        return itertools.chain(iter_frames(video, max_side=None), slowed)

    return _copy_once(video, folder, replayed, crf=18)


def development_clips(
    data: Path, sample: Path, only: list[str] | None = None
) -> tuple[dict[str, Any], list[Path]]:
    """The labels of the clips in ``data`` (its ``labels.json``), and those clips with the
    ``sample`` clip (when it exists), ``only`` those named (by file name or stem) if given."""
    labels: dict[str, Any] = json.loads((data / "labels.json").read_text())["clips"]
    videos = [data / name for name in labels]
    if sample.exists():
        videos.append(sample)
    if only:
        videos = [v for v in videos if v.name in only or v.stem in only]
    return labels, videos


def fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:+.{digits}f}"


def positive(text: str) -> int:
    """An argument that must be a whole number of at least 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", default=str(DATA / "real"))
    parser.add_argument("--sample", default=str(DATA / "golf_swing_dtl_30fps.mp4"))
    parser.add_argument("--clips", nargs="*", help="only these clip names")
    parser.add_argument("--reuse", action="store_true", help="re-assess earlier tracked joints")
    parser.add_argument("--out", default=str(HERE / "out" / "real"))
    parser.add_argument(
        "--mirror", action="store_true",
        help="run on mirrored copies (left-handed swings; re-encoded, at constant frame rate), "
        "written with their results under OUT/mirrored",
    )  # fmt: skip
    parser.add_argument(
        "--background-frames", type=positive,
        help="frames sampled for each trial's background estimate (default: track_video's); "
        "how far the events move with a small change of the tracking",
    )  # fmt: skip
    parser.add_argument(
        "--replay", action="store_true",
        help="run on copies followed by their own replay at half speed (every frame twice), "
        "written with their results under OUT/replay: two swings, the first analysed",
    )  # fmt: skip
    parser.add_argument(
        "--replay-shot", action="store_true",
        help="as --replay, the replay zoomed 1.3x (another shot), tracked against the clip's "
        "own reference; written under OUT/replay-shot",
    )  # fmt: skip
    args = parser.parse_args()
    if args.mirror + args.replay + args.replay_shot > 1:
        parser.error("--mirror, --replay and --replay-shot are separate runs: give one")
    tracking: dict[str, Any] = {}
    if args.background_frames is not None:
        tracking["background_frames"] = args.background_frames
    labels, videos = development_clips(Path(args.data), Path(args.sample), args.clips)
    out_root = Path(args.out)
    if args.mirror:
        out_root = out_root / "mirrored"
        videos = [mirrored(v, out_root / "clips") for v in videos]
        other = {"right": "left", "left": "right"}
        labels = {k: {**v, "handed": other.get(v.get("handed"), v.get("handed"))}
                  for k, v in labels.items()}  # fmt: skip
    originals: dict[str, Path] = {}
    if args.replay:
        out_root = out_root / "replay"
        videos = [with_replay(v, out_root / "clips") for v in videos]
    if args.replay_shot:
        out_root = out_root / "replay-shot"
        originals = {v.name: v for v in videos}
        videos = [with_replay_shot(v, out_root / "clips") for v in videos]

    rows = []
    for video in videos:
        label = labels.get(video.name)
        out = out_root / video.stem
        out.mkdir(parents=True, exist_ok=True)
        print(f"\n== {video.name}", flush=True)
        mp, vis = mediapipe_joints(video, out / "mediapipe.json")
        row: dict[str, Any] = {"clip": video.name, "label": label}
        document = None
        try:
            document = track_clip(
                video, out, mp, vis, args.reuse, tracking, originals.get(video.name)
            )
            tracked = run_assessment(motion_from_document(document, video.name))
            tracked.warnings = list(document.get("warnings", [])) + tracked.warnings
            row["keyframes"] = len(document["bench"]["keyframes"])
            row["propose_s"] = document["bench"]["propose_s"]
            row["pck"] = agreement(
                np.asarray(document["joints"], dtype=float), mp, document["bench"]["keyframes"]
            )
        except CoachError as error:
            tracked = Outcome(error=f"refused: {type(error).__name__}: {error.message}")
        except Exception as error:
            traceback.print_exc()
            tracked = Outcome(error=f"TRACEBACK {type(error).__name__}: {error}")
        found = np.isfinite(mp).all(axis=(1, 2))
        if found.sum() >= 8:
            filled = fill_gaps(np.where(found[:, None, None], mp, np.nan))
            try:
                info = probe_video(video)
                counts = change_counts(video, (document or {}).get("camera_shift"))
                size = (info.width, info.height)
                motion = athlete_motion(counts.grids, filled, size)
                club = club_motion(counts.grids, filled, size)
                repeated = repeated_frames(counts.raw)
                lagged = {
                    int(k): np.asarray(v) for k, v in lagged_motion(counts, filled, size).items()
                }
                fps = info.fps
            except CoachError:
                motion, club, repeated, lagged = None, None, None, None
                fps = float((label or {}).get("fps", 30.0))
            n = min(filled.shape[0], motion.size if motion is not None else filled.shape[0])
            on_mediapipe = run_assessment(
                Motion(
                    joints=filled[:n],
                    fps=fps,
                    motion=None if motion is None else motion[:n],
                    club_motion=None if club is None else club[:n],
                    repeated=None if repeated is None else repeated[:n],
                    lagged_motion=None if lagged is None else {k: v[:n] for k, v in lagged.items()},
                )
            )
        else:
            on_mediapipe = Outcome(error="MediaPipe found no pose")
        row["tracked"], row["mediapipe"] = tracked, on_mediapipe
        row["tracked_score"], row["mediapipe_score"] = (
            score(tracked, label),
            score(on_mediapipe, label),
        )
        row["tracked_sub_frame"], row["mediapipe_sub_frame"] = (
            score(tracked, label, sub_frame=True),
            score(on_mediapipe, label, sub_frame=True),
        )
        rows.append(row)
        for name, outcome, sc in (
            ("tracked", tracked, row["tracked_score"]),
            ("mediapipe", on_mediapipe, row["mediapipe_score"]),
        ):
            if outcome.error:
                print(f"  {name:<9} {outcome.error}")
                continue
            ev = ", ".join(f"{k} {v:.1f} ({outcome.shown[k]})" for k, v in outcome.events.items())
            print(
                f"  {name:<9} {ev}; tempo {outcome.tempo:.2f}; {outcome.view}, {outcome.handed}"
                + (f"; swings {outcome.swings}" if outcome.swings is not None else "")
            )
            if sc:
                print(f"  {'':<9} errors of the frames shown: address {fmt(sc.get('address'))}, top {fmt(sc.get('top'))}"
                      f" ({'hit' if sc['top_hit'] else 'miss'}), impact {fmt(sc.get('impact'))}"
                      f" ({'hit' if sc['impact_hit'] else 'miss'}), finish {fmt(sc.get('finish'))}"
                      f", tolerance {sc['tolerance']}; tempo {fmt(100 * sc['tempo_error'] if 'tempo_error' in sc else None, 0)}%"
                      f" ({'hit' if sc['tempo_hit'] else 'miss'})")  # fmt: skip
            for warning in outcome.warnings:
                print(f"  {'':<9} warning: {warning}")
        if "pck" in row:
            print(f"  key frames {row['keyframes']} (proposed in {row['propose_s']:.1f} s); "
                  f"agreement with MediaPipe off key frames {100 * row['pck']:.1f}%")  # fmt: skip

    print("\n== summary ==")
    header = (f"{'clip':<34} {'keys':>4} {'addr':>6} {'top':>6} {'imp':>6} {'fin':>6} "
              f"{'tempo':>6} {'view':>5} {'pck':>6} | MediaPipe: {'top':>6} {'imp':>6} {'tempo':>6}")  # fmt: skip
    print(header)
    for row in rows:
        t, m = row["tracked_score"], row["mediapipe_score"]

        def hit(sc: dict[str, Any], name: str) -> str:
            if name not in sc:
                return "-"
            return f"{sc[name]:+.0f}{'' if sc[name + '_hit'] else '!'}"

        tempo = f"{100 * t['tempo_error']:+.0f}%" if "tempo_error" in t else "-"
        mtempo = f"{100 * m['tempo_error']:+.0f}%" if "tempo_error" in m else "-"
        view = "-" if not t else ("ok" if t["view_ok"] and t["handed_ok"] else "no")
        pck = f"{100 * row['pck']:.1f}" if "pck" in row else "-"
        state = "" if row["tracked"].error is None else " ERR"
        print(f"{row['clip'][:34]:<34} {row.get('keyframes', '-'):>4} {fmt(t.get('address'), 0):>6} "
              f"{hit(t, 'top'):>6} {hit(t, 'impact'):>6} {fmt(t.get('finish'), 0):>6} {tempo:>6} "
              f"{view:>5} {pck:>6} | {'':>10} {hit(m, 'top'):>6} {hit(m, 'impact'):>6} "
              f"{mtempo:>6}{state}")  # fmt: skip

    labelled = [r for r in rows if r["label"] is not None]
    # The frames shown first (as GolfDB scores a detector), then the sub-frame times: tempo,
    # view and refusals are the same in both.
    for source, times in (
        ("tracked", "score"), ("mediapipe", "score"),
        ("tracked", "sub_frame"), ("mediapipe", "sub_frame"),
    ):  # fmt: skip
        scores = [r[f"{source}_{times}"] for r in labelled]
        name = source if times == "score" else f"{source}, sub-frame"
        n = len(labelled)

        def count(key: str, scores: list[dict[str, Any]] = scores) -> int:
            return sum(bool(s.get(key)) for s in scores)

        address = [abs(s["address"]) for s in scores if "address" in s]
        finish = [abs(s["finish"]) for s in scores if "finish" in s]
        errors = sum(r[source].error is not None for r in labelled)
        tracebacks = sum(
            r[source].error is not None and "TRACEBACK" in r[source].error for r in rows
        )
        print(
            f"{name:<9}: top {count('top_hit')}/{n}, impact {count('impact_hit')}/{n}, "
            f"tempo {count('tempo_hit')}/{n}, view+handed "
            f"{sum(bool(s.get('view_ok') and s.get('handed_ok')) for s in scores)}/{n}; "
            f"address median |error| {statistics.median(address) if address else float('nan'):.1f}, "
            f"finish {statistics.median(finish) if finish else float('nan'):.1f} frames; "
            f"errors {errors}, tracebacks {tracebacks}"
        )
    pcks = [r["pck"] for r in rows if "pck" in r]
    if pcks:
        worst = min(rows, key=lambda r: r.get("pck", 2.0))
        print(
            f"agreement with MediaPipe off key frames: median {100 * statistics.median(pcks):.1f}%, "
            f"worst {100 * worst['pck']:.1f}% ({worst['clip']}); "
            f"clips at 90% or more: {sum(p >= 0.9 for p in pcks)}/{len(pcks)}"
        )
    if args.replay or args.replay_shot:
        found = [r["tracked"].swings for r in labelled]
        tally = ", ".join(
            f"{n if n is not None else 'none'} on {found.count(n)}"
            for n in sorted(set(found), key=lambda n: -1 if n is None else n)
        )
        shot = " zoomed 1.3x" if args.replay_shot else ""
        print(
            f"with a replay{shot} at half speed (two swings in each clip): swings found {tally} of "
            f"{len(found)} clips; the events scored are those of the swing analysed"
        )
    keys = [r["keyframes"] for r in rows if "keyframes" in r]
    if keys:
        print(
            f"key frames per clip: median {statistics.median(keys)}, range {min(keys)}-{max(keys)}"
        )
    by_name = {r["clip"]: r for r in rows}
    pair = ("jpan05_testvideo1.mp4", "jpan05_testvideoslow1.mp4")
    if all(p in by_name for p in pair):
        for name in ("tracked", "mediapipe"):
            a, b = (by_name[p][name].tempo for p in pair)
            if a and b:
                print(
                    f"2x slowed copy, {name}: tempo {a:.2f} vs {b:.2f} ({100 * (b / a - 1):+.1f}%)"
                )
        videos_by_name = {v.name: v for v in videos}
        for clip, theirs in (pair, pair[::-1]):
            crossed = cross_track(
                videos_by_name[clip], out_root / Path(clip).stem,
                out_root / Path(theirs).stem / "reference", args.reuse, tracking,
            )  # fmt: skip
            own = by_name[clip]["tracked"].tempo
            print(
                f"{clip} against {theirs}'s reference (the same scene, the other clip): agreement with "
                f"MediaPipe {crossed}; against its own, tempo {'-' if own is None else f'{own:.2f}'}"
            )


if __name__ == "__main__":
    main()
