"""Service settings, read from the environment (prefix ``COACH_``).

The defaults are the embedded mode: a SQLite file and a storage folder under ``./coach-data``,
and an in-process worker pool. Production sets ``COACH_DATABASE_URL`` (PostgreSQL),
``COACH_WORKER=celery`` and ``COACH_BROKER_URL`` (Redis); on several machines,
``COACH_STORAGE_BACKEND=s3`` with ``COACH_S3_ENDPOINT_URL``, ``COACH_S3_BUCKET`` and the
``COACH_S3_ACCESS_KEY_ID``/``COACH_S3_SECRET_ACCESS_KEY`` credentials (an S3-compatible object
store).
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, SecretStr, ValidationError
from pydantic_settings import BaseSettings, SettingsConfigDict

from coach_core.video import WORKING_SIZE


def default_worker_processes() -> int:
    """The embedded pool's processes: one a core, but one core left to the API, at most 4 (a
    trial's own decoding and silhouettes take a second thread)."""
    return max(1, min(4, (os.cpu_count() or 1) - 1))


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="COACH_", extra="ignore")

    database_url: str = "sqlite:///./coach-data/coach.db"
    #: The storage folder; with an object store, each machine's working copy of it.
    storage_dir: Path = Path("./coach-data/storage")
    #: ``s3``: uploads, results and videos are kept in an S3-compatible object store (shared by
    #: API processes and workers on several machines), ``storage_dir`` being a working copy.
    storage_backend: Literal["local", "s3"] = "local"
    s3_endpoint_url: str | None = None
    s3_bucket: str = Field("virtual-coach", min_length=3, max_length=63)
    s3_access_key_id: str | None = None
    s3_secret_access_key: SecretStr | None = None
    s3_region: str = "us-east-1"
    worker: Literal["inprocess", "celery"] = "inprocess"
    #: Processes serving the API (``python -m service``). With Celery the jobs run elsewhere
    #: and the API processes share nothing but the database, so by default there is one a
    #: core (a process answers one request at a time in Python, whatever its threads); the
    #: embedded worker lives inside the one API process, so there it can only be 1.
    api_processes: int | None = Field(None, ge=1, le=64)
    worker_processes: int = Field(default_factory=default_worker_processes, ge=1, le=64)
    #: Niceness added to the processes that run jobs (the embedded pool, Celery workers): an
    #: analysis takes a core for seconds, a request a few milliseconds, so the API's requests go
    #: first where they share cores. 0 runs jobs at the API's own priority.
    worker_nice: int = Field(10, ge=0, le=19)
    broker_url: str = "redis://127.0.0.1:6379/0"
    queue: str = "virtual-coach"
    #: Seconds before the broker hands an unacknowledged job (its worker died) to another.
    visibility_timeout_s: int = Field(3600, ge=1)
    #: A running job's worker writes a heartbeat every third of this; a job whose heartbeat is
    #: this old is taken to have lost its worker and is handed over again.
    job_lease_s: float = Field(60.0, gt=0)
    #: Deliveries of one job before it fails for good (a job that kills its worker each time).
    job_max_attempts: int = Field(3, ge=1, le=100)
    #: A job that finds the object store down waits this long before its next attempt, twice
    #: as long before the one after, and so on.
    job_retry_backoff_s: float = Field(30.0, ge=0)
    #: A queued job handed over this long ago and never claimed is handed over again (a broker
    #: that lost it, a pool that died with it).
    job_redeliver_after_s: float = Field(600.0, gt=0)
    #: How often the API process looks for jobs to hand over again; 0 turns the sweep off.
    dispatch_interval_s: float = Field(5.0, ge=0)
    #: Files no row refers to (an upload cut off between its file and its row) are removed
    #: once this old, checked as often.
    orphan_sweep_s: float = Field(3600.0, gt=0)
    #: Required (as X-Admin-Token) to register coaches when set; unset, anyone who reaches the
    #: service can register, which suits the embedded default on one machine only. Set but too
    #: short (an empty variable) is a configuration error, not an open door.
    admin_token: str | None = Field(None, min_length=12)
    #: Without an admin token, ``python -m service`` serves only on a loopback address, unless
    #: this says that anyone who reaches the service may register (a closed network).
    open_registration: bool = False
    max_upload_bytes: int = Field(200 * 1024 * 1024, ge=1)
    #: A resumable upload (``/v1/uploads``) not used by a trial or reference within this long is
    #: removed (by the orphan sweep) and answers 404.
    upload_expiry_s: float = Field(24 * 3600.0, gt=0)
    #: Resumable uploads a coach may hold open at once (neither used nor expired): each holds
    #: files until it is used, deleted or swept.
    max_open_uploads: int = Field(20, ge=1)
    #: Largest JSON body (labels, comparisons): a reference's labels take a few tens of KB.
    max_body_bytes: int = Field(1024 * 1024, ge=1024)
    max_video_seconds: float = Field(120.0, gt=0)
    #: Largest frame accepted (8K). Frames are scaled to the working size as they are decoded,
    #: so this guards only the decoding work: a phone's 4K default is well within it.
    max_video_pixels: int = Field(7680 * 4320, ge=1)
    #: Most frames a clip may hold (60 s at 120 fps): the work grows with them, whatever the
    #: duration says (a 100 s clip at 1000 fps would hold 100,000).
    max_video_frames: int = Field(7200, ge=1)
    working_max_side: int = Field(WORKING_SIZE, ge=64)
    #: References a trial is compared with in full (aligned, explained): the trial's reference and
    #: the nearest others by their stored features.
    compare_limit: int = Field(20, ge=1, le=1000)
    public_url: str = "http://127.0.0.1:8000"

    def serving_processes(self) -> int:
        """The API processes to start: ``api_processes``, or its default for the worker."""
        if self.api_processes is not None:
            return self.api_processes
        return max(1, os.cpu_count() or 1) if self.worker == "celery" else 1

    def values(self) -> dict[str, Any]:
        """The settings as plain JSON values, secrets included: what a worker process is
        started with (``model_dump`` writes secrets as stars)."""
        values = self.model_dump(mode="json")
        for name, value in self:
            if isinstance(value, SecretStr):
                values[name] = value.get_secret_value()
        return values


class SettingsError(ValueError):
    """A setting from the environment that cannot be used; the message names each one by its
    variable, and says why."""


@lru_cache
def get_settings() -> Settings:
    """The settings from the environment (``COACH_*`` variables).

    Raises
    ------
    SettingsError
        When a variable's value is not allowed: one line for each, naming the variable and the
        rule (the value itself is not repeated, being possibly a secret).
    """
    try:
        return Settings()
    except ValidationError as error:
        wrong = [
            f"COACH_{'_'.join(str(p) for p in problem['loc']).upper()}: {problem['msg']}"
            for problem in error.errors()
        ]
        raise SettingsError("; ".join(wrong)) from None
