"""Athletes: created, listed, read, their measures' range, erased."""

from __future__ import annotations

import uuid
from typing import Any

from fastapi import APIRouter, Request, Response

from .. import repository as repo
from .. import services
from ..models import Athlete
from ..schemas import AthleteIn, AthleteMetricsOut, AthleteOut
from .deps import CoachDep, PageDep, SessionDep, erase

router = APIRouter()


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
    return erase(request, session, services.delete_athlete(session, coach, athlete_id))
