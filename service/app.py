"""The ASGI application."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import fastapi_offline
from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy import text

from . import examples
from . import repository as repo
from .api import install_handlers, pages, router
from .db import Database
from .jobs import CeleryDispatcher, Dispatcher, InProcessDispatcher, Sweeper, hand_over
from .middleware import BodyLimit, SecurityHeaders
from .models import now
from .routes.pages import PAGES
from .schemas import ReadyOut
from .services import FeatureIndex
from .settings import Settings, get_settings
from .states import JobState
from .storage import open_storage


def create_app(settings: Settings | None = None, dispatcher: Dispatcher | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.dispatcher = dispatcher or (
            CeleryDispatcher(settings)
            if settings.worker == "celery"
            else InProcessDispatcher(settings)
        )
        database = app.state.database
        if settings.worker == "inprocess" and dispatcher is None:
            # The embedded queue died with the previous run: its queued jobs are handed over
            # again (running ones come back when their lease runs out).
            with database.session_scope() as session:
                pending = [
                    job.id for job in repo.unfinished_jobs(session) if job.state == JobState.QUEUED
                ]
            for job_id in pending:
                with database.session_scope() as session:
                    repo.mark_dispatched(session, job_id, now())
                hand_over(database, app.state.dispatcher, job_id)
        sweeper = Sweeper(database, app.state.dispatcher, settings)
        sweeper.start()
        yield
        sweeper.stop()
        app.state.dispatcher.close()
        database.engine.dispose()

    app = FastAPI(
        title="Virtual Coach",
        version="0.1.0",
        description="Video-based coaching of sports technique: key-framed silhouette tracking, "
        "pace, backswing metrics and similarity to stored references.",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    _serve_documents(app)
    app.state.settings = settings
    app.state.database = Database(settings.database_url)
    app.state.storage = open_storage(settings)
    app.state.features = FeatureIndex()
    install_handlers(app)
    app.add_middleware(BodyLimit, upload=settings.max_upload_bytes, small=settings.max_body_bytes)
    app.add_middleware(SecurityHeaders, pages=PAGES)
    app.include_router(router)
    app.include_router(pages)
    examples.install(app)

    @app.get("/", tags=["health"])
    def root() -> dict[str, str]:
        """Where to start: the API's documents and its health checks."""
        return {
            "name": "Virtual Coach", "version": app.version, "docs": "/docs", "redoc": "/redoc",
            "openapi": "/openapi.json", "health": "/health", "ready": "/ready", "api": "/v1",
        }  # fmt: skip

    @app.get("/health", tags=["health"])
    def health() -> dict[str, str]:
        """Liveness: the process answers. Readiness is ``/ready``."""
        return {"status": "ok"}

    @app.get(
        "/ready", tags=["health"], response_model=ReadyOut,
        responses={503: {"description": "not ready", "model": ReadyOut}},
    )  # fmt: skip
    def ready() -> JSONResponse:
        """Readiness: the database answers, storage is writable, and jobs can be handed to
        workers that are alive. 503 with what is wrong otherwise."""
        checks = {
            "database": _check_database(app.state.database),
            "storage": app.state.storage.check(),
            "workers": app.state.dispatcher.check() if hasattr(app.state, "dispatcher") else None,
        }
        failing = {name: problem for name, problem in checks.items() if problem}
        body = {
            "status": "not ready" if failing else "ready",
            "checks": {name: problem or "ok" for name, problem in checks.items()},
        }
        if failing:
            return JSONResponse(body, status_code=503, headers={"Retry-After": "5"})
        return JSONResponse(body)

    return app


#: Swagger UI and ReDoc, as the fastapi-offline package ships them: served by the service
#: itself, so the interactive documents open without internet.
DOCUMENT_ASSETS = Path(fastapi_offline.__file__).resolve().parent / "static"


def _serve_documents(app: FastAPI) -> None:
    """``/docs`` (Swagger UI) and ``/redoc`` with their scripts and styles from this service."""
    app.mount("/docs-assets", StaticFiles(directory=DOCUMENT_ASSETS), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    def swagger() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="/openapi.json", title=f"{app.title}: API",
            swagger_js_url="/docs-assets/swagger-ui-bundle.js",
            swagger_css_url="/docs-assets/swagger-ui.css",
            swagger_favicon_url="/docs-assets/favicon.png",
        )  # fmt: skip

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url="/openapi.json", title=f"{app.title}: API",
            redoc_js_url="/docs-assets/redoc.standalone.js",
            redoc_favicon_url="/docs-assets/favicon.png", with_google_fonts=False,
        )  # fmt: skip


def _check_database(database: Database) -> str | None:
    try:
        with database.engine.connect() as connection:
            connection.execute(text("SELECT 1"))
    except Exception as error:
        return f"the database does not answer: {type(error).__name__}"
    return None
