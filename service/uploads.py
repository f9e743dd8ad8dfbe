"""Resumable uploads: a video sent in pieces, for a phone on a poor network.

In the manner of the tus protocol's core (tus.io, 1.0): the client declares the length and
gets an upload; it sends pieces, each at the offset the server holds (``Upload-Offset``); after a
lost connection it asks for that offset and goes on from it. The bytes that arrived before a
connection dropped are kept. A complete upload is then named (``upload_id``) where a trial or a
reference would take its video file, and is used up by it.

An upload lives in its coach's folder (``coaches/<coach>/uploads/<id>/``): ``upload.json`` (its
length, content type and creation time) and ``pieces/``, the bytes received so far, one file a
piece named by the offset it starts at; their sizes add up to the offset. With an object store,
each piece is sent once, as it ends: a machine that receives the next piece fetches only the
pieces it has not seen, so an upload of n pieces moves its bytes once, not n times. Uploads
older than ``Settings.upload_expiry_s`` are removed by the orphan sweep.
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import uuid
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

from .errors import Conflict, Invalid, NotFound, TooLarge
from .models import Coach
from .services import VIDEO_TYPES, check_type
from .settings import Settings
from .storage import Storage


@dataclass(frozen=True)
class Upload:
    """An upload and how far it has come."""

    id: uuid.UUID
    length: int
    offset: int
    content_type: str
    created_at: datetime
    expires_at: datetime

    @property
    def complete(self) -> bool:
        return self.offset == self.length


def uploads_folder(coach_id: uuid.UUID) -> str:
    """The storage key of the folder that holds a coach's uploads."""
    return f"coaches/{coach_id}/uploads"


def folder(coach_id: uuid.UUID, upload_id: uuid.UUID) -> str:
    """The storage key of an upload's folder."""
    return f"{uploads_folder(coach_id)}/{upload_id}"


def create_upload(
    storage: Storage, settings: Settings, coach: Coach, length: int, content_type: str
) -> Upload:
    """A new, empty upload of ``length`` bytes of a video of ``content_type``."""
    if length > settings.max_upload_bytes:
        raise TooLarge(
            f"length {length} is over the limit of {settings.max_upload_bytes} bytes",
            field="length",
        )
    check_type(content_type, VIDEO_TYPES, "content_type")
    uploads = storage.local(uploads_folder(coach.id))
    uploads.mkdir(parents=True, exist_ok=True)
    # One creation at a time per coach on this machine, so that the count below holds.
    lock = os.open(uploads, os.O_RDONLY)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX)
        held = _open_uploads(storage, settings, coach)
        if held >= settings.max_open_uploads:
            raise Conflict(
                f"{held} uploads are open, the most a coach may hold "
                f"(COACH_MAX_OPEN_UPLOADS): use one, or DELETE one you no longer need, before "
                "starting another",
                field="length",
            )
        upload_id = uuid.uuid4()
        created = datetime.now(UTC)
        key = folder(coach.id, upload_id)
        meta = {"length": length, "content_type": content_type, "created_at": created.isoformat()}
        storage.write_stream(f"{key}/upload.json", [json.dumps(meta).encode()])
    finally:
        os.close(lock)
    return _upload(upload_id, meta, 0, settings)


def _open_uploads(storage: Storage, settings: Settings, coach: Coach) -> int:
    """How many of the coach's uploads are neither used nor expired (an expired one is left
    to the sweep); only their ``upload.json`` is read."""
    prefix = f"{uploads_folder(coach.id)}/"
    names = {p.parent.name for p in storage.local(prefix).glob("*/upload.json")}
    if storage.remote is not None:  # begun on another machine
        names |= {
            key[len(prefix) :].split("/", 1)[0]
            for key in storage.remote.under(prefix)
            if key.endswith("/upload.json")
        }
    now = datetime.now(UTC)
    count = 0
    for name in names:
        try:
            meta = json.loads(storage.path(f"{prefix}{name}/upload.json").read_text())
            upload = _upload(uuid.UUID(name), meta, 0, settings)
        except (FileNotFoundError, ValueError, KeyError):
            continue
        count += upload.expires_at > now
    return count


def get_upload(storage: Storage, settings: Settings, coach: Coach, upload_id: uuid.UUID) -> Upload:
    """The coach's upload ``upload_id``; 404 if there is none (or it has expired)."""
    base = storage.path(folder(coach.id, upload_id))
    try:
        meta = json.loads((base / "upload.json").read_text())
        offset = _held(base)
    except (FileNotFoundError, ValueError):
        raise NotFound(f"no upload {upload_id}", field="upload_id") from None
    upload = _upload(upload_id, meta, offset, settings)
    if upload.expires_at <= datetime.now(UTC):
        storage.delete(folder(coach.id, upload_id))
        raise NotFound(f"upload {upload_id} has expired; start a new one", field="upload_id")
    return upload


def append(
    storage: Storage,
    settings: Settings,
    coach: Coach,
    upload_id: uuid.UUID,
    offset: int,
    chunks: Iterable[bytes],
) -> Upload:
    """Write the piece ``chunks`` at ``offset``, which must be the offset the server holds.

    One piece at a time per upload (another one arriving meanwhile is a 409). What arrives
    before the connection drops stays written; a piece that would pass the declared length is
    refused whole.
    """
    upload = get_upload(storage, settings, coach, upload_id)
    key = folder(coach.id, upload_id)
    pieces = storage.local(f"{key}/{PIECES}")
    pieces.mkdir(parents=True, exist_ok=True)
    lock = os.open(pieces, os.O_RDONLY)
    try:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise Conflict(
                f"a piece of upload {upload_id} is being received; ask its offset and go on "
                "from there once it ends",
                field="Upload-Offset",
            ) from None
        size = _held(pieces.parent)
        if offset != size:
            raise Conflict(
                f"Upload-Offset is {offset} but upload {upload_id} holds {size} bytes: send "
                f"from offset {size}",
                field="Upload-Offset",
            )
        piece = pieces / f"{offset:015d}"
        piece.unlink(missing_ok=True)  # an empty piece left by a connection that sent nothing
        try:
            with piece.open("xb") as handle:
                try:
                    for chunk in chunks:
                        if size + len(chunk) > upload.length:
                            raise Invalid(
                                f"the piece goes past the upload's length of {upload.length} bytes",
                                field="Upload-Offset",
                            )
                        handle.write(chunk)
                        size += len(chunk)
                finally:
                    handle.flush()
                    os.fsync(handle.fileno())
        except Invalid:
            piece.unlink()  # refused whole
            raise
        finally:
            # What arrived is kept, and sent to the object store for a piece that reaches
            # another machine next (while the lock is held: no other piece is being written),
            # with any earlier piece a store that was down did not take (only those unsent).
            if piece.exists() and piece.stat().st_size == 0:
                piece.unlink()
            storage.publish(f"{key}/{PIECES}")
    finally:
        os.close(lock)
    return dataclasses.replace(upload, offset=size)


def delete_upload(storage: Storage, settings: Settings, coach: Coach, upload_id: uuid.UUID) -> None:
    get_upload(storage, settings, coach, upload_id)
    storage.delete(folder(coach.id, upload_id))


def completed_bytes(
    storage: Storage, settings: Settings, coach: Coach, upload_id: uuid.UUID
) -> tuple[Iterator[bytes], str]:
    """The bytes of a complete upload, read in pieces, and its content type; 409 while it is
    incomplete."""
    upload = get_upload(storage, settings, coach, upload_id)
    if not upload.complete:
        raise Conflict(
            f"upload {upload_id} holds {upload.offset} of its {upload.length} bytes; send the "
            "rest first",
            field="upload_id",
        )
    pieces = _pieces(storage.local(folder(coach.id, upload_id)))
    return _read(pieces), upload.content_type


#: The folder of an upload's pieces.
PIECES = "pieces"


def _pieces(base: Path) -> list[Path]:
    """The pieces of the upload in ``base``, in order; an upload begun before pieces were
    kept apart holds its bytes in one file, ``data``, the first piece."""
    found = base / PIECES
    pieces = [p for p in found.iterdir() if p.name.isdigit()] if found.is_dir() else []
    legacy = base / "data"
    ordered = sorted(pieces, key=lambda p: int(p.name))
    return [legacy, *ordered] if legacy.is_file() else ordered


def _held(base: Path) -> int:
    """Bytes the upload in ``base`` holds: its offset."""
    return sum(piece.stat().st_size for piece in _pieces(base))


def _read(pieces: list[Path], size: int = 1 << 20) -> Iterator[bytes]:
    for piece in pieces:
        with piece.open("rb") as handle:
            while chunk := handle.read(size):
                yield chunk


def _upload(upload_id: uuid.UUID, meta: dict[str, object], offset: int, s: Settings) -> Upload:
    created = datetime.fromisoformat(str(meta["created_at"]))
    return Upload(
        id=upload_id,
        length=int(str(meta["length"])),
        offset=offset,
        content_type=str(meta["content_type"]),
        created_at=created,
        expires_at=created + timedelta(seconds=s.upload_expiry_s),
    )
