"""Local storage: atomic writes, limits and checks that leave nothing behind."""

from __future__ import annotations

from pathlib import Path

import pytest

from service.storage import Storage, StorageError


def test_a_write_is_checked_before_it_is_in_place_and_a_refusal_leaves_nothing(tmp_path: Path):
    storage = Storage(tmp_path)
    seen: list[tuple[bytes, bool]] = []

    def refuse(path: Path) -> None:
        seen.append((path.read_bytes(), storage.local("a/video.mp4").exists()))
        raise ValueError("not a video")

    with pytest.raises(ValueError, match="not a video"):
        storage.write_stream("a/video.mp4", [b"abc", b"def"], verify=refuse)
    assert seen == [(b"abcdef", False)]  # the whole file, and nothing at the key meanwhile
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == []
    assert storage.write_stream("a/video.mp4", [b"abc"], verify=lambda _: None) == 3
    assert storage.path("a/video.mp4").read_bytes() == b"abc"


def test_a_write_over_its_limit_or_outside_the_root_is_refused(tmp_path: Path):
    storage = Storage(tmp_path / "root")
    with pytest.raises(StorageError, match="more than 4 bytes"):
        storage.write_stream("a/b", [b"abc", b"def"], limit=4)
    assert not any(p.is_file() for p in (tmp_path / "root").rglob("*"))
    with pytest.raises(StorageError, match="escapes the storage root"):
        storage.path("../outside")
    storage.write_stream("a/b", [b"x"])
    assert storage.files().keys() == {"a/b"}
    storage.delete("a")
    assert not storage.exists("a/b")
