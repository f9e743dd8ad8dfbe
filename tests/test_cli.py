import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from coach_core.cli import main
from coach_core.synthetic import write_clip
from coach_core.video import probe_video

from .conftest import pck


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory):
    folder = tmp_path_factory.mktemp("cli")
    reference = write_clip(folder / "reference.mp4", motion="golf", noise=2.0, seed=1)
    trial = write_clip(folder / "trial.mp4", motion="golf", noise=2.0, seed=2)
    cv2.imwrite(str(folder / "reference_plate.png"), reference.background)
    cv2.imwrite(str(folder / "trial_plate.png"), trial.background)
    return folder, reference, trial


def test_keyframes_then_track_from_the_command_line(clips, capsys):
    folder, reference, trial = clips
    ref_dir = folder / "ref"
    code = main([
        "keyframes", str(folder / "reference.mp4"), "--out", str(ref_dir),
        "--background", str(folder / "reference_plate.png"),
    ])  # fmt: skip
    assert code == 0
    meta = json.loads((ref_dir / "reference.json").read_text())
    keys = meta["keyframes"]
    assert len(keys) >= 4
    for k in keys:
        assert (ref_dir / f"keyframe_{k:05d}.png").is_file()
    template = json.loads((ref_dir / "labels.template.json").read_text())
    assert sorted(int(k) for k in template["keyframes"]) == keys

    # The coach's part: joints clicked on every key frame (here, the renderer's truth).
    names = template["keyframes"][str(keys[0])].keys()
    labels = {
        "keyframes": {
            str(k): {n: [float(v) for v in reference.joints[k][i]] for i, n in enumerate(names)}
            for k in keys
        }
    }
    (ref_dir / "labels.json").write_text(json.dumps(labels))
    out = folder / "results" / "joints.json"  # a folder that does not exist yet
    overlay = folder / "overlay.mp4"
    code = main([
        "track", str(folder / "trial.mp4"), "--reference", str(ref_dir), "--out", str(out),
        "--background", str(folder / "trial_plate.png"), "--overlay", str(overlay), "--quiet",
    ])  # fmt: skip
    assert code == 0
    result = json.loads(out.read_text())
    joints = np.asarray(result["joints"])
    assert joints.shape == trial.joints.shape
    assert result["joint_names"][0] == "head"
    # Decoding the compressed clips costs a little accuracy against the in-memory frames.
    assert pck(joints, trial.joints, 0.2) >= 0.93
    assert probe_video(overlay).n_frames == joints.shape[0]
    assert "joints written" in capsys.readouterr().out


def test_bad_input_exits_2_with_a_message(clips, tmp_path: Path, capsys):
    folder, _, _ = clips
    not_video = tmp_path / "swing.mp4"
    not_video.write_text("hello")
    assert main(["keyframes", str(not_video), "--out", str(tmp_path / "r")]) == 2
    assert "not a video" in capsys.readouterr().err
    assert main(["track", str(folder / "trial.mp4"), "--reference", str(tmp_path),
                 "--out", str(tmp_path / "j.json")]) == 2  # fmt: skip
    assert "not a reference folder" in capsys.readouterr().err
    assert main(["analyse", str(folder / "trial.mp4"), "--reference", str(tmp_path),
                 "--out", str(tmp_path / "out")]) == 2  # fmt: skip
    assert "not a reference folder" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing written for a refused run
    garbage = tmp_path / "labels.json"
    garbage.write_text("{not json")
    assert main(["assess", str(garbage)]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    assert main(["assess", str(tmp_path / "absent.json")]) == 2
    assert "no such file" in capsys.readouterr().err
    # An output path that is a folder: a message, and the folder left as it was.
    taken = tmp_path / "taken"
    (taken / "kept.txt").parent.mkdir()
    (taken / "kept.txt").write_text("mine")
    joints = tmp_path / "swing.json"
    joints.write_text(json.dumps({"joints": clips[2].joints.tolist(), "fps": 30.0}))
    assert main(["assess", str(joints), "--out", str(taken)]) == 2
    assert "[out]" in capsys.readouterr().err
    assert (taken / "kept.txt").read_text() == "mine"


def test_propose_fills_the_unlabelled_key_frames(clips, tmp_path: Path, capsys):
    folder, reference, _ = clips
    ref_dir = tmp_path / "ref"
    assert main(["keyframes", str(folder / "reference.mp4"), "--out", str(ref_dir),
                 "--budget", "5"]) == 0  # fmt: skip
    keys = json.loads((ref_dir / "reference.json").read_text())["keyframes"]
    assert len(keys) == 5
    names = json.loads((ref_dir / "labels.template.json").read_text())["keyframes"][str(keys[0])]
    first = {n: [float(v) for v in reference.joints[keys[0]][i]] for i, n in enumerate(names)}
    (ref_dir / "labels.json").write_text(json.dumps({"keyframes": {str(keys[0]): first}}))
    assert main(["propose", str(ref_dir)]) == 0
    proposed = json.loads((ref_dir / "labels.proposed.json").read_text())["keyframes"]
    assert sorted(int(k) for k in proposed) == keys
    # The coach's own labels are kept as they are (to the document's 0.01 px).
    kept = np.array([proposed[str(keys[0])][n] for n in names])
    np.testing.assert_allclose(kept, np.array([first[n] for n in names]), atol=0.006)
    assert "1 key frames labelled, 4 proposed" in capsys.readouterr().out
    # Nothing labelled yet: said, not a traceback.
    (ref_dir / "labels.json").write_text(json.dumps({"keyframes": {}}))
    assert main(["propose", str(ref_dir)]) == 2
    assert "label at least one key frame" in capsys.readouterr().err


def test_a_cut_off_clip_gets_a_message_without_ffmpeg_noise(tmp_path: Path):
    import subprocess
    import sys

    from coach_core.synthetic import render_clip

    from .conftest import write_mp4

    clip, frames = render_clip("golf", noise=2.0, seed=4)
    images = list(frames)
    whole = tmp_path / "whole.mp4"
    write_mp4(whole, images, [i / clip.fps for i in range(len(images))])
    cut = tmp_path / "cut.mp4"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) // 3])
    environment = {k: v for k, v in os.environ.items() if k != "OPENCV_FFMPEG_LOGLEVEL"}
    done = subprocess.run(
        [sys.executable, "-m", "coach_core.cli", "keyframes", str(cut),
         "--out", str(tmp_path / "r")],
        capture_output=True, text=True, env=environment, timeout=120,
    )  # fmt: skip
    # Either the decodable part is proposed, or a message says why not: never a traceback, and
    # none of FFmpeg's own complaints about the damaged stream.
    assert "Traceback" not in done.stderr
    assert "@ 0x" not in done.stderr, done.stderr
    assert "@ 0x" not in done.stdout, done.stdout
    assert done.returncode in (0, 2)
    if done.returncode == 2:
        assert done.stderr.startswith("coach: error")


def test_demo_writes_clips_and_the_references_true_joints(tmp_path: Path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--tempo", "1.3"]) == 0
    printed = capsys.readouterr().out
    assert "PCK@0.2" in printed
    reference, trial = probe_video(tmp_path / "reference.mp4"), probe_video(tmp_path / "trial.mp4")
    truth = json.loads((tmp_path / "reference_truth.json").read_text())
    assert truth["fps"] == reference.fps
    assert len(truth["joints"]) == reference.n_frames
    assert set(truth["joints"]["0"]) >= {"head", "left_wrist", "right_ankle"}
    assert trial.n_frames > reference.n_frames  # a slower swing, 1.3 times as long


def test_analyse_runs_the_workers_pipeline_in_one_command(clips, tmp_path: Path, capsys):
    folder, reference, _ = clips
    ref_dir = tmp_path / "ref"
    assert main(["keyframes", str(folder / "reference.mp4"), "--out", str(ref_dir),
                 "--budget", "8", "--quiet"]) == 0  # fmt: skip
    keys = json.loads((ref_dir / "reference.json").read_text())["keyframes"]
    names = json.loads((ref_dir / "labels.template.json").read_text())["keyframes"][str(keys[0])]
    labels = {
        str(k): {n: [float(v) for v in reference.joints[k][i]] for i, n in enumerate(names)}
        for k in keys
    }
    (ref_dir / "labels.json").write_text(json.dumps({"keyframes": labels}))
    model = tmp_path / "model.json"  # the reference clip tracked: what trials compare with
    assert main(["track", str(folder / "reference.mp4"), "--reference", str(ref_dir),
                 "--out", str(model), "--quiet"]) == 0  # fmt: skip
    tracked = tmp_path / "trial.json"
    assert main(["track", str(folder / "trial.mp4"), "--reference", str(ref_dir),
                 "--out", str(tracked), "--quiet"]) == 0  # fmt: skip
    out = tmp_path / "out"
    assert main(["analyse", str(folder / "trial.mp4"), "--reference", str(ref_dir),
                 "--compare", str(model), "--out", str(out), "--quiet"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    for name in ("joints.json", "assessment.json", "hand_height.png", "pace.png", "overlay.mp4"):
        assert (out / name).is_file(), name
        assert name in printed
    # The same tracking as 'coach track', with the key-frame count the pace curve needs.
    once = json.loads((out / "joints.json").read_text())
    assert once["joints"] == json.loads(tracked.read_text())["joints"]
    assert (
        once["reference_frames"]
        == json.loads((ref_dir / "reference.json").read_text())["association"].__len__()
    )
    assessment = json.loads((out / "assessment.json").read_text())
    assert assessment["pace"]["reference"] == "model"
    assert assessment["pace"]["keyframe_progress"] is not None
    assert assessment["metrics"]["backswing_height"]["reference"] is not None
    assert probe_video(out / "overlay.mp4").n_frames == len(once["joints"])
