"""Celery workers for production: ``celery -A service.worker worker``.

Jobs are acknowledged late (after they finish) and requeued if the worker dies, so a killed
worker's job is delivered again and claimed again (see :mod:`service.jobs`); the job body is
idempotent, so the trial is analysed once. One task at a time per worker process: the jobs are
CPU-bound.
"""

from __future__ import annotations

from typing import Any

from celery import Celery, signals

from coach_core.producer import warm_up

from .jobs import lower_priority, run_job
from .settings import get_settings

settings = get_settings()
app = Celery("virtual_coach", broker=settings.broker_url)
app.conf.update(
    task_acks_late=True,
    task_reject_on_worker_lost=True,
    worker_prefetch_multiplier=1,
    broker_transport_options={"visibility_timeout": settings.visibility_timeout_s},
    broker_connection_retry_on_startup=True,
    task_default_queue=settings.queue,
)


@signals.worker_init.connect
def _lower_priority(**_: Any) -> None:
    """Jobs run below the API's priority where they share cores; the pool's processes inherit
    it from the worker."""
    lower_priority(settings.worker_nice)


@signals.worker_process_init.connect
def _prepare_pool_process(**_: Any) -> None:
    """Each pool process has its silhouettes' server ready before its first trial."""
    warm_up()


@app.task(name="virtual_coach.run_job")
def analyse(job_id: str) -> str:
    """Run one job (any kind) to its end."""
    return run_job(job_id, settings.values())
