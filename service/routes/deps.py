"""What every route shares: the request's database session, the coach its key names,
paging, the commit that hands a job over, and how jobs, references and videos are sent."""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Query, Request, Response, UploadFile
from fastapi.responses import FileResponse
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from .. import services, uploads
from ..errors import Invalid, NotFound
from ..jobs import hand_over
from ..models import Coach, Job, Reference, now
from ..schemas import JobOut, KeyFrameOut, ReferenceOut
from ..storage import StorageUnavailable

log = logging.getLogger("virtual_coach.api")
T = TypeVar("T")


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.database.session_scope() as session:
        yield session


#: The request's transaction commits before the response is sent: a 201 is only ever sent for
#: what is stored, and a failing commit answers with its error. Routes that write commit
#: themselves, in the thread that wrote: a write lock (SQLite) is never held while the request
#: waits for another thread to finish it.
SessionDep = Annotated[Session, Depends(get_session, scope="function")]


#: The two ways to send a coach's API key, declared so the OpenAPI document (and its
#: "Authorize" button) knows them; the key itself is checked in :func:`get_coach`.
BEARER = HTTPBearer(auto_error=False, description="The coach's API key as a bearer token.")
API_KEY = APIKeyHeader(name="X-API-Key", auto_error=False, description="The coach's API key.")


def get_coach(
    session: SessionDep,
    bearer: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)] = None,
    x_api_key: Annotated[str | None, Depends(API_KEY)] = None,
) -> Coach:
    key = bearer.credentials.strip() if bearer is not None else x_api_key
    return services.authenticate(session, key)


class Page:
    """``limit`` and ``offset`` of a list; the answer carries ``X-Total-Count`` and, while
    there is more, a ``Link: <...>; rel="next"`` header."""

    def __init__(
        self,
        limit: Annotated[int, Query(ge=1, le=500, description="Items per page.")] = 100,
        offset: Annotated[int, Query(ge=0, le=10**9, description="Items to skip.")] = 0,
    ) -> None:
        self.limit, self.offset = limit, offset

    def answer(self, request: Request, response: Response, rows: Any, total: int) -> Any:
        response.headers["X-Total-Count"] = str(total)
        if self.offset + self.limit < total:
            following = request.url.include_query_params(offset=self.offset + self.limit)
            response.headers["Link"] = f'<{following}>; rel="next"'
        return rows


PageDep = Annotated[Page, Depends()]


CoachDep = Annotated[Coach, Depends(get_coach)]

#: Requests that may wait at once (``wait``): each holds a worker thread of the API while it
#: waits, so beyond these a request answers at once, as it would without ``wait``.
MAX_WAITING = 8
_waiting = threading.BoundedSemaphore(MAX_WAITING)
#: How often a waiting request reads its row again, seconds.
WAIT_POLL_S = 0.1

WaitDep = Annotated[
    float,
    Query(
        ge=0, le=60,
        description="Seconds (at most 60) to wait before answering while what is read is at "
        "work (a trial queued or processing, a job queued or running, a reference processing "
        "or tracking): the answer comes as soon as that ends, or with its state at the end "
        "of the wait. Saves an app polling; 0 answers at once. A server already holding many "
        "waiting requests answers at once.",
    ),
]  # fmt: skip


def wait_for(
    session: Session, read: Callable[[], T], finished: Callable[[T], bool], seconds: float
) -> T:
    """``read()``, again every :data:`WAIT_POLL_S` until ``finished`` says so or ``seconds``
    have passed. The request's transaction is ended before each pause, so that no read lock
    is held while the worker writes the row."""
    row = read()
    if seconds <= 0 or finished(row) or not _waiting.acquire(blocking=False):
        return row
    try:
        deadline = time.monotonic() + seconds
        while (remaining := deadline - time.monotonic()) > 0:
            session.rollback()  # nothing was written: this only ends the read transaction
            time.sleep(min(WAIT_POLL_S, remaining))
            session.expire_all()
            row = read()
            if finished(row):
                break
    finally:
        _waiting.release()
    return row


def commit_and_enqueue(request: Request, session: Session, job: Job | None) -> None:
    """Commit the request's work with its job (the job row is the outbox), then hand the job
    to the workers. A job never runs before the rows and files it needs are durable; a hand-off
    that fails leaves the job queued and marked undelivered, and the dispatcher's sweep hands
    it over again (so does the next start)."""
    if job is not None:
        job.dispatched_at = now()
    session.commit()
    if job is not None:
        hand_over(request.app.state.database, request.app.state.dispatcher, job.id)


def job_out(request: Request, job: Job | None) -> JobOut | None:
    if job is None:
        return None
    out = JobOut.model_validate(job)
    out.url = str(request.url_for("get_job", job_id=job.id))
    return out


def reference_out(request: Request, reference: Reference) -> ReferenceOut:
    labelled = set(((reference.labels or {}).get("keyframes") or {}).keys())
    frames = [
        KeyFrameOut(
            frame=k,
            thumbnail_url=str(
                request.url_for("keyframe_thumbnail", reference_id=reference.id, frame=k)
            ),
            labelled=str(k) in labelled,
        )
        for k in reference.keyframes or []
    ]
    return ReferenceOut(
        id=reference.id, name=reference.name, motion=reference.motion, status=reference.status,
        fps=reference.fps, width=reference.width, height=reference.height,
        n_frames=reference.n_frames, keyframe_budget=reference.keyframe_budget,
        keyframes=frames, events=reference.events,
        labels=reference.labels,
        error=reference.error, created_at=reference.created_at,
    )  # fmt: skip


def stored_file(request: Request, key: str, media_type: str, what: str) -> FileResponse:
    """The stored file ``key`` as the response; a 404 naming ``what`` when storage has lost it
    (removed by hand, or never sent to the object store)."""
    path = request.app.state.storage.path(key)
    if not path.is_file():
        raise NotFound(f"{what} is not in storage", field=None)
    return FileResponse(path, media_type=media_type)


def file_chunks(upload: UploadFile, size: int = 1 << 20) -> Iterator[bytes]:
    while chunk := upload.file.read(size):
        yield chunk


VIDEO_FILE = "the {}, MP4/MOV/AVI/MKV (or name a resumable upload as upload_id)"
REFERENCE_FILE = VIDEO_FILE.format("reference trial")
UPLOAD_ID = (
    "A complete resumable upload (POST /v1/uploads) to use as the video, in place of the file; "
    "it is used up."
)


def video_source(
    request: Request, coach: Coach, video: UploadFile | None, upload_id: uuid.UUID | None
) -> tuple[Iterator[bytes], str | None]:
    """The video's bytes and type: the file sent, or a complete resumable upload."""
    if upload_id is not None and video is None:
        state = request.app.state
        return uploads.completed_bytes(state.storage, state.settings, coach, upload_id)
    if video is None or upload_id is not None:
        raise Invalid(
            "send the video either as a file (video) or as a complete resumable upload "
            "(upload_id): one of the two",
            field="video",
        )
    return file_chunks(video), video.content_type


def used_up(request: Request, coach: Coach, upload_id: uuid.UUID | None) -> None:
    """A resumable upload, once a trial or reference holds its copy, is gone."""
    if upload_id is not None:
        request.app.state.storage.delete(uploads.folder(coach.id, upload_id))


def erase(request: Request, session: Session, folders: list[str]) -> Response:
    """Commit a deletion, then remove its files (a file left by a failure here is swept as an
    orphan; a file removed before a failed commit would be lost)."""
    session.commit()
    for folder in folders:
        try:
            request.app.state.storage.delete(folder)
        except StorageUnavailable:  # the rows are gone: the orphan sweep removes the rest
            log.warning("erased %s, its files are left to the orphan sweep", folder)
    return Response(status_code=204)
