import dataclasses
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from coach_core.errors import (
    CorruptVideoError,
    EmptyVideoError,
    InvalidInputError,
    NotAVideoError,
    VideoTooLargeError,
    VideoTooLongError,
)
from coach_core.synthetic import render_clip, write_clip
from coach_core.video import (
    iter_frames,
    probe_and_sample,
    probe_and_spool,
    probe_video,
    read_video,
    remove_stale_spools,
    sample_indices,
    shrink,
    write_video,
)

from .conftest import another_shot, render, write_mp4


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


def _write_with_times(path: Path, times: np.ndarray, size: tuple[int, int] = (160, 120)) -> None:
    """Frames stamped at ``times``: a white disc moving across a grey ramp, so frames differ."""
    import cv2

    frames = []
    for i in range(len(times)):
        image = np.full((size[1], size[0], 3), (i * 7) % 255, np.uint8)
        cv2.circle(image, (20 + (3 * i) % 120, 60), 10, (255, 255, 255), -1)
        frames.append(image)
    write_mp4(path, frames, list(times))


def test_a_header_that_overstates_the_frame_count_is_a_warning_not_an_error(tmp_path: Path):
    whole = tmp_path / "whole.mp4"
    _write_with_times(whole, np.arange(60) / 30.0)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])  # the header still declares 60 frames
    info = probe_video(cut)
    assert info.declared_frames == 60
    assert 10 < info.n_frames < 50
    assert len(list(iter_frames(cut))) == info.n_frames
    (warning,) = info.warnings
    assert f"declares 60 frames but {info.n_frames} decode" in warning
    assert probe_video(whole).warnings == ()


def test_one_pass_gives_what_the_probe_and_the_frames_give(clip_path: Path):
    info, frames = read_video(clip_path, max_side=80)
    assert info == probe_video(clip_path)
    streamed = list(iter_frames(clip_path, max_side=80))
    assert len(frames) == len(streamed) == 25
    assert all(np.array_equal(a, b) for a, b in zip(frames, streamed, strict=True))


def _whole_and_cut(folder: Path) -> tuple[Path, Path]:
    """A clip whose header is right, and its first half, whose header overstates its frames."""
    whole = folder / "whole.mp4"
    _write_with_times(whole, np.arange(60) / 30.0)
    cut = folder / "cut.mp4"
    cut.write_bytes(whole.read_bytes()[: len(whole.read_bytes()) // 2])
    return whole, cut


def _rereads(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """The clips :mod:`coach_core.video` streams again with ``iter_frames``, from now on."""
    import coach_core.video as video

    reread: list[Path] = []

    def counted(path: Path, **options: Any) -> Any:
        reread.append(Path(path))
        return iter_frames(path, **options)

    monkeypatch.setattr(video, "iter_frames", counted)
    return reread


def test_samples_taken_while_probing_are_the_frames_spread_over_the_clip(
    clip_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    reread = _rereads(monkeypatch)
    assert sample_indices(25, 6) == [0, 5, 10, 14, 19, 24]
    assert sample_indices(3, 6) == [0, 1, 2]
    # A right header (the samples come from the probe's pass) and one that overstates the
    # frame count (the spread over 60 frames would miss the end: they are read again).
    whole, cut = _whole_and_cut(tmp_path)
    for path in (clip_path, whole, cut):
        info, samples = probe_and_sample(path, 6, max_side=80)
        assert info == probe_video(path)
        wanted = sample_indices(info.n_frames, 6)
        expected = list(iter_frames(path, max_side=80, only=wanted))
        assert len(samples) == len(expected) == 6
        assert all(np.array_equal(a, b) for a, b in zip(samples, expected, strict=True))
    # Read again only where the header's count was wrong.
    assert reread == [cut]
    with pytest.raises(InvalidInputError, match="count must be at least 1"):
        probe_and_sample(clip_path, 0)


def test_a_spooled_probe_keeps_every_frame_as_streamed_without_decoding_again(
    clip_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    import coach_core.video as video

    whole, cut = _whole_and_cut(tmp_path)
    spools = tmp_path / "spools"
    spools.mkdir()
    for path in (clip_path, whole, cut):
        streamed = list(iter_frames(path, max_side=80))
        reread = _rereads(monkeypatch)
        info, samples, spooled = probe_and_spool(path, 6, max_side=80, directory=spools)
        monkeypatch.undo()
        assert reread == []  # one decoding pass, even where the header is wrong
        # The same, and where the picture changes at once (its grey wraps from white to
        # black at frame 37 of the whole clip; its first half ends before), a cut.
        assert dataclasses.replace(info, cuts=()) == probe_video(path)
        assert info.cuts == ((37,) if path == whole else ())
        assert spooled is not None
        assert spooled.count == len(streamed) == info.n_frames
        for kept in (spooled, pickle.loads(pickle.dumps(spooled))):  # as another process has it
            frames = list(kept())
            assert len(frames) == len(streamed)
            assert all(np.array_equal(a, b) for a, b in zip(frames, streamed, strict=True))
        wanted = sample_indices(info.n_frames, 6)
        assert len(samples) == 6
        assert all(np.array_equal(streamed[i], s) for i, s in zip(wanted, samples, strict=True))
        spooled.remove()
        assert list(spools.iterdir()) == []
    # Over the limit (five frames of 80x60 here): no spool, no file, the same samples; the
    # header's 25 frames tell it before any is written.
    written: list[bool] = []
    add = video.FrameSpool.add

    def counted_add(self: Any, image: Any) -> bool:
        written.append(add(self, image))
        return written[-1]

    monkeypatch.setattr(video.FrameSpool, "add", counted_add)
    info, samples, spooled = probe_and_spool(
        clip_path, 6, max_side=80, max_bytes=5 * 80 * 60 * 3, directory=spools
    )
    monkeypatch.undo()
    assert spooled is None
    assert written == [False]
    assert list(spools.iterdir()) == []
    expected = list(iter_frames(clip_path, max_side=80, only=sample_indices(25, 6)))
    assert all(np.array_equal(a, b) for a, b in zip(samples, expected, strict=True))
    # An error while probing leaves no file either.
    with pytest.raises(VideoTooLongError):
        probe_and_spool(clip_path, 6, max_duration_s=0.5, directory=spools)
    assert list(spools.iterdir()) == []


def test_the_probe_finds_a_cut_to_another_shot_spooled_or_not(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    import coach_core.video as video

    swing = render(motion="golf", noise=2.0, width=120, height=160, seed=4)
    replay, _ = another_shot(swing)
    path = tmp_path / "cut.mp4"
    write_video(path, iter(swing.frames + replay), swing.clip.fps)
    n = len(swing.frames)
    assert n in sample_indices(2 * n, 3)  # the cut falls on a sample
    assert probe_video(path).cuts == ()  # not looked for
    spools = tmp_path / "spools"
    spools.mkdir()
    info, _, spooled = probe_and_spool(path, 3, directory=spools)
    assert spooled is not None
    spooled.remove()
    assert info.cuts == (n,)
    # Without a spool (no folder for it, or a clip too large for it), from the decoder's own
    # thumbnails, the samples' too; and from both, where the spool gives up on the way (a
    # header that understates the frames): long before the cut, just before it, just after,
    # well after.
    assert probe_and_spool(path, 3, directory=tmp_path / "no")[0].cuts == (n,)
    frame_bytes = 120 * 160 * 3
    for frames in (1, n // 2, n - 3, n - 2, n - 1, n, n + 1, n + 2, n + 5):
        monkeypatch.setattr(video.FrameSpool, "expect", lambda *_: None)
        info, _, spooled = probe_and_spool(
            path, 3, max_bytes=frames * frame_bytes, directory=spools
        )
        monkeypatch.undo()
        assert spooled is None
        assert info.cuts == (n,), frames
    # A clip of one shot has none.
    one = tmp_path / "one.mp4"
    write_video(one, iter(swing.frames), swing.clip.fps)
    assert probe_and_spool(one, 6, directory=tmp_path / "no")[0].cuts == ()


def test_a_spool_that_outgrows_its_limit_keeps_nothing(tmp_path: Path):
    from coach_core.video import FrameSpool

    frame = np.full((6, 8, 3), 7, np.uint8)
    spool = FrameSpool(3 * frame.nbytes, tmp_path)  # a header that understates the frames
    assert [spool.add(frame) for _ in range(5)] == [True, True, True, False, False]
    assert spool.finish() is None
    assert list(tmp_path.iterdir()) == []
    spool = FrameSpool(3 * frame.nbytes, tmp_path)  # frames that change size
    assert spool.add(frame)
    assert not spool.add(np.zeros((8, 6, 3), np.uint8))
    assert spool.finish() is None
    assert list(tmp_path.iterdir()) == []
    spool = FrameSpool(3 * frame.nbytes, tmp_path)
    assert spool.add(frame)
    kept = spool.finish()
    assert kept is not None
    assert kept.count == 1
    assert np.array_equal(next(kept()), frame)
    kept.remove()
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_or_no_temporary_folder_streams_the_clip_again(
    clip_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    import errno

    import coach_core.video as video

    expected = list(iter_frames(clip_path, max_side=80, only=sample_indices(25, 6)))
    # No folder to write the spool to.
    info, samples, spooled = probe_and_spool(clip_path, 6, max_side=80, directory=tmp_path / "no")
    assert spooled is None
    assert info == probe_video(clip_path)
    assert all(np.array_equal(a, b) for a, b in zip(samples, expected, strict=True))

    # The disk fills up after two frames.
    class Filling:
        def __init__(self, file: Any) -> None:
            self.file, self.frames = file, 0

        def write(self, data: Any) -> int:
            self.frames += 1
            if self.frames > 2:
                raise OSError(errno.ENOSPC, "No space left on device")
            return int(self.file.write(data))

        def __getattr__(self, name: str) -> Any:
            return getattr(self.file, name)

    start = video.FrameSpool.__init__

    def filling(self: Any, *args: Any) -> None:
        start(self, *args)
        self._file = Filling(self._file)

    monkeypatch.setattr(video.FrameSpool, "__init__", filling)
    info, samples, spooled = probe_and_spool(clip_path, 6, max_side=80, directory=tmp_path)
    monkeypatch.undo()
    assert spooled is None
    assert list(tmp_path.iterdir()) == []
    assert all(np.array_equal(a, b) for a, b in zip(samples, expected, strict=True))


def test_spools_no_process_holds_are_removed_and_only_those(tmp_path: Path):
    import fcntl
    import os
    import subprocess
    import sys

    from coach_core.video import FrameSpool

    # One left by a process killed while it tracked: nothing holds its lock any more.
    code = (
        "import os, sys; from coach_core.video import FrameSpool; "
        "spool = FrameSpool(1 << 20, sys.argv[1]); print(spool.path, flush=True); "
        "os.kill(os.getpid(), 9)"
    )
    killed = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True)
    left = Path(killed.stdout.decode().strip())
    assert killed.returncode == -9
    assert left.exists()
    # One another live process holds, one this process holds, and someone else's file.
    held_elsewhere = tmp_path / "coach-frames-live.raw"
    held_elsewhere.write_bytes(b"\0")
    handle = os.open(held_elsewhere, os.O_RDONLY)
    fcntl.flock(handle, fcntl.LOCK_EX)  # as another process's spool is held
    ours = FrameSpool(1 << 20, tmp_path)
    other = tmp_path / "someone-elses.raw"
    other.write_bytes(b"\0")
    try:
        assert remove_stale_spools(tmp_path) == 1
        assert not left.exists()
        assert held_elsewhere.exists()
        assert Path(ours.path).exists()
        assert other.exists()
    finally:
        os.close(handle)
        ours.discard()
    # Once let go of, the live one is stale too; this process's own is gone with its discard.
    assert remove_stale_spools(tmp_path) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["someone-elses.raw"]


def test_a_frame_without_a_picture_ends_the_frames_not_the_count(
    clip_path: Path, monkeypatch: pytest.MonkeyPatch
):
    import coach_core.video as video

    whole = probe_video(clip_path)
    convert = video._Decoder.picture
    converted: list[int] = []

    def lost_at_10(self: Any, frame: Any, max_side: int | None) -> Any:
        index = round(frame.time * whole.fps)  # the test clip's frames are evenly timed
        converted.append(index)
        return None if index == 10 else convert(self, frame, max_side)

    monkeypatch.setattr(video._Decoder, "picture", lost_at_10)
    streamed = list(iter_frames(clip_path))
    info, frames = read_video(clip_path)
    assert info == whole  # counted as the probe counts, timed and warned alike
    assert len(streamed) == len(frames) == 10
    assert all(np.array_equal(a, b) for a, b in zip(frames, streamed, strict=True))
    # A sample lost so is read again as iter_frames reads it: the frames before it.
    converted.clear()
    info, samples = probe_and_sample(clip_path, 6)
    assert info == whole
    assert len(samples) == 2  # frames 0 and 5 of 0, 5, 10, 14, 19 and 24
    assert 14 not in converted  # nothing is converted after the lost picture
    # Spooled, the frames stop where iter_frames stops.
    info, samples, spooled = probe_and_spool(clip_path, 6)
    assert info == whole
    assert spooled is not None
    assert spooled.count == 10
    assert len(samples) == 2
    assert all(np.array_equal(a, b) for a, b in zip(spooled(), streamed, strict=True))
    spooled.remove()


def test_variable_frame_rate_frames_are_timed_by_their_timestamps(tmp_path: Path):
    # Intervals alternating 25 ms and 50 ms, as a phone in low light records.
    steps = np.where(np.arange(59) % 2, 0.05, 0.025)
    times = np.concatenate([[0.0], np.cumsum(steps)])
    path = tmp_path / "vfr.mp4"
    _write_with_times(path, times)
    info = probe_video(path)
    assert info.variable_rate
    assert np.allclose(info.times, times, atol=1e-3)
    assert info.fps == pytest.approx(59 / times[-1], rel=1e-3)
    assert any("variable frame rate" in w for w in info.warnings)
    # Evenly spaced frames are not variable, and their times are index / fps.
    even = tmp_path / "even.mp4"
    _write_with_times(even, np.arange(30) / 30.0)
    steady = probe_video(even)
    assert not steady.variable_rate
    assert np.allclose(steady.times, np.arange(30) / 30.0, atol=1e-3)


def test_frame_times_without_usable_timestamps_fall_back_to_the_frame_rate():
    from coach_core.video import frame_times

    times, variable, warning = frame_times(np.array([0.0, 33.0, 33.0, 99.0]), 30.0)
    assert np.allclose(times, np.arange(4) / 30.0)
    assert not variable
    assert warning is not None
    assert "do not increase" in warning


def test_a_4k_clip_is_scaled_to_the_working_size_as_it_is_decoded(tmp_path: Path):
    import cv2

    from service.settings import Settings

    path = tmp_path / "uhd.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), 30.0, (3840, 2160))
    for i in range(3):
        frame = np.zeros((2160, 3840, 3), np.uint8)
        cv2.rectangle(frame, (1000 + 100 * i, 500), (1400 + 100 * i, 1800), (200, 180, 160), -1)
        writer.write(frame)
    writer.release()
    # A phone's default is within the service's limit, which guards only the decoding work.
    info = probe_video(path, max_pixels=Settings().max_video_pixels)
    assert (info.width, info.height) == (3840, 2160)
    frames = list(iter_frames(path, max_side=640))
    assert len(frames) == 3
    assert all(f.shape == (360, 640, 3) for f in frames)
    # Brought to that size in FFmpeg's scaler: where the whole frame, shrunk, has its
    # rectangle, within about a grey level and a half.
    _assert_from_the_scaler(frames, path, (640, 360), 1.5)
    box = frames[1][:, :, 0] > 80
    rows, cols = np.flatnonzero(box.any(axis=1)), np.flatnonzero(box.any(axis=0))
    # The rectangle spans source columns 1100-1500 and rows 500-1800: a sixth of that.
    assert abs(cols[0] - 1100 / 6) <= 1
    assert abs(cols[-1] - 1500 / 6) <= 1
    assert abs(rows[0] - 500 / 6) <= 1
    assert abs(rows[-1] - 1800 / 6) <= 1


@pytest.mark.parametrize(
    ("source", "size"),
    [((962, 1710), (360, 640)), ((1920, 1080), (640, 360)), ((963, 1711), (360, 640)),
     ((1281, 721), (640, 360))],
)  # fmt: skip
def test_shrinking_maps_pixel_centres_as_the_area_filter_does(
    source: tuple[int, int], size: tuple[int, int]
):
    # A linear ramp keeps its value at every output pixel's centre, (x + 0.5) / scale - 0.5:
    # the box average and the bilinear warp are both exact on it.
    width, height = source
    x, y = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    out = shrink(np.dstack([x, y, x + y]), size)
    assert out.shape == (size[1], size[0], 3)
    centre_x = (np.arange(size[0]) + 0.5) * width / size[0] - 0.5
    centre_y = (np.arange(size[1]) + 0.5) * height / size[1] - 0.5
    inner = (slice(2, -2), slice(2, -2))
    assert np.abs(out[..., 0] - centre_x[None, :])[inner].max() < 1e-3
    assert np.abs(out[..., 1] - centre_y[:, None])[inner].max() < 1e-3


def test_shrinking_a_picture_is_within_a_grey_level_of_the_area_filter():
    import cv2

    # A rendered swing frame, enlarged to a phone's portrait size, and brought back down.
    _, frames = render_clip(width=360, height=640, duration_s=0.2)
    frame = list(frames)[3]
    large = cv2.resize(frame, (962, 1710), interpolation=cv2.INTER_CUBIC)
    direct = cv2.resize(large, (360, 640), interpolation=cv2.INTER_AREA).astype(float)
    assert np.abs(shrink(large, (360, 640)) - direct).mean() < 1.0
    # A whole factor (phones' 1080x1920 to 360x640) is the area filter's own box average.
    portrait = cv2.resize(frame, (1080, 1920), interpolation=cv2.INTER_CUBIC)
    boxed = cv2.resize(portrait, (360, 640), interpolation=cv2.INTER_AREA)
    assert np.array_equal(shrink(portrait, (360, 640)), boxed)
    # Under twice smaller there is no whole block to average: the area filter itself.
    small = cv2.resize(frame, (500, 700), interpolation=cv2.INTER_CUBIC)
    expected = cv2.resize(small, (457, 640), interpolation=cv2.INTER_AREA)
    assert np.array_equal(shrink(small, (457, 640)), expected)


def test_a_clip_with_rotation_metadata_comes_upright_as_other_players_show_it(tmp_path: Path):
    import av
    import cv2

    # Filmed 320x240 (landscape sensor) and flagged to be shown turned a quarter: as a phone
    # held upright writes its clips.
    path = tmp_path / "rotated.mp4"
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=30)
        stream.width, stream.height, stream.pix_fmt = 320, 240, "yuv420p"
        stream.set_display_rotation(90)
        for _ in range(5):
            image = np.zeros((240, 320, 3), np.uint8)
            image[:60, :100] = (0, 0, 255)  # a red block in the sensor's top-left corner
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="bgr24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    info = probe_video(path)
    assert (info.width, info.height) == (240, 320)
    assert info.rotation == 270  # degrees clockwise, as OpenCV states it
    frames = list(iter_frames(path))
    assert len(frames) == 5
    assert frames[0].shape == (320, 240, 3)
    # OpenCV applies the same metadata on its own: the pictures agree.
    ok, shown = cv2.VideoCapture(str(path)).read()
    assert ok
    assert shown.shape == frames[0].shape
    assert np.abs(shown.astype(int) - frames[0]).mean() < 1.0
    red = np.argwhere(frames[0][:, :, 2] > 200).mean(axis=0)
    assert red[0] > 240
    assert red[1] < 60
    assert next(iter(iter_frames(path, max_side=160))).shape == (160, 120, 3)


def test_pictures_are_the_ones_opencv_decodes_shrunk_to_the_working_size(tmp_path: Path):
    import cv2

    # A textured 720p clip (shrunk by a whole factor of 2), and OpenCV's own capture (another
    # reader of the same decoder): the pictures agree to the bit, so the engine's results do
    # not depend on the reader.
    rng = np.random.default_rng(3)
    base = cv2.resize(rng.integers(0, 256, (36, 64, 3), dtype=np.uint8), (1280, 720))
    frames = [np.roll(base, 8 * i, axis=1) for i in range(6)]
    path = tmp_path / "hd.mp4"
    write_mp4(path, frames, list(np.arange(6) / 30.0))
    ours = list(iter_frames(path, max_side=640))
    capture = cv2.VideoCapture(str(path))
    theirs = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        theirs.append(shrink(frame, (640, 360)))
    assert len(ours) == len(theirs) == 6
    assert all(np.array_equal(a, b) for a, b in zip(ours, theirs, strict=True))
    assert ours[0].shape == (360, 640, 3)


def test_a_1080p_frame_comes_from_the_scaler(tmp_path: Path):
    import cv2

    # Where converting the whole frame and shrinking it costs more than FFmpeg's scaler
    # (1080p and larger), the scaler's pictures are taken: not the same to the bit, but
    # within a few grey levels on this high-contrast texture (about one on real clips),
    # where a picture a pixel off would differ by far more.
    rng = np.random.default_rng(5)
    size, working = (1920, 1080), (640, 360)
    base = cv2.resize(rng.integers(0, 256, (27, 48, 3), dtype=np.uint8), size)
    frames = [np.roll(base, 8 * i, axis=1) for i in range(4)]
    path = tmp_path / "large.mp4"
    write_mp4(path, frames, list(np.arange(4) / 30.0))
    ours = list(iter_frames(path, max_side=640))
    assert len(ours) == 4
    assert all(f.shape == (working[1], working[0], 3) for f in ours)
    _assert_from_the_scaler(ours, path, working, 3.0)


def _assert_from_the_scaler(
    frames: list[np.ndarray], path: Path, working: tuple[int, int], grey_levels: float
) -> None:
    """``frames``, decoded from ``path`` at the working size, are within ``grey_levels`` on
    average of the whole frames shrunk (:func:`shrink`), and not those pictures to the bit."""
    whole = [shrink(f, working) for f in iter_frames(path)]
    assert len(whole) == len(frames)
    for small, shrunk in zip(frames, whole, strict=True):
        assert np.abs(small.astype(int) - shrunk.astype(int)).mean() < grey_levels
    assert not all(np.array_equal(a, b) for a, b in zip(frames, whole, strict=True))


def test_a_frame_over_the_pixel_limit_is_refused_from_the_header_before_any_decoding(
    clip_path: Path, monkeypatch: pytest.MonkeyPatch
):
    import coach_core.video as video

    def no_decoding(_self: Any) -> Any:
        raise AssertionError("decoded before the size was checked")

    monkeypatch.setattr(video._Decoder, "frames", no_decoding)
    with pytest.raises(VideoTooLargeError, match="160x120"):
        probe_video(clip_path, max_pixels=100 * 100)


def test_a_clip_whose_tags_are_not_utf8_is_read(tmp_path: Path):
    import av

    path = tmp_path / "latin1.mp4"
    with av.open(str(path), "w", metadata_encoding="latin-1") as container:
        container.metadata["title"] = "Swing de José"  # written as Latin-1 bytes
        stream = container.add_stream("mpeg4", rate=25)
        stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
        for i in range(3):
            image = np.full((48, 64, 3), 40 * i, np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="bgr24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    info = probe_video(path)
    assert (info.n_frames, info.width, info.height) == (3, 64, 48)
    assert len(list(iter_frames(path))) == 3
