from pathlib import Path

import numpy as np
import pytest

from coach_core.errors import (
    CorruptVideoError,
    EmptyVideoError,
    NotAVideoError,
    VideoTooLargeError,
    VideoTooLongError,
)
from coach_core.synthetic import write_clip
from coach_core.video import iter_frames, probe_video


@pytest.fixture(scope="module")
def clip_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("video") / "swing.mp4"
    write_clip(path, motion="jacks", duration_s=1.0, width=160, height=120, fps=25.0)
    return path


def test_probe_counts_decoded_frames(clip_path: Path):
    info = probe_video(clip_path)
    assert (info.width, info.height) == (160, 120)
    assert info.fps == pytest.approx(25.0)
    assert info.n_frames == 25
    assert info.duration_s == pytest.approx(1.0)


def test_frames_stream_one_at_a_time_and_downscale(clip_path: Path):
    stream = iter_frames(clip_path, max_side=80)
    first = next(stream)
    assert first.shape == (60, 80, 3)
    assert sum(1 for _ in stream) == 24
    window = list(iter_frames(clip_path, start=5, stop=9))
    assert len(window) == 4


def test_text_file_is_not_a_video(tmp_path: Path):
    path = tmp_path / "notes.mp4"
    path.write_text("these are my swing notes, not a video")
    with pytest.raises(NotAVideoError, match="not a video"):
        probe_video(path)


def test_missing_file(tmp_path: Path):
    with pytest.raises(NotAVideoError, match="no such file"):
        probe_video(tmp_path / "absent.mp4")


def test_empty_file(tmp_path: Path):
    path = tmp_path / "empty.mp4"
    path.write_bytes(b"")
    with pytest.raises(EmptyVideoError, match="empty"):
        probe_video(path)


@pytest.mark.parametrize("keep", [0.05, 0.5])
def test_truncated_video_is_corrupt(clip_path: Path, tmp_path: Path, keep: float):
    data = clip_path.read_bytes()
    path = tmp_path / "truncated.mp4"
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(CorruptVideoError) as caught:
        probe_video(path)
    assert caught.value.field == "video"


def test_garbled_stream_is_corrupt(clip_path: Path, tmp_path: Path):
    data = bytearray(clip_path.read_bytes())
    rng = np.random.default_rng(0)
    # Keep the container header, scramble everything after it.
    data[64:] = rng.integers(0, 256, len(data) - 64, dtype=np.uint8).tobytes()
    path = tmp_path / "garbled.mp4"
    path.write_bytes(bytes(data))
    with pytest.raises(CorruptVideoError):
        probe_video(path)


def test_limits(clip_path: Path):
    with pytest.raises(VideoTooLongError, match=r"limit is 0\.5 s"):
        probe_video(clip_path, max_duration_s=0.5)
    with pytest.raises(VideoTooLargeError, match="160x120"):
        probe_video(clip_path, max_pixels=100 * 100)
    assert probe_video(clip_path, max_duration_s=2.0, max_pixels=200 * 200).n_frames == 25
