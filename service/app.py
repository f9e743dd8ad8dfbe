"""The ASGI application."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from . import repository as repo
from .api import install_handlers, pages, router
from .db import Database
from .jobs import CeleryDispatcher, Dispatcher, InProcessDispatcher
from .services import FeatureIndex
from .settings import Settings, get_settings
from .storage import LocalStorage


def create_app(settings: Settings | None = None, dispatcher: Dispatcher | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.dispatcher = dispatcher or (
            CeleryDispatcher(settings)
            if settings.worker == "celery"
            else InProcessDispatcher(settings)
        )
        if settings.worker == "inprocess" and dispatcher is None:
            # Jobs a previous run left queued or running are picked up again.
            with app.state.database.session_scope() as session:
                pending = [job.id for job in repo.unfinished_jobs(session)]
            for job_id in pending:
                app.state.dispatcher.enqueue(job_id)
        yield
        app.state.dispatcher.close()
        app.state.database.engine.dispose()

    app = FastAPI(
        title="Virtual Coach",
        version="0.1.0",
        description="Video-based coaching of sports technique: key-framed silhouette tracking, "
        "pace, backswing metrics and similarity to stored references.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.database = Database(settings.database_url)
    app.state.storage = LocalStorage(settings.storage_dir)
    app.state.features = FeatureIndex()
    install_handlers(app)
    app.include_router(router)
    app.include_router(pages)

    @app.get("/health", tags=["health"])
    def health() -> dict[str, str]:
        return {"status": "ok"}

    return app
