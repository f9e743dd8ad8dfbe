"""Trials: uploaded, listed, read with their results and files, reanalysed, compared with
stored references, erased."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, Header, Query, Request, Response, UploadFile
from fastapi.responses import FileResponse
from sqlalchemy.orm import Session

from .. import repository as repo
from .. import services
from ..errors import NotFound
from ..models import Coach, Trial
from ..schemas import (
    JointsOut,
    ReanalyseIn,
    SimilarReferencesOut,
    TrialAccepted,
    TrialOut,
    TrialSummaryOut,
)
from ..states import PENDING, TrialStatus
from .deps import (
    UPLOAD_ID,
    VIDEO_FILE,
    CoachDep,
    PageDep,
    SessionDep,
    WaitDep,
    commit_and_enqueue,
    erase,
    job_out,
    stored_file,
    used_up,
    video_source,
    wait_for,
)

router = APIRouter()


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
    key = (idempotency_key or "").strip() or None
    chunks: Iterator[bytes] | None
    try:
        chunks, video_type = video_source(request, coach, video, upload_id)
    except NotFound:
        if key is None or upload_id is None:
            raise
        # Perhaps used up by a first request with this key, whose answer was lost: its replay.
        chunks, video_type = None, None
    trial, job, created = services.create_trial(
        session, state.storage, state.settings, coach, athlete_id=athlete_id,
        reference_id=reference_id, session_id=session_id, video=chunks,
        video_type=video_type, idempotency_key=key, upload_id=upload_id,
    )  # fmt: skip
    if created:
        commit_and_enqueue(request, session, job)
    else:  # a replay: the first response again, marked as such
        response.headers["Idempotent-Replayed"] = "true"
    used_up(request, coach, upload_id)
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
def get_trial(
    trial_id: uuid.UUID, session: SessionDep, coach: CoachDep, wait: WaitDep = 0.0
) -> Any:
    """One trial with its results: tracking, events, tempo, metrics, pace, similarity,
    warnings, and the plots and videos written. With ``wait``, answered once its results are
    stored (``done``; the plots and videos follow, listed as they are written) or it has
    ``failed``, or at the end of the wait."""
    return wait_for(
        session, lambda: services.get_owned(session, Trial, coach, trial_id, "trial"),
        lambda trial: trial.status not in PENDING, wait,
    )  # fmt: skip


@router.delete("/trials/{trial_id}", status_code=204, tags=["trials"])
def delete_trial(
    trial_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Response:
    """Remove a trial with its video, joints, plots and drawn videos."""
    return erase(request, session, services.delete_trial(session, coach, trial_id))


@router.get(
    "/trials/{trial_id}/joints", tags=["trials"], response_class=FileResponse,
    responses={200: {"model": JointsOut, "content": {"application/json": {}}}},
)  # fmt: skip
def trial_joints(
    trial_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep
) -> Any:
    """The tracked joints: per frame the 15 joints [x, y], confidence, undecidable flags, the
    matched key frame and its distance."""
    trial = services.get_owned(session, Trial, coach, trial_id, "trial")
    if not trial.joints_key:
        raise NotFound(f"trial {trial_id} has no joints yet", field="trial_id")
    return stored_file(
        request, trial.joints_key, "application/json", f"the joints of trial {trial_id}"
    )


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
    return stored_file(
        request, f"{folder}/{name}.{suffix}", media_type, f"the {kind} {name!r} of trial {trial_id}"
    )


@router.post(
    "/trials/{trial_id}/reanalyse", status_code=202, response_model=TrialAccepted, tags=["trials"]
)
def reanalyse_trial(
    trial_id: uuid.UUID, body: ReanalyseIn, request: Request, session: SessionDep,
    coach: CoachDep,
) -> Any:  # fmt: skip
    """Analyse a trial again against another ready reference."""
    job = services.reanalyse(session, coach, trial_id, body.reference_id)
    commit_and_enqueue(request, session, job)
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
