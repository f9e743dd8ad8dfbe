"""Service fixtures: the real databases this machine runs (SQLite file, PostgreSQL), schemas
built by the Alembic migrations, local storage in a temporary folder."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa
from alembic import command
from alembic.config import Config
from fastapi.testclient import TestClient

from coach_core.synthetic import write_clip
from service.app import create_app
from service.jobs import Dispatcher, run_job
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
POSTGRES_ADMIN = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


def alembic_config(url: str) -> Config:
    config = Config(str(ROOT / "alembic.ini"))
    config.set_main_option("script_location", str(ROOT / "migrations"))
    config.set_main_option("sqlalchemy.url", url)
    return config


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'coach.db'}"
        return
    name = f"coach_test_{uuid.uuid4().hex[:12]}"
    admin = sa.create_engine(POSTGRES_ADMIN, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(sa.text(f'CREATE DATABASE "{name}"'))
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    finally:
        with admin.connect() as connection:
            connection.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture
def settings(database_url: str, tmp_path: Path) -> Settings:
    command.upgrade(alembic_config(database_url), "head")
    # No sweep thread: tests hand jobs over again by calling ``sweep`` themselves.
    return Settings(
        database_url=database_url, storage_dir=tmp_path / "storage", working_max_side=320,
        dispatch_interval_s=0,
    )  # fmt: skip


class InlineDispatcher(Dispatcher):
    """Runs each job to completion at enqueue time, in this process: the real job code."""

    def __init__(self, settings: Settings) -> None:
        self.values = settings.values()
        self.states: list[str] = []

    def enqueue(self, job_id: uuid.UUID) -> None:
        self.states.append(run_job(str(job_id), self.values))


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    app = create_app(settings, dispatcher=InlineDispatcher(settings))
    with TestClient(app) as test_client:
        yield test_client


@pytest.fixture
def coach_headers(client: TestClient) -> dict[str, str]:
    response = client.post("/v1/coaches", json={"name": "Ann"})
    assert response.status_code == 201, response.text
    return {"Authorization": f"Bearer {response.json()['api_key']}"}


@pytest.fixture(scope="session")
def clips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    folder = tmp_path_factory.mktemp("service_clips")
    reference = write_clip(
        folder / "reference.mp4", motion="golf", width=240, height=320, noise=2.0, seed=1
    )
    trial = write_clip(
        folder / "trial.mp4", motion="golf", width=240, height=320, noise=2.0, seed=2
    )
    return {"folder": folder, "reference": reference, "trial": trial}


@pytest.fixture(scope="session")
def swing_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("process_clips")
    reference = write_clip(folder / "reference.mp4", motion="golf", width=240, height=320, seed=1)
    trial = write_clip(folder / "trial.mp4", motion="golf", width=240, height=320, seed=2)
    long = write_clip(folder / "long.mp4", motion="golf", width=240, height=320, seed=3,
                      duration_s=12.0, loop=True)  # fmt: skip
    return {"folder": folder, "reference": reference, "trial": trial, "long": long}
