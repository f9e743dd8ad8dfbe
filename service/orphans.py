"""Files nothing refers to: an upload whose request died between storing the video and
committing its row (a killed API process), or a temporary ``.part`` file of an upload cut
short. They are removed once they are old enough that no request can still be writing them."""

from __future__ import annotations

import logging
import time
import uuid
from pathlib import Path

from sqlalchemy import select

from .db import Database
from .models import Coach, PracticeSession, Reference, Trial
from .storage import LocalStorage

log = logging.getLogger("virtual_coach.orphans")

#: Folders under a coach whose names are the ids of rows, and the column of those ids.
_OWNED = {"trials": Trial.id, "references": Reference.id, "sessions": PracticeSession.id}


def sweep_orphans(
    database: Database,
    storage: LocalStorage,
    older_than_s: float,
    upload_expiry_s: float | None = None,
) -> list[str]:
    """Delete what no row refers to and nothing has touched for ``older_than_s``, and resumable
    uploads not written to for ``upload_expiry_s``; returns the storage keys deleted."""
    cutoff = time.time() - older_than_s
    removed: list[str] = []
    if upload_expiry_s is not None:
        stale = time.time() - upload_expiry_s
        for upload in storage.root.glob("coaches/*/uploads/*"):
            if _newest(upload) < stale:
                key = str(upload.relative_to(storage.root))
                storage.delete(key)
                removed.append(key)
    for part in storage.root.rglob(".*.part"):
        try:
            if part.stat().st_mtime < cutoff:
                part.unlink(missing_ok=True)
                removed.append(str(part.relative_to(storage.root)))
        except FileNotFoundError:  # renamed into place meanwhile
            continue
    coaches_dir = storage.root / "coaches"
    if not coaches_dir.is_dir():
        return removed
    with database.session_scope() as session:
        coaches = {str(c) for c in session.scalars(select(Coach.id))}
        known = {
            kind: {str(i) for i in session.scalars(select(ids))} for kind, ids in _OWNED.items()
        }
    for coach_dir in coaches_dir.iterdir():
        for kind in _OWNED:
            for folder in (coach_dir / kind).glob("*"):
                if not _is_uuid(folder.name) or folder.name in known[kind]:
                    continue
                if coach_dir.name in coaches and _newest(folder) >= cutoff:
                    continue  # perhaps an upload still on its way to its row
                storage.delete(str(folder.relative_to(storage.root)))
                removed.append(str(folder.relative_to(storage.root)))
    for key in removed:
        log.info("removed orphan %s", key)
    return removed


def _is_uuid(name: str) -> bool:
    try:
        uuid.UUID(name)
    except ValueError:
        return False
    return True


def _newest(folder: Path) -> float:
    """The latest modification time of ``folder`` or anything in it (now, if it changes under
    the sweep)."""
    try:
        return max([p.stat().st_mtime for p in folder.rglob("*")] + [folder.stat().st_mtime])
    except FileNotFoundError:
        return time.time()
