"""Coaches and their API keys."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header, Request

from .. import services
from ..schemas import ApiKeyOut, CoachIn, NewApiKeyOut, NewCoachOut
from .deps import CoachDep, SessionDep

router = APIRouter()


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
