"""Local file storage under one root folder; keys are relative paths."""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterable
from pathlib import Path


class StorageError(Exception):
    pass


class LocalStorage:
    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root).resolve()
        self.root.mkdir(parents=True, exist_ok=True)

    def path(self, key: str) -> Path:
        target = (self.root / key).resolve()
        if self.root not in target.parents and target != self.root:
            raise StorageError(f"key {key!r} escapes the storage root")
        return target

    def write_stream(self, key: str, chunks: Iterable[bytes], limit: int | None = None) -> int:
        """Write ``chunks`` to ``key`` atomically (temporary file, fsync, rename); returns bytes.

        Raises StorageError (leaving nothing behind) when more than ``limit`` bytes arrive.
        """
        target = self.path(key)
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = target.with_name(f".{target.name}.{uuid.uuid4().hex}.part")
        size = 0
        try:
            with temporary.open("wb") as handle:
                for chunk in chunks:
                    size += len(chunk)
                    if limit is not None and size > limit:
                        raise StorageError(f"more than {limit} bytes")
                    handle.write(chunk)
                handle.flush()
                os.fsync(handle.fileno())
            temporary.replace(target)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
        return size

    def exists(self, key: str) -> bool:
        return self.path(key).exists()

    def delete(self, key: str) -> None:
        target = self.path(key)
        if target.is_dir():
            shutil.rmtree(target, ignore_errors=True)
        else:
            target.unlink(missing_ok=True)

    def files(self) -> list[str]:
        return sorted(str(p.relative_to(self.root)) for p in self.root.rglob("*") if p.is_file())


def owned_folder(coach_id: object, kind: str, row_id: object) -> str:
    """The storage key of a coach's row's folder: ``coaches/<coach>/<kind>/<id>`` (kind:
    trials, references or sessions)."""
    return f"coaches/{coach_id}/{kind}/{row_id}"
