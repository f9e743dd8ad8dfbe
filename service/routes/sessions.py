"""Practice sessions and their reports (JSON, HTML, PDF)."""

from __future__ import annotations

import uuid
from datetime import datetime
from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import FileResponse, HTMLResponse

from .. import reports, services
from .. import repository as repo
from ..models import PracticeSession
from ..schemas import SessionIn, SessionOut, SessionReportOut
from .deps import CoachDep, PageDep, SessionDep, erase

router = APIRouter()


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
    return erase(request, session, services.delete_session(session, coach, session_id))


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
