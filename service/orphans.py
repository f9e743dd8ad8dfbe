"""Files nothing refers to: an upload whose request died between storing the video and
committing its row (a killed API process), or a temporary ``.part`` file of an upload cut
short. They are removed once they are old enough that no request can still be writing them."""

from __future__ import annotations

import logging
import time
import uuid

from sqlalchemy import select

from .db import Database
from .models import Coach, PracticeSession, Reference, Trial
from .storage import Storage

log = logging.getLogger("virtual_coach.orphans")

#: Folders under a coach whose names are the ids of rows, and the column of those ids.
_OWNED = {"trials": Trial.id, "references": Reference.id, "sessions": PracticeSession.id}


def sweep_orphans(
    database: Database,
    storage: Storage,
    older_than_s: float,
    upload_expiry_s: float | None = None,
) -> list[str]:
    """Delete what no row refers to and nothing has touched for ``older_than_s``, and resumable
    uploads not written to for ``upload_expiry_s``; returns the storage keys deleted.

    Looks at the local folder and, when storage has one, the object store: a file cut off on
    one machine is found by the sweep of any."""
    now = time.time()
    cutoff = now - older_than_s
    removed: list[str] = []
    # The newest write under each row's folder, coaches/<coach>/<kind>/<id>.
    newest: dict[str, float] = {}
    for key, modified in storage.files().items():
        parts = key.split("/")
        if parts[-1].startswith(".") and parts[-1].endswith(".part"):
            if modified < cutoff:
                storage.delete(key)
                removed.append(key)
            continue
        if len(parts) >= 5 and parts[0] == "coaches":
            folder = "/".join(parts[:4])
            newest[folder] = max(newest.get(folder, 0.0), modified)
    for directory in storage.root.glob("coaches/*/*/*"):
        try:
            if directory.is_dir():
                folder = str(directory.relative_to(storage.root))
                newest[folder] = max(newest.get(folder, 0.0), directory.stat().st_mtime)
        except FileNotFoundError:  # removed meanwhile
            continue
    with database.session_scope() as session:
        coaches = {str(c) for c in session.scalars(select(Coach.id))}
        known = {
            kind: {str(i) for i in session.scalars(select(ids))} for kind, ids in _OWNED.items()
        }
    for folder, modified in sorted(newest.items()):
        _, coach, kind, name = folder.split("/")
        if kind == "uploads":
            if upload_expiry_s is not None and modified < now - upload_expiry_s:
                storage.delete(folder)
                removed.append(folder)
            continue
        if kind not in _OWNED or not _is_uuid(name) or name in known[kind]:
            continue
        if coach in coaches and modified >= cutoff:
            continue  # perhaps an upload still on its way to its row
        storage.delete(folder)
        removed.append(folder)
    for key in removed:
        log.info("removed orphan %s", key)
    return removed


def _is_uuid(name: str) -> bool:
    try:
        uuid.UUID(name)
    except ValueError:
        return False
    return True
