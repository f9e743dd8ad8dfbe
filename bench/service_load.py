"""Concurrent trial uploads against a local server on loopback.

    .venv/bin/python bench/service_load.py [--mode embedded|celery] [--uploads 20] [--workers N]

Starts the service with ``--workers`` worker processes (one per core by default: the embedded
pool's, or in celery mode as many Celery workers on the machine's Redis and PostgreSQL), makes
a labelled synthetic reference, then uploads ``--uploads`` copies of a 10 s synthetic trial at
once, each with its own Idempotency-Key, and waits for every result. Prints
upload latency p50/p95, time to result, trials per minute per worker process, and the count of
trials lost or duplicated (target 0 and 0).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import sqlalchemy as sa

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from coach_core.synthetic import write_clip  # noqa: E402
from tests.service.test_processes import (  # noqa: E402
    make_reference,
    serve,
    start_worker,
    stop,
    wait_for,
)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--mode", choices=["embedded", "celery"], default="embedded")
    parser.add_argument("--uploads", type=int, default=20)
    parser.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: one per core)"
    )
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="coach-load-"))
    processes = args.workers or os.cpu_count() or 1
    reference = write_clip(work / "reference.mp4", motion="golf", width=240, height=320, seed=1)
    write_clip(
        work / "trial.mp4", motion="golf", width=240, height=320, seed=2, duration_s=10.0, loop=True
    )
    env = {
        **os.environ,
        "COACH_STORAGE_DIR": str(work / "storage"),
        "COACH_WORKING_MAX_SIDE": "320",
        "COACH_WORKER_PROCESSES": str(processes),
    }
    database = None
    workers = []
    admin = None
    if args.mode == "embedded":
        env["COACH_DATABASE_URL"] = f"sqlite:///{work / 'coach.db'}"
    else:
        database = f"coach_load_{uuid.uuid4().hex[:8]}"
        admin = sa.create_engine(
            "postgresql+psycopg://postgres@127.0.0.1:5432/test", isolation_level="AUTOCOMMIT"
        )
        with admin.connect() as connection:
            connection.execute(sa.text(f'CREATE DATABASE "{database}"'))
        env.update(COACH_DATABASE_URL=f"postgresql+psycopg://postgres@127.0.0.1:5432/{database}",
                   COACH_WORKER="celery", COACH_BROKER_URL="redis://127.0.0.1:6379/0",
                   COACH_QUEUE=f"load-{uuid.uuid4().hex[:8]}")  # fmt: skip
    process, base = serve(env, work)
    try:
        if args.mode == "celery":
            workers = [start_worker(env, work / f"worker{i}.log") for i in range(processes)]
        key = httpx.post(f"{base}/v1/coaches", json={"name": "load"}).json()["api_key"]
        headers = {"Authorization": f"Bearer {key}"}
        reference_id = make_reference(base, headers, work / "reference.mp4", reference.joints)
        athlete = httpx.post(f"{base}/v1/athletes", headers=headers, json={"name": "Sam"}).json()[
            "id"
        ]
        payload = (work / "trial.mp4").read_bytes()
        # One client, its connections kept alive, for the uploads and the polling: a new client
        # per request costs this process tens of milliseconds of CPU (its TLS context), taken
        # from the workers' processes while they analyse.
        client = httpx.Client(headers=headers, timeout=120)

        def upload(i: int) -> tuple[str, float, float]:
            start = time.perf_counter()
            response = client.post(
                f"{base}/v1/trials", headers={"Idempotency-Key": f"load-{i}"},
                data={"athlete_id": athlete, "reference_id": reference_id},
                files={"video": ("t.mp4", payload, "video/mp4")},
            )  # fmt: skip
            assert response.status_code == 202, response.text
            return response.json()["trial"]["id"], time.perf_counter() - start, start

        began = time.perf_counter()
        with ThreadPoolExecutor(args.uploads) as pool:
            uploads = list(pool.map(upload, range(args.uploads)))
        finished: dict[str, float] = {}

        def all_done() -> bool:
            for trial_id, _, _ in uploads:
                if trial_id in finished:
                    continue
                status = client.get(f"{base}/v1/trials/{trial_id}").json()["status"]
                if status in ("done", "failed"):
                    finished[trial_id] = time.perf_counter()
            return len(finished) == len(uploads)

        wait_for(all_done, 1800, "every trial")
        elapsed = time.perf_counter() - began
        latencies = sorted(latency for _, latency, _ in uploads)
        to_result = sorted(finished[t] - start for t, _, start in uploads)
        ids = {t for t, _, _ in uploads}
        states = [client.get(f"{base}/v1/trials/{t}").json()["status"] for t in ids]
        client.close()
        print(f"mode: {args.mode}; {args.uploads} concurrent uploads of a 10 s 240x320 clip; "
              f"{processes} worker processes")  # fmt: skip
        print(f"upload latency: p50 {1000 * statistics.median(latencies):.0f} ms, "
              f"p95 {1000 * latencies[int(0.95 * (len(latencies) - 1))]:.0f} ms")  # fmt: skip
        print(
            f"time to result: p50 {statistics.median(to_result):.1f} s, max {max(to_result):.1f} s"
        )
        print(
            f"throughput: {len(ids) / elapsed * 60:.1f} trials per minute, "
            f"{len(ids) / elapsed * 60 / processes:.1f} per worker process"
        )
        lost = args.uploads - states.count("done")
        print(f"trials done {states.count('done')}, failed {states.count('failed')}, "
              f"lost {lost}, duplicated {args.uploads - len(ids)}")  # fmt: skip
    finally:
        for worker in workers:
            stop(worker)
        stop(process)
        if admin is not None and database is not None:
            with admin.connect() as connection:
                connection.execute(sa.text(f'DROP DATABASE IF EXISTS "{database}" WITH (FORCE)'))


if __name__ == "__main__":
    main()
