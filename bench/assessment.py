"""Events, tempo, pace and similarity measured against synthetic truth, and on the real clip.

    .venv/bin/python bench/assessment.py

1. Event timing and tempo ratio from tracked joints of synthetic swings of known tempo, at
   30 and 60 fps, two sets of 8 (median and worst error, frames and ms).
2. The pace curve against a known time warp (a trial at another tempo): mean error in frames.
3. The thesis's validity test (7, "preliminary experiment"): five sets of 12 synthetic trials
   at 30 fps with controlled variation (tempo, backswing height, arm path) tracked by the
   engine, against a reference filmed at 30 fps and against one filmed at 60 fps; rank
   inconsistency (eq. 6.2) between the dissimilarity matrices of tracked and of true joints,
   for the whole motion and for the backswing top (the thesis measured 14%; the target is 5%
   or less).
4. The real sample clip: events and tempo with frame numbers; plots written as PNG.
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
from pathlib import Path

import numpy as np

from coach_core.assess import Motion, assess
from coach_core.backswing import pose_at
from coach_core.events import detect_golf_events
from coach_core.pace import align
from coach_core.plots import write_plots
from coach_core.reference import build_reference, track_frames
from coach_core.similarity import (
    dissimilarity_matrix,
    motion_dissimilarity,
    pose_dissimilarity,
    rank_inconsistency,
)
from coach_core.synthetic import SwingParams, render_clip

HERE = Path(__file__).resolve().parent
SAMPLE_JOINTS = HERE / "out" / "sample" / "joints.json"
TEMPOS = (0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5)
#: Swings of the event timing test, as (name, tempos, backswing tops or None for the default,
#: first seed). The second set was first run only once the onset model was chosen on the first.
EVENT_SETS = (
    ("default top", TEMPOS, None, 10),
    (
        "varied tops",
        (0.85, 0.95, 1.05, 1.15, 1.25, 1.35, 1.45, 1.0),
        (140.0, 165.0, 150.0, 170.0, 145.0, 160.0, 155.0, 168.0),
        300,
    ),
)


def labelled_reference(fps: float):
    clip, frames = render_clip("golf", fps=fps, noise=2.0, seed=1)
    frames = list(frames)
    reference, _ = build_reference(frames, fps=fps, background=clip.background)
    reference.labels = {int(k): clip.joints[int(k)] for k in reference.keyframes.indices}
    return clip, reference


def track(reference, swing: SwingParams, fps: float, seed: int):
    clip, frames = render_clip("golf", swing=swing, fps=fps, noise=2.0, shake_px=0.5, seed=seed)
    frames = list(frames)
    result = track_frames(reference, frames, fps=fps, size=clip.size, background=clip.background)
    return clip, result


def events_and_tempo() -> None:
    print("== 1. event timing from tracked joints (error = found - true) ==")
    for fps in (30.0, 60.0):
        _, reference = labelled_reference(fps)
        for set_name, tempos, tops, seed in EVENT_SETS:
            # The hands alone, and with the picture's motion as the service and CLI use it.
            sources = ("hands only", "hands + picture")
            errors = {
                source: {k: [] for k in ("address", "top", "impact", "finish")}
                for source in sources
            }
            ratio_errors: dict[str, list[float]] = {source: [] for source in sources}
            for i, tempo in enumerate(tempos):
                shape = {} if tops is None else {"top_angle": tops[i]}
                swing = SwingParams(backswing_s=0.75 * tempo, downswing_s=0.25 * tempo, **shape)
                clip, result = track(reference, swing, fps, seed=seed + i)
                true_ratio = swing.backswing_s / swing.downswing_s
                picture = {
                    "motion": result.motion,
                    "club_motion": result.club_motion,
                    "repeated": result.repeated,
                    "lagged_motion": result.lagged_motion,
                }
                for source, evidence in zip(sources, ({}, picture), strict=True):
                    events = detect_golf_events(result.joints, fps, **evidence)
                    for name, frames in errors[source].items():
                        frames.append(events.frames[name] - clip.events[name] * fps)
                    ratio_errors[source].append(abs(events.tempo.ratio - true_ratio) / true_ratio)
            for source in sources:
                print(f"{fps:.0f} fps, {len(tempos)} swings, {set_name} "
                      f"(tempo x{min(tempos)} to x{max(tempos)}), {source}:")  # fmt: skip
                for name, frames in errors[source].items():
                    absolute = [abs(f) for f in frames]
                    median, worst = statistics.median(absolute), max(absolute)
                    ms = 1000 / fps
                    print(f"  {name:<8} median {median:5.2f} frames ({median * ms:5.1f} ms), "
                          f"worst {worst:5.2f} frames ({worst * ms:5.1f} ms)")  # fmt: skip
                ratios = ratio_errors[source]
                print(f"  tempo ratio error: median {100 * statistics.median(ratios):.1f}%, "
                      f"worst {100 * max(ratios):.1f}% (target 5%)")  # fmt: skip


def pace_warp() -> None:
    print("\n== 2. pace curve against a known time warp ==")
    fps = 30.0
    ref_clip, reference = labelled_reference(fps)
    _, ref_track = track(reference, SwingParams(), fps, seed=20)
    for tempo in (0.8, 1.3):
        swing = SwingParams(backswing_s=0.75 * tempo, downswing_s=0.25 * tempo)
        clip, result = track(reference, swing, fps, seed=21)
        # The true warp: each phase of the swing is the reference's, uniformly rescaled.
        names = ("address", "top", "impact", "finish")
        trial_marks = [clip.events[n] * fps for n in names]
        ref_marks = [ref_clip.events[n] * fps for n in names]
        t = np.arange(result.joints.shape[0], dtype=float)
        truth = np.interp(t, trial_marks, ref_marks)
        moving = (t > trial_marks[0] + 1) & (t < trial_marks[-1] - 1)
        alignment = align(result.joints, ref_track.joints)
        error = np.abs(alignment.reference_time - truth)[moving]
        print(f"tempo x{tempo}: mean error {error.mean():.2f} frames, worst {error.max():.2f} "
              f"(target: mean 1 frame or less)")  # fmt: skip


#: Trial sets of the validity test: (backswing tops in degrees, tempo cycle, arm reach cycle,
#: first seed). Every trial differs in its shape: trials equal but for tempo would have a true
#: top-pose distance of zero, whose order against other near-zero distances is noise in both
#: matrices. Set B served to choose the skeleton fit's settings; set C was first run only
#: once they were fixed, and later served with B to choose how far a second fit is trusted
#: (``min_support``); set D was first run only once that was fixed. All four then served to
#: choose how the gap filling turns limbs (against the truth of a renderer whose elbows no
#: longer jump across the arm at impact); set E was first run only once that was fixed.
VALIDITY_SETS = {
    "A": (np.linspace(135.0, 175.0, 12), (0.9, 1.0, 1.15), (0.86, 0.9, 0.94, 0.88), 30),
    "B": (np.linspace(138.0, 172.0, 12)[::-1], (0.95, 1.1, 0.85), (0.88, 0.92, 0.86, 0.9), 60),
    "C": (
        np.random.default_rng(7).permutation(np.linspace(140.0, 170.0, 12)),
        (1.05, 0.9, 1.2),
        (0.9, 0.87, 0.93, 0.89),
        90,
    ),
    "D": (
        np.random.default_rng(11).permutation(np.linspace(136.0, 174.0, 12)),
        (0.88, 1.0, 1.12),
        (0.87, 0.91, 0.85, 0.93),
        120,
    ),
    "E": (
        np.random.default_rng(13).permutation(np.linspace(137.0, 173.0, 12)),
        (1.08, 0.92, 0.97),
        (0.91, 0.86, 0.89, 0.94),
        150,
    ),
}


def validity() -> None:
    print(f"\n== 3. rank inconsistency, tracked vs true joints, {len(VALIDITY_SETS)} sets of 12 "
          "trials at 30 fps ==")  # fmt: skip
    for reference_fps in (30.0, 60.0):
        _, reference = labelled_reference(reference_fps)
        print(f"reference filmed at {reference_fps:.0f} fps "
              f"({len(reference.keyframes.indices)} key frames):")  # fmt: skip
        validity_sets(reference)
    print("(thesis, tracked tennis strokes: 14%; target 5% or less)")


def validity_sets(reference) -> None:
    fps = 30.0

    def motion(a, b):
        return motion_dissimilarity(a, b)[0]

    for name, (tops, tempos, reaches, seed) in VALIDITY_SETS.items():
        variations = zip(itertools.cycle(tempos), tops, itertools.cycle(reaches), strict=False)
        tracked, truth, tops_tracked, tops_truth = [], [], [], []
        for i, (tempo, top, reach) in enumerate(variations):
            swing = SwingParams(
                backswing_s=0.75 * tempo,
                downswing_s=0.25 * tempo,
                top_angle=float(top),
                arm_reach=reach,
            )
            clip, result = track(reference, swing, fps, seed=seed + i)
            tracked.append(result.joints)
            truth.append(clip.joints)
            found = detect_golf_events(
                result.joints,
                fps,
                motion=result.motion,
                club_motion=result.club_motion,
                repeated=result.repeated,
                lagged_motion=result.lagged_motion,
            )
            tops_tracked.append(pose_at(result.joints, found.frames["top"]))
            tops_truth.append(pose_at(clip.joints, clip.events["top"] * fps))
        whole = rank_inconsistency(
            dissimilarity_matrix(tracked, motion), dissimilarity_matrix(truth, motion)
        )
        top = rank_inconsistency(
            dissimilarity_matrix(tops_tracked, pose_dissimilarity),
            dissimilarity_matrix(tops_truth, pose_dissimilarity),
        )
        print(f"  set {name}: tops {tops.min():.0f} to {tops.max():.0f} deg, tempo cycling "
              f"{'/'.join(f'x{t}' for t in tempos)}, arm reach cycling "
              f"{'/'.join(str(r) for r in reaches)}")  # fmt: skip
        print(f"    whole motion (eq. 6.1 after DTW): {100 * whole:5.1f}% inconsequent pairs")
        print(f"    backswing top pose:               {100 * top:5.1f}% inconsequent pairs")


def real_clip() -> None:
    print("\n== 4. the real sample clip ==")
    if not SAMPLE_JOINTS.is_file():
        print(f"no {SAMPLE_JOINTS}: run bench/mediapipe_compare.py first (it tracks the clip)")
        return
    document = json.loads(SAMPLE_JOINTS.read_text())
    motion = Motion(
        np.asarray(document["joints"]), float(document["fps"]), np.asarray(document["confidence"])
    )
    result = assess(motion)
    fps = motion.fps
    for name, frame in result.events.frames.items():
        print(f"  {name:<8} frame {frame:7.2f}   {frame / fps:6.3f} s")
    tempo = result.events.tempo
    if result.events.top_pause is not None:
        start, end = result.events.top_pause
        print(f"  the hands rest at the top from frame {start:.0f} to {end:.0f} "
              f"({result.events.top_pause_s:.3f} s); the top is the end of that rest")  # fmt: skip
    print(f"  tempo: backswing {tempo.backswing_s:.3f} s, downswing {tempo.downswing_s:.3f} s, "
          f"ratio {tempo.ratio:.2f}:1 (the clip is slowed down; the ratio is not)")  # fmt: skip
    print(f"  view: {result.view.view}, {result.view.handed}-handed")
    for metric in result.metrics.values():
        shown = f"{metric.value:.3f} {metric.unit}" if metric.value is not None else metric.reason
        print(f"  {metric.name:<24} {shown}")
    written = write_plots(result, fps, HERE / "out" / "assessment")
    print("  plots: " + ", ".join(str(p) for p in written))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sections", nargs="*", type=int, default=[1, 2, 3, 4])
    chosen = parser.parse_args().sections
    for number, section in enumerate((events_and_tempo, pace_warp, validity, real_clip), 1):
        if number in chosen:
            section()


if __name__ == "__main__":
    main()
