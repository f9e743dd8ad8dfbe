"""HTTP layer: routes, authentication, problem documents. No business logic here."""

from __future__ import annotations

import errno
import logging
import uuid
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any, Literal

import anyio.from_thread
from fastapi import (
    APIRouter,
    Depends,
    FastAPI,
    File,
    Form,
    Header,
    Query,
    Request,
    Response,
    UploadFile,
)
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.exc import OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from . import reports, services, uploads
from . import repository as repo
from .errors import Invalid, NotFound, ServiceError, UnsupportedMedia
from .jobs import hand_over
from .models import Athlete, Coach, Job, PracticeSession, Reference, Trial, now
from .schemas import (
    ApiKeyOut,
    AthleteIn,
    AthleteMetricsOut,
    AthleteOut,
    CoachIn,
    ComparisonIn,
    ComparisonOut,
    JobOut,
    KeyFrameIn,
    KeyFrameOut,
    LabelProposalsOut,
    LabelsIn,
    Name,
    NewApiKeyOut,
    NewCoachOut,
    Problem,
    ReanalyseIn,
    ReferenceAccepted,
    ReferenceOut,
    SessionIn,
    SessionOut,
    SessionReportOut,
    SimilarReferencesOut,
    TrialAccepted,
    TrialOut,
    TrialSummaryOut,
    UploadIn,
    UploadOut,
)  # fmt: skip
from .states import JobKind, JobState, ReferenceStatus, TrialStatus

log = logging.getLogger("virtual_coach.api")

PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}}
    for code in (400, 401, 403, 404, 409, 413, 415, 422, 503)
}


def problem_response(
    status: int, type_: str, title: str, detail: str, field: str | None
) -> JSONResponse:
    body = {"type": type_, "title": title, "status": status, "detail": detail, "field": field}
    return JSONResponse(body, status_code=status, media_type="application/problem+json")


def _unavailable(detail: str) -> JSONResponse:
    response = problem_response(503, "/problems/unavailable", "Service unavailable", detail, None)
    response.headers["Retry-After"] = "5"
    return response


def install_handlers(app: FastAPI) -> None:
    """Every error the service answers is a problem document (RFC 9457)."""

    @app.exception_handler(ServiceError)
    async def _service_error(_: Request, error: ServiceError) -> JSONResponse:
        return problem_response(error.status, error.type, error.title, error.detail, error.field)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, error: RequestValidationError) -> JSONResponse:
        first = error.errors()[0] if error.errors() else {"loc": [], "msg": "invalid request"}
        parts = list(first.get("loc", []))
        if first.get("type") == "json_invalid":
            parts = ["body"]  # the location's number is a character offset, not a field
        else:
            parts = [p for p in parts if p not in ("body", "query", "path", "header")]
        field = ".".join(str(p) for p in parts) or None
        return problem_response(
            422, "/problems/invalid", "Invalid input", str(first.get("msg")), field
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, error: StarletteHTTPException) -> JSONResponse:
        cause = error.__cause__
        if isinstance(cause, ServiceError):  # raised while the body was read (its limit)
            return problem_response(
                cause.status, cause.type, cause.title, cause.detail, cause.field
            )
        titles = {404: "No such resource", 405: "Method not allowed", 400: "Bad request"}
        detail = str(error.detail)
        if error.status_code == 404 and detail == "Not Found":
            detail = f"no route {request.url.path}"
        elif error.status_code == 405:
            detail = f"{request.method} is not allowed on {request.url.path}"
        response = problem_response(
            error.status_code, "about:blank", titles.get(error.status_code, "HTTP error"),
            detail, None,
        )  # fmt: skip
        response.headers.update(error.headers or {})
        return response

    @app.exception_handler(OperationalError)
    async def _database_down(_: Request, error: OperationalError) -> JSONResponse:
        log.error("database unavailable: %s", error.orig)
        return _unavailable("the database does not answer; nothing was changed, try again shortly")

    @app.exception_handler(PoolTimeout)
    async def _busy(_: Request, error: PoolTimeout) -> JSONResponse:
        log.error("no database connection free: %s", error)
        return _unavailable("the service is too busy to answer; nothing was changed, try again")

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, error: Exception) -> JSONResponse:
        if isinstance(error, OSError) and error.errno == errno.ENOSPC:
            return problem_response(
                507, "/problems/storage-full", "Insufficient storage",
                "the service's storage is full; nothing was stored", None,
            )  # fmt: skip
        log.error("%s %s failed", request.method, request.url.path, exc_info=error)
        return problem_response(
            500, "/problems/internal", "Internal error",
            "the service failed on this request; it has been logged", None,
        )  # fmt: skip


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


def _commit_and_enqueue(request: Request, session: Session, job: Job | None) -> None:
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


def _chunks(upload: UploadFile, size: int = 1 << 20) -> Iterator[bytes]:
    while chunk := upload.file.read(size):
        yield chunk


VIDEO_FILE = "the {}, MP4/MOV/AVI/MKV (or name a resumable upload as upload_id)"
REFERENCE_FILE = VIDEO_FILE.format("reference trial")
UPLOAD_ID = (
    "A complete resumable upload (POST /v1/uploads) to use as the video, in place of the file; "
    "it is used up."
)


def _video_source(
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
    return _chunks(video), video.content_type


def _used_up(request: Request, coach: Coach, upload_id: uuid.UUID | None) -> None:
    """A resumable upload, once a trial or reference holds its copy, is gone."""
    if upload_id is not None:
        request.app.state.storage.delete(uploads.folder(coach.id, upload_id))


router = APIRouter(prefix="/v1", responses=PROBLEMS)


@router.post("/coaches", status_code=201, response_model=NewCoachOut, tags=["coaches"])
def create_coach(
    body: CoachIn, request: Request, session: SessionDep,
    x_admin_token: Annotated[str | None, Header()] = None,
) -> Any:  # fmt: skip
    """Register a coach; the answer holds its API key, shown this once. When the service
    sets ``COACH_ADMIN_TOKEN``, send it as ``X-Admin-Token``."""
    created = services.create_coach(session, request.app.state.settings, body.name, x_admin_token)
    session.commit()
    return {"coach": created.coach, "api_key": created.api_key}


def _erase(request: Request, session: Session, folders: list[str]) -> Response:
    """Commit a deletion, then remove its files (a file left by a failure here is swept as an
    orphan; a file removed before a failed commit would be lost)."""
    session.commit()
    for folder in folders:
        request.app.state.storage.delete(folder)
    return Response(status_code=204)


@router.get("/keys", response_model=list[ApiKeyOut], tags=["coaches"])
def list_keys(session: SessionDep, coach: CoachDep) -> Any:
    """The coach's API keys (their prefixes), revoked ones included."""
    return services.list_keys(session, coach)


@router.post("/keys", status_code=201, response_model=NewApiKeyOut, tags=["coaches"])
def create_key(session: SessionDep, coach: CoachDep) -> Any:
    """A new API key for the same coach (to rotate: create one, switch, revoke the old)."""
    key = services.issue_key(session, coach)
    session.commit()
    row = next(k for k in services.list_keys(session, coach) if key.startswith(k.prefix))
    return {"key": row, "api_key": key}


@router.delete("/keys/{prefix}", response_model=ApiKeyOut, tags=["coaches"])
def revoke_key(prefix: str, session: SessionDep, coach: CoachDep) -> Any:
    """Revoke a key by its prefix: requests with it are refused from now on."""
    key = services.revoke_key(session, coach, prefix)
    session.commit()
    return key


@router.post("/athletes", status_code=201, response_model=AthleteOut, tags=["athletes"])
def create_athlete(body: AthleteIn, session: SessionDep, coach: CoachDep) -> Any:
    """Add an athlete (``handed``: "right" or "left", if known)."""
    athlete = services.create_athlete(session, coach, body.name, body.handed)
    session.commit()
    return athlete


@router.get("/athletes", response_model=list[AthleteOut], tags=["athletes"])
def list_athletes(
    request: Request, response: Response, session: SessionDep, coach: CoachDep, page: PageDep
) -> Any:
    """The coach's athletes, oldest first."""
    rows, total = repo.list_owned(session, Athlete, coach.id, limit=page.limit, offset=page.offset)
    return page.answer(request, response, rows, total)


@router.get("/athletes/{athlete_id}", response_model=AthleteOut, tags=["athletes"])
def get_athlete(athlete_id: uuid.UUID, session: SessionDep, coach: CoachDep) -> Any:
    """One athlete: name, handedness and when added."""
    return services.get_owned(session, Athlete, coach, athlete_id, "athlete")


@router.get("/athletes/{athlete_id}/metrics", response_model=AthleteMetricsOut, tags=["athletes"])
def athlete_metrics(athlete_id: uuid.UUID, session: SessionDep, coach: CoachDep) -> Any:
    """The athlete's own range of each backswing measure (least, median, most) over their
    latest 100 analysed trials: what a trial's value is read against beside the reference's."""
    return services.athlete_metrics(session, coach, athlete_id)


@router.delete("/athletes/{athlete_id}", status_code=204, tags=["athletes"])
def delete_athlete(
    athlete_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Response:
    """Erase an athlete and everything stored of them: trials with their videos, joints, plots
    and drawn videos, practice sessions with their reports, and the jobs of those trials."""
    return _erase(request, session, services.delete_athlete(session, coach, athlete_id))


@router.post("/sessions", status_code=201, response_model=SessionOut, tags=["sessions"])
def create_session(body: SessionIn, session: SessionDep, coach: CoachDep) -> Any:
    """Open a practice session for one of the coach's athletes; trials uploaded with its id
    make up its report."""
    practice = services.create_session(session, coach, body.athlete_id, body.name)
    session.commit()
    return practice


@router.get("/sessions", response_model=list[SessionOut], tags=["sessions"])
def list_practice_sessions(
    request: Request, response: Response, session: SessionDep, coach: CoachDep, page: PageDep,
    athlete_id: uuid.UUID | None = None, since: datetime | None = None,
    until: datetime | None = None,
) -> Any:  # fmt: skip
    """The coach's practice sessions, oldest first; of one athlete, created in ``[since,
    until)``."""
    rows, total = repo.list_owned(
        session, PracticeSession, coach.id, limit=page.limit, offset=page.offset,
        athlete_id=athlete_id, since=since, until=until,
    )  # fmt: skip
    return page.answer(request, response, rows, total)


@router.get("/sessions/{session_id}", response_model=SessionOut, tags=["sessions"])
def get_practice_session(session_id: uuid.UUID, session: SessionDep, coach: CoachDep) -> Any:
    """One practice session."""
    return services.get_owned(session, PracticeSession, coach, session_id, "session")


@router.delete("/sessions/{session_id}", status_code=204, tags=["sessions"])
def delete_practice_session(
    session_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Response:
    """Remove a practice session and its report; its trials stay, without a session."""
    return _erase(request, session, services.delete_session(session, coach, session_id))


@router.get("/sessions/{session_id}/report", tags=["sessions"], response_model=SessionReportOut)
def session_report(
    session_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """The session's report as JSON: per trial events, tempo and metrics; consistency; the
    trials most and least like the reference; the MDS map of backswing tops. The one the
    worker wrote once the session's last trial was analysed, while it is current."""
    storage = request.app.state.storage
    written = reports.stored_report(session, storage, coach, session_id, "report.json")
    if written is not None:
        return FileResponse(written, media_type="application/json")
    return reports.public(reports.session_report(session, storage, coach, session_id))


@router.get("/sessions/{session_id}/report.html", tags=["sessions"], response_class=HTMLResponse)
def session_report_html(
    session_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """The same report as a self-contained HTML page (plots embedded)."""
    report = reports.session_report(session, request.app.state.storage, coach, session_id)
    # Trials link to their pages (a browser opening the report has the coach's key there).
    trial_url = str(request.url_for("trial_page", trial_id=uuid.UUID(int=0))).replace(
        str(uuid.UUID(int=0)), "{trial_id}"
    )
    return HTMLResponse(reports.render_html(report, trial_url))


@router.get(
    "/sessions/{session_id}/report.pdf", tags=["sessions"], response_class=Response,
    responses={200: {"content": {"application/pdf": {}}, "description": "The report as PDF."}},
)  # fmt: skip
def session_report_pdf(
    session_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Response:
    """The same report as a PDF to print or send (A4: the trials' table, consistency and
    likeness to the reference, then the pace curves and the map of backswing tops). The one
    the worker wrote, while it is current."""
    storage = request.app.state.storage
    disposition = {"Content-Disposition": f'inline; filename="session-{session_id}.pdf"'}
    written = reports.stored_report(session, storage, coach, session_id, "report.pdf")
    if written is not None:
        return FileResponse(written, media_type="application/pdf", headers=disposition)
    report = reports.session_report(session, storage, coach, session_id)
    return Response(reports.render_pdf(report), media_type="application/pdf", headers=disposition)


@router.post("/references", status_code=202, response_model=ReferenceAccepted, tags=["references"])
def create_reference(
    request: Request, session: SessionDep, coach: CoachDep,
    name: Annotated[Name, Form()],
    video: Annotated[UploadFile | None, File(description=REFERENCE_FILE)] = None,
    upload_id: Annotated[uuid.UUID | None, Form(description=UPLOAD_ID)] = None,
    motion: Annotated[str, Form(max_length=40)] = "golf",
    background: Annotated[UploadFile | None, File(description="empty-scene plate")] = None,
    keyframes: Annotated[int | None, Form(ge=1, le=40, description=(
        "Propose exactly this many key frames, chosen to cover the poses: fewer to label, "
        "less accurate between them. Default: the thesis's threshold rule (up to 40)."))] = None,
) -> Any:  # fmt: skip
    """Upload a reference trial (and, optionally, a plate of the empty scene). 202 with a job
    that proposes its key frames; the reference is then ``labelling``."""
    state = request.app.state
    chunks, video_type = _video_source(request, coach, video, upload_id)
    reference, job = services.create_reference(
        session, state.storage, state.settings, coach, name=name, motion=motion,
        video=chunks, video_type=video_type,
        background=_chunks(background) if background is not None else None,
        background_type=background.content_type if background is not None else None,
        keyframe_budget=keyframes,
    )  # fmt: skip
    _commit_and_enqueue(request, session, job)
    _used_up(request, coach, upload_id)
    return {"reference": reference_out(request, reference), "job": job_out(request, job)}


@router.get("/references", response_model=list[ReferenceOut], tags=["references"])
def list_references(
    request: Request, response: Response, session: SessionDep, coach: CoachDep, page: PageDep,
    status: ReferenceStatus | None = None,
    motion: str | None = None,
) -> Any:  # fmt: skip
    """The coach's references, oldest first; filtered by status and motion."""
    rows, total = repo.list_owned(
        session, Reference, coach.id, limit=page.limit, offset=page.offset, status=status,
        motion=motion,
    )  # fmt: skip
    return page.answer(request, response, [reference_out(request, r) for r in rows], total)


@router.get("/references/{reference_id}", response_model=ReferenceOut, tags=["references"])
def get_reference(
    reference_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """One reference: status, key frames (labelled or not, with thumbnails), labels, events."""
    return reference_out(
        request, services.get_owned(session, Reference, coach, reference_id, "reference")
    )


@router.delete("/references/{reference_id}", status_code=204, tags=["references"])
def delete_reference(
    reference_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Response:
    """Remove a reference that no trial is measured against (409 otherwise), with its files."""
    return _erase(request, session, services.delete_reference(session, coach, reference_id))


@router.get(
    "/references/{reference_id}/keyframes/{frame}/thumbnail",
    response_class=FileResponse, tags=["references"], name="keyframe_thumbnail",
)  # fmt: skip
def keyframe_thumbnail(
    reference_id: uuid.UUID, frame: int, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """The picture of one key frame, as the labelling page shows it (PNG)."""
    reference = services.get_owned(session, Reference, coach, reference_id, "reference")
    if frame not in (reference.keyframes or []):
        raise NotFound(
            f"frame {frame} is not a key frame of reference {reference_id}", field="frame"
        )
    path = request.app.state.storage.path(f"{reference.folder_key}/keyframe_{frame:05d}.png")
    return FileResponse(path, media_type="image/png")


@router.put(
    "/references/{reference_id}/labels",
    status_code=202,
    response_model=ReferenceAccepted,
    tags=["references"],
)
def put_labels(
    reference_id: uuid.UUID, body: LabelsIn, request: Request, session: SessionDep,
    coach: CoachDep,
) -> Any:  # fmt: skip
    """Save joints for some or all key frames (full-resolution pixels, y down; null for a
    hidden joint). Once every key frame is labelled, 202 with the job that tracks the
    reference; before, the labels are kept and the reference stays ``labelling``."""
    reference, job = services.set_labels(session, coach, reference_id, body.model_dump())
    _commit_and_enqueue(request, session, job)
    return {"reference": reference_out(request, reference), "job": job_out(request, job)}


@router.get(
    "/references/{reference_id}/proposals",
    response_model=LabelProposalsOut,
    tags=["references"],
)
def label_proposals(
    reference_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """Joints proposed for the key frames not labelled yet, tracked from the labelled ones (and
    from the coach's earlier references of the same motion and frame size), each point with its
    confidence; ``order`` is the order to show them in. Save a confirmed frame with
    ``PUT .../labels`` and ask again: every confirmed frame improves the rest."""
    return services.label_proposals(session, request.app.state.storage, coach, reference_id)


@router.post(
    "/references/{reference_id}/keyframes",
    status_code=201,
    response_model=ReferenceOut,
    tags=["references"],
)
def add_keyframe(
    reference_id: uuid.UUID, body: KeyFrameIn, request: Request, session: SessionDep,
    coach: CoachDep,
) -> Any:  # fmt: skip
    """Make any frame of the reference's video a key frame, to be labelled."""
    state = request.app.state
    reference = services.add_keyframe(session, state.storage, coach, reference_id, body.frame)
    session.commit()
    return reference_out(request, reference)


@router.delete(
    "/references/{reference_id}/keyframes/{frame}",
    response_model=ReferenceAccepted,
    tags=["references"],
)
def remove_keyframe(
    reference_id: uuid.UUID, frame: int, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """Drop a key frame and its labels; the reference is tracked again once every key frame
    left is labelled."""
    reference, job = services.remove_keyframe(
        session, request.app.state.storage, coach, reference_id, frame
    )
    _commit_and_enqueue(request, session, job)
    return {"reference": reference_out(request, reference), "job": job_out(request, job)}


def upload_out(request: Request, upload: uploads.Upload, response: Response) -> UploadOut:
    response.headers["Upload-Offset"] = str(upload.offset)
    response.headers["Upload-Length"] = str(upload.length)
    return UploadOut(
        id=upload.id, length=upload.length, offset=upload.offset, complete=upload.complete,
        content_type=upload.content_type, created_at=upload.created_at,
        expires_at=upload.expires_at, url=str(request.url_for("get_upload", upload_id=upload.id)),
    )  # fmt: skip


@router.post("/uploads", status_code=201, response_model=UploadOut, tags=["uploads"])
def create_upload(body: UploadIn, request: Request, response: Response, coach: CoachDep) -> Any:
    """Start a resumable upload of a video of ``length`` bytes, for a phone on a poor network.

    Send it in pieces with ``PATCH`` (any size up to the rest), each at the offset the upload
    holds; after a lost connection ``GET`` (or ``HEAD``) tells that offset, and the bytes that
    arrived before the loss are kept. A complete upload is named as ``upload_id`` in
    ``POST /v1/trials`` or ``POST /v1/references`` in place of the file, and is used up there;
    unused, it is removed after a day (``COACH_UPLOAD_EXPIRY_S``)."""
    state = request.app.state
    upload = uploads.create_upload(
        state.storage, state.settings, coach, body.length, body.content_type
    )
    out = upload_out(request, upload, response)
    response.headers["Location"] = out.url
    return out


@router.get("/uploads/{upload_id}", response_model=UploadOut, tags=["uploads"])
def get_upload(upload_id: uuid.UUID, request: Request, response: Response, coach: CoachDep) -> Any:
    """How far a resumable upload has come: its ``offset`` (also the ``Upload-Offset``
    header) is where the next piece starts."""
    state = request.app.state
    upload = uploads.get_upload(state.storage, state.settings, coach, upload_id)
    return upload_out(request, upload, response)


@router.head(
    "/uploads/{upload_id}", status_code=200, tags=["uploads"], response_class=Response,
    responses={200: {"description": "No body: the offset is in the headers.", "content": None}},
)  # fmt: skip
def head_upload(
    upload_id: uuid.UUID, request: Request, response: Response, coach: CoachDep
) -> Response:
    """The offset of a resumable upload alone, in ``Upload-Offset`` (and ``Upload-Length``),
    as a tus client asks for it."""
    state = request.app.state
    upload = uploads.get_upload(state.storage, state.settings, coach, upload_id)
    upload_out(request, upload, response)
    return Response(status_code=200, headers=dict(response.headers))


@router.patch(
    "/uploads/{upload_id}", response_model=UploadOut, tags=["uploads"],
    openapi_extra={"requestBody": {"required": True, "content": {
        "application/offset+octet-stream": {"schema": {"type": "string", "format": "binary"}}
    }}},
)  # fmt: skip
async def append_upload(
    upload_id: uuid.UUID, request: Request, response: Response, coach: CoachDep,
    upload_offset: Annotated[int, Header(alias="Upload-Offset", ge=0, description=(
        "Where this piece starts: the offset the upload holds (409 otherwise)."))],
) -> Any:  # fmt: skip
    """Append a piece of a resumable upload: the body's bytes (``Content-Type:
    application/offset+octet-stream``) at ``Upload-Offset``. Answers with the new offset; a
    piece that would pass the declared length is refused whole (422)."""
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind != "application/offset+octet-stream":
        raise UnsupportedMedia(
            f"a piece has content type {kind or 'none'!r}; send it as "
            "application/offset+octet-stream",
            field="content-type",
        )
    state = request.app.state
    stream = request.stream().__aiter__()

    async def following() -> bytes | None:
        try:
            return await stream.__anext__()
        except StopAsyncIteration:
            return None

    def pieces() -> Iterator[bytes]:
        # The body as it arrives, read from the worker thread that writes it.
        while (piece := anyio.from_thread.run(following)) is not None:
            yield piece

    upload = await run_in_threadpool(
        uploads.append, state.storage, state.settings, coach, upload_id, upload_offset, pieces()
    )
    return upload_out(request, upload, response)


@router.delete("/uploads/{upload_id}", status_code=204, tags=["uploads"])
def delete_upload(upload_id: uuid.UUID, request: Request, coach: CoachDep) -> Response:
    """Abandon a resumable upload: its bytes are removed."""
    state = request.app.state
    uploads.delete_upload(state.storage, state.settings, coach, upload_id)
    return Response(status_code=204)


@router.post("/trials", status_code=202, response_model=TrialAccepted, tags=["trials"])
def create_trial(
    request: Request, response: Response, session: SessionDep, coach: CoachDep,
    athlete_id: Annotated[uuid.UUID, Form()],
    reference_id: Annotated[uuid.UUID, Form()],
    session_id: Annotated[uuid.UUID | None, Form()] = None,
    video: Annotated[UploadFile | None, File(description=VIDEO_FILE.format("trial"))] = None,
    upload_id: Annotated[uuid.UUID | None, Form(description=UPLOAD_ID)] = None,
    idempotency_key: Annotated[str | None, Header(max_length=200, description=(
        "Send the same key again (after a lost response) to get the first trial and job back, "
        "with the header Idempotent-Replayed: true; a key reused for another upload is a 422."
    ))] = None,
) -> Any:  # fmt: skip
    """Upload a trial of one athlete against a ready reference (optionally in a practice
    session). 202 with the job that analyses it; ``GET /v1/trials/{id}`` has the results."""
    state = request.app.state
    chunks, video_type = _video_source(request, coach, video, upload_id)
    trial, job, created = services.create_trial(
        session, state.storage, state.settings, coach, athlete_id=athlete_id,
        reference_id=reference_id, session_id=session_id, video=chunks,
        video_type=video_type, idempotency_key=(idempotency_key or "").strip() or None,
    )  # fmt: skip
    if created:
        _commit_and_enqueue(request, session, job)
    else:  # a replay: the first response again, marked as such
        response.headers["Idempotent-Replayed"] = "true"
    _used_up(request, coach, upload_id)
    return {"trial": trial, "job": job_out(request, job)}


@router.get("/trials", response_model=list[TrialSummaryOut], tags=["trials"])
def list_trials(
    request: Request, response: Response, session: SessionDep, coach: CoachDep, page: PageDep,
    athlete_id: uuid.UUID | None = None, session_id: uuid.UUID | None = None,
    reference_id: uuid.UUID | None = None,
    status: TrialStatus | None = None,
    since: datetime | None = None, until: datetime | None = None,
) -> Any:  # fmt: skip
    """The coach's trials, oldest first, without their results (``GET /v1/trials/{id}`` has
    them); filtered by athlete, session, reference, status and creation time ``[since,
    until)``."""
    rows, total = repo.list_owned(
        session, Trial, coach.id, limit=page.limit, offset=page.offset, athlete_id=athlete_id,
        session_id=session_id, reference_id=reference_id, status=status, since=since,
        until=until,
    )  # fmt: skip
    return page.answer(request, response, rows, total)


@router.get("/trials/{trial_id}", response_model=TrialOut, tags=["trials"], name="get_trial")
def get_trial(trial_id: uuid.UUID, session: SessionDep, coach: CoachDep) -> Any:
    """One trial with its results: tracking, events, tempo, metrics, pace, similarity,
    warnings, and the plots and videos written."""
    return services.get_owned(session, Trial, coach, trial_id, "trial")


@router.delete("/trials/{trial_id}", status_code=204, tags=["trials"])
def delete_trial(
    trial_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Response:
    """Remove a trial with its video, joints, plots and drawn videos."""
    return _erase(request, session, services.delete_trial(session, coach, trial_id))


@router.get("/trials/{trial_id}/joints", tags=["trials"], response_class=FileResponse)
def trial_joints(
    trial_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """The tracked joints: per frame the 15 joints [x, y], confidence, undecidable flags, the
    matched key frame and its distance."""
    trial = services.get_owned(session, Trial, coach, trial_id, "trial")
    if not trial.joints_key:
        raise NotFound(f"trial {trial_id} has no joints yet", field="trial_id")
    path = request.app.state.storage.path(trial.joints_key)
    return FileResponse(path, media_type="application/json")


@router.get("/trials/{trial_id}/videos/{name}.mp4", tags=["trials"], response_class=FileResponse)
def trial_video(
    trial_id: uuid.UUID, name: str, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """``overlay`` (joints drawn on the trial) or ``side_by_side`` (trial and reference, the
    reference played at the trial's pace through the temporal alignment)."""
    return _trial_file(request, session, coach, trial_id, "video", name, "mp4", "video/mp4")


@router.get("/trials/{trial_id}/plots/{name}.png", tags=["trials"], response_class=FileResponse)
def trial_plot(
    trial_id: uuid.UUID, name: str, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """A plot of the trial: ``hand_height`` or ``pace``."""
    return _trial_file(request, session, coach, trial_id, "plot", name, "png", "image/png")


def _trial_file(
    request: Request, session: Session, coach: Coach, trial_id: uuid.UUID, kind: str,
    name: str, suffix: str, media_type: str,
) -> FileResponse:  # fmt: skip
    """A file the analysis wrote beside the trial's video, if its results list it."""
    trial = services.get_owned(session, Trial, coach, trial_id, "trial")
    if name not in ((trial.results or {}).get(f"{kind}s") or []):
        raise NotFound(f"trial {trial_id} has no {kind} {name!r}", field="name")
    folder = trial.video_key.rsplit("/", 1)[0]
    path = request.app.state.storage.path(f"{folder}/{name}.{suffix}")
    return FileResponse(path, media_type=media_type)


@router.post(
    "/trials/{trial_id}/reanalyse", status_code=202, response_model=TrialAccepted, tags=["trials"]
)
def reanalyse_trial(
    trial_id: uuid.UUID, body: ReanalyseIn, request: Request, session: SessionDep,
    coach: CoachDep,
) -> Any:  # fmt: skip
    """Analyse a trial again against another ready reference."""
    job = services.reanalyse(session, coach, trial_id, body.reference_id)
    _commit_and_enqueue(request, session, job)
    trial = services.get_owned(session, Trial, coach, trial_id, "trial")
    return {"trial": trial, "job": job_out(request, job)}


@router.get("/trials/{trial_id}/similar", tags=["trials"], response_model=SimilarReferencesOut)
def similar_to_trial(
    trial_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep,
    pose: Literal["top", "motion"] = "top", limit: Annotated[int, Query(ge=1, le=100)] = 10,
) -> Any:  # fmt: skip
    """The coach's stored references nearest to a trial: its backswing top or whole motion."""
    state = request.app.state
    return services.similar_references(
        session, state.storage, state.features, coach, trial_id, pose, limit
    )


@router.get("/jobs", response_model=list[JobOut], tags=["jobs"])
def list_jobs(
    request: Request, response: Response, session: SessionDep, coach: CoachDep, page: PageDep,
    state: JobState | None = None,
    kind: JobKind | None = None,
    target_id: uuid.UUID | None = None,
) -> Any:  # fmt: skip
    """The coach's jobs, oldest first; filtered by state, kind and the trial or reference
    they work on."""
    rows, total = repo.list_owned(
        session, Job, coach.id, limit=page.limit, offset=page.offset, state=state, kind=kind,
        target_id=target_id,
    )  # fmt: skip
    return page.answer(request, response, [job_out(request, j) for j in rows], total)


@router.get("/jobs/{job_id}", response_model=JobOut, tags=["jobs"], name="get_job")
def get_job(job_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep) -> Any:
    """A job's state, attempts, progress (frames done of total) and error."""
    return job_out(request, services.get_owned(session, Job, coach, job_id, "job"))


@router.post("/jobs/{job_id}/retry", status_code=202, response_model=JobOut, tags=["jobs"])
def retry_job(job_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep) -> Any:
    """Run a failed job again (a new job; the failed one stays for the record). Its trial or
    reference goes back to the state before the job."""
    job = services.retry_job(session, coach, job_id)
    _commit_and_enqueue(request, session, job)
    return job_out(request, job)


@router.post("/comparisons", tags=["comparisons"], response_model=ComparisonOut)
def create_comparison(
    body: ComparisonIn, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """Dissimilarity matrices (eq. 6.1 and the order-type distance), MDS coordinates and the
    rank inconsistency between the two measures, over trials and references (up to 50 each,
    no repeats), by the backswing top (``pose: "top"``) or the whole motion."""
    return services.compare(
        session, request.app.state.storage, coach, body.trial_ids, body.reference_ids, body.pose
    )


PAGES = Path(__file__).resolve().parent / "pages"
pages = APIRouter(prefix="/pages", tags=["pages"])


@pages.get("/references/{reference_id}/label", response_class=HTMLResponse)
def labelling_page(reference_id: uuid.UUID) -> Any:  # noqa: ARG001 (validates the path)
    """The key-frame labelling page (asks for the coach's API key, then uses the API)."""
    return HTMLResponse((PAGES / "label.html").read_text())


@pages.get("/trials/{trial_id}", response_class=HTMLResponse)
def trial_page(trial_id: uuid.UUID) -> Any:  # noqa: ARG001 (validates the path)
    """A trial's page: events, tempo, metrics, the overlay and side-by-side videos, plots."""
    return HTMLResponse((PAGES / "view.html").read_text())


@pages.get("/sessions/{session_id}/report", response_class=HTMLResponse)
def report_page(session_id: uuid.UUID) -> Any:  # noqa: ARG001 (validates the path)
    """A session's report in the browser (the page fetches report.html with the coach's key)."""
    return HTMLResponse((PAGES / "view.html").read_text())
