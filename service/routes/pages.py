"""The pages a coach opens in a browser (they ask for the API key, then use the API)."""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

PAGES = Path(__file__).resolve().parent.parent / "pages"
router = APIRouter(prefix="/pages", tags=["pages"])


@router.get("/references/{reference_id}/label", response_class=HTMLResponse)
def labelling_page(reference_id: uuid.UUID) -> Any:  # noqa: ARG001 (validates the path)
    """The key-frame labelling page (asks for the coach's API key, then uses the API)."""
    return HTMLResponse((PAGES / "label.html").read_text())


@router.get("/trials/{trial_id}", response_class=HTMLResponse)
def trial_page(trial_id: uuid.UUID) -> Any:  # noqa: ARG001 (validates the path)
    """A trial's page: events, tempo, metrics, the overlay and side-by-side videos, plots."""
    return HTMLResponse((PAGES / "view.html").read_text())


@router.get("/sessions/{session_id}/report", response_class=HTMLResponse)
def report_page(session_id: uuid.UUID) -> Any:  # noqa: ARG001 (validates the path)
    """A session's report in the browser (the page fetches report.html with the coach's key)."""
    return HTMLResponse((PAGES / "view.html").read_text())
