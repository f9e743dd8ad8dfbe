"""Comparisons of trials and references (dissimilarity matrices, rank inconsistency, MDS)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from .. import services
from ..schemas import ComparisonIn, ComparisonOut
from .deps import CoachDep, SessionDep

router = APIRouter()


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
