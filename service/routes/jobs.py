"""Jobs: listed, read, retried."""

from __future__ import annotations

import uuid
from typing import Any

from fastapi import APIRouter, Request, Response

from .. import repository as repo
from .. import services
from ..models import Job
from ..schemas import JobOut
from ..states import UNFINISHED, JobKind, JobState
from .deps import (
    CoachDep,
    PageDep,
    SessionDep,
    WaitDep,
    commit_and_enqueue,
    job_out,
    wait_for,
)

router = APIRouter()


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
def get_job(
    job_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep, wait: WaitDep = 0.0
) -> Any:
    """A job's state, attempts, progress (frames done of total) and error. With ``wait``,
    answered once it is ``done`` or ``failed``, or at the end of the wait."""
    job = wait_for(
        session, lambda: services.get_owned(session, Job, coach, job_id, "job"),
        lambda job: job.state not in UNFINISHED, wait,
    )  # fmt: skip
    return job_out(request, job)


@router.post("/jobs/{job_id}/retry", status_code=202, response_model=JobOut, tags=["jobs"])
def retry_job(job_id: uuid.UUID, request: Request, session: SessionDep, coach: CoachDep) -> Any:
    """Run a failed job again (a new job; the failed one stays for the record). Its trial or
    reference goes back to the state before the job."""
    job = services.retry_job(session, coach, job_id)
    commit_and_enqueue(request, session, job)
    return job_out(request, job)
