"""Real processes: the service under uvicorn with its embedded worker pool, and Celery workers
on the machine's Redis and PostgreSQL, one of them killed mid-job."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import sqlalchemy as sa
from alembic import command

from coach_core.skeleton import JOINT_NAMES

from .conftest import POSTGRES_ADMIN, ROOT, alembic_config

pytestmark = pytest.mark.slow


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(predicate, timeout: float, what: str):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}")


def start(
    args: list[str], env: dict[str, str], log: Path, cwd: Path = ROOT
) -> subprocess.Popen[bytes]:
    """``args`` run from the checkout ``cwd`` in a session of their own, output to ``log``."""
    with log.open("wb") as handle:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(args, cwd=cwd, env=env, stdout=handle, stderr=subprocess.STDOUT,
                                start_new_session=True)  # fmt: skip


def stop(process: subprocess.Popen[bytes], sig: int = signal.SIGTERM) -> None:
    if process.poll() is None:
        os.killpg(process.pid, sig)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def serve(
    env: dict[str, str], tmp_path: Path, tree: Path = ROOT
) -> tuple[subprocess.Popen[bytes], str]:
    """The service of checkout ``tree`` on a free port, once it answers; its log in
    ``tmp_path``."""
    port = free_port()
    process = start(
        [sys.executable, "-m", "service", "--port", str(port)], env, tmp_path / "api.log", tree
    )
    base = f"http://127.0.0.1:{port}"

    def healthy() -> bool:
        try:
            return httpx.get(f"{base}/health", timeout=1.0).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(healthy, 60, f"the API of {tree} to answer")
    return process, base


def make_reference(base: str, headers: dict[str, str], path: Path, truth: np.ndarray) -> str:
    with path.open("rb") as handle:
        created = httpx.post(f"{base}/v1/references", headers=headers, data={"name": "model"},
                             files={"video": ("r.mp4", handle, "video/mp4")}, timeout=60).json()  # fmt: skip
    reference_id = created["reference"]["id"]
    job_url = created["job"]["url"]
    wait_for(
        lambda: httpx.get(job_url, headers=headers).json()["state"] == "done", 120, "key frames"
    )
    reference = httpx.get(f"{base}/v1/references/{reference_id}", headers=headers).json()
    labels = {
        str(k["frame"]): {
            n: [float(v) for v in truth[k["frame"]][i]] for i, n in enumerate(JOINT_NAMES)
        }
        for k in reference["keyframes"]
    }
    response = httpx.put(f"{base}/v1/references/{reference_id}/labels", headers=headers,
                         json={"keyframes": labels}, timeout=60)  # fmt: skip
    assert response.status_code == 202, response.text
    wait_for(lambda: httpx.get(f"{base}/v1/references/{reference_id}", headers=headers).json()["status"] == "ready",
             120, "the reference to be ready")  # fmt: skip
    return reference_id


def upload_trial(
    base: str, headers: dict[str, str], path: Path, athlete: str, reference: str
) -> dict[str, Any]:
    with path.open("rb") as handle:
        response = httpx.post(f"{base}/v1/trials", headers=headers,
                              data={"athlete_id": athlete, "reference_id": reference},
                              files={"video": ("t.mp4", handle, "video/mp4")}, timeout=60)  # fmt: skip
    assert response.status_code == 202, response.text
    return response.json()


def long_trial_under_way(
    base: str, headers: dict[str, str], swing_files: dict[str, Any], athlete: str, reference: str
) -> tuple[dict[str, Any], str]:
    """A 12 s trial uploaded and its job 20 frames in: (the upload's answer, its job's URL)."""
    accepted = upload_trial(base, headers, swing_files["folder"] / "long.mp4", athlete, reference)
    job_url = accepted["job"]["url"]
    wait_for(lambda: httpx.get(job_url, headers=headers).json()["progress_done"] >= 20, 120,
             "the job to be under way")  # fmt: skip
    return accepted, job_url


def embedded_env(tmp_path: Path) -> dict[str, str]:
    """The embedded default (SQLite file, local storage, in-process pool) in a folder."""
    return {**os.environ, "COACH_DATABASE_URL": f"sqlite:///{tmp_path / 'coach.db'}",
            "COACH_STORAGE_DIR": str(tmp_path / "storage"), "COACH_WORKING_MAX_SIDE": "320"}  # fmt: skip


def coach_with_reference(base: str, swing_files: dict[str, Any]) -> tuple[dict[str, str], str, str]:
    """A new coach's auth headers, a ready reference labelled from truth, and an athlete."""
    key = httpx.post(f"{base}/v1/coaches", json={"name": "Ann"}).json()["api_key"]
    headers = {"Authorization": f"Bearer {key}"}
    path = swing_files["folder"] / "reference.mp4"
    reference = make_reference(base, headers, path, swing_files["reference"].joints)
    athlete = httpx.post(f"{base}/v1/athletes", headers=headers, json={"name": "Sam"}).json()["id"]
    return headers, reference, athlete


def test_uvicorn_with_the_embedded_worker_pool(tmp_path: Path, swing_files):
    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        headers, reference, athlete = coach_with_reference(base, swing_files)
        folder = swing_files["folder"]
        accepted = upload_trial(base, headers, folder / "trial.mp4", athlete, reference)
        trial_url = f"{base}/v1/trials/{accepted['trial']['id']}"
        trial = wait_for(lambda: (t := httpx.get(trial_url, headers=headers).json())["status"] == "done" and t,
                         120, "the trial")  # fmt: skip
        assert trial["results"]["assessment"]["tempo"]["ratio"] > 2.0
        stop(process)

        def group_gone() -> bool:
            try:
                os.killpg(process.pid, 0)
            except ProcessLookupError:
                return True
            return False

        # Stopped, its pool's processes and queues go with it: none is left running (the
        # resource tracker, the last, reports what it had to clean up as it ends), and no
        # semaphore is reported leaked.
        wait_for(group_gone, 20, "the server's processes to end")
        log = (tmp_path / "api.log").read_text()
        assert "Application shutdown complete" in log
        assert "leaked" not in log, log[-2000:]
    finally:
        stop(process)


def test_the_embedded_default_answers_many_clients_at_once_without_failures(tmp_path: Path):
    from concurrent.futures import ThreadPoolExecutor

    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        key = httpx.post(f"{base}/v1/coaches", json={"name": "Ann"}).json()["api_key"]
        headers = {"Authorization": f"Bearer {key}"}

        def client(n: int) -> list[int]:
            statuses = []
            with httpx.Client(base_url=base, headers=headers, timeout=60) as http:
                for i in range(8):
                    athlete = http.post("/v1/athletes", json={"name": f"a{n}-{i}"})
                    made = http.post("/v1/sessions", json={"athlete_id": athlete.json()["id"],
                                                           "name": "range"})  # fmt: skip
                    read = http.get(f"/v1/sessions/{made.json()['id']}")  # at once: committed
                    statuses += [athlete.status_code, made.status_code, read.status_code,
                                 http.get("/v1/athletes").status_code]  # fmt: skip
            return statuses

        with ThreadPoolExecutor(50) as pool:
            statuses = [s for batch in pool.map(client, range(50)) for s in batch]
        assert statuses.count(201) == 50 * 8 * 2
        assert statuses.count(200) == 50 * 8 * 2
        listed = httpx.get(f"{base}/v1/athletes", headers=headers)
        assert listed.headers["x-total-count"] == "400"
    finally:
        stop(process)


def test_a_stopped_service_frees_its_port_and_leaves_no_worker(tmp_path: Path, swing_files):
    process, base = serve(embedded_env(tmp_path), tmp_path)
    try:
        coach_with_reference(base, swing_files)  # jobs ran: the pool has its processes
        workers = children(process.pid)
        assert workers, "the embedded pool has no process"
        for pid in [*workers, process.pid]:  # as `pkill -f "python -m service"` stops it
            os.kill(pid, signal.SIGTERM)
        process.wait(timeout=30)
    finally:
        stop(process)
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in workers if _alive(p)]
    port = int(base.rsplit(":", 1)[1])
    with socket.socket() as s:  # nothing holds the port any more
        s.bind(("127.0.0.1", port))


def _stat(pid: int | str) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command name (state first), or None."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _alive(pid: int) -> bool:
    """A process that exists and is not a zombie."""
    fields = _stat(pid)
    return fields is not None and fields[0] != "Z"


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        fields = _stat(entry.name) if entry.name.isdigit() else None
        if fields is not None and int(fields[1]) == pid:
            found.append(int(entry.name))
    return found


def test_a_killed_embedded_worker_is_replaced_and_its_job_finished(tmp_path: Path, swing_files):
    env = {**embedded_env(tmp_path), "COACH_JOB_LEASE_S": "6", "COACH_DISPATCH_INTERVAL_S": "1"}
    process, base = serve(env, tmp_path)
    replacements: list[int] = []
    try:
        headers, reference, athlete = coach_with_reference(base, swing_files)
        folder = swing_files["folder"]
        accepted, job_url = long_trial_under_way(base, headers, swing_files, athlete, reference)
        workers = children(process.pid)
        assert workers, "the embedded pool has no process"
        for pid in workers:
            os.kill(pid, signal.SIGKILL)  # the pool's process dies mid-job
        # Uploads go on being accepted and run on a new pool.
        second = upload_trial(base, headers, folder / "trial.mp4", athlete, reference)
        for url in (job_url, second["job"]["url"]):
            wait_for(lambda u=url: httpx.get(u, headers=headers).json()["state"] == "done", 240,
                     "the jobs after the kill")  # fmt: skip
        assert httpx.get(job_url, headers=headers).json()["attempts"] == 2
        assert httpx.get(f"{base}/ready").json()["checks"]["workers"] == "ok"
        trial = httpx.get(f"{base}/v1/trials/{accepted['trial']['id']}", headers=headers).json()
        assert trial["results"]["tracking"]["frames"] == swing_files["long"].joints.shape[0]
        replacements = children(process.pid)
        assert replacements
        assert not set(replacements) & set(workers)
    finally:
        stop(process)
    # A stopped service leaves no pool process behind (orphaned to init, still running).
    deadline = time.monotonic() + 10
    while any(Path(f"/proc/{p}").exists() for p in replacements) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in replacements if _alive(p)]


@contextmanager
def scratch_postgres(prefix: str = "coach_celery", migrate: bool = True) -> Iterator[str]:
    """The URL of a new database on the machine's PostgreSQL, migrated (unless the service
    served on it migrates it, perhaps another checkout's); dropped afterwards."""
    name = f"{prefix}_{uuid.uuid4().hex[:10]}"
    admin = sa.create_engine(POSTGRES_ADMIN, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(sa.text(f'CREATE DATABASE "{name}"'))
    url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    try:
        if migrate:
            command.upgrade(alembic_config(url), "head")
        yield url
    finally:
        with admin.connect() as connection:
            connection.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture
def postgres_url() -> Iterator[str]:
    with scratch_postgres() as url:
        yield url


def celery_env(tmp_path: Path, database_url: str) -> dict[str, str]:
    return {
        **os.environ,
        "COACH_DATABASE_URL": database_url,
        "COACH_STORAGE_DIR": str(tmp_path / "storage"),
        "COACH_WORKER": "celery",
        "COACH_BROKER_URL": "redis://127.0.0.1:6379/0",
        "COACH_QUEUE": f"test-{uuid.uuid4().hex[:8]}",
        "COACH_VISIBILITY_TIMEOUT_S": "5",
        "COACH_JOB_LEASE_S": "6",
        "COACH_DISPATCH_INTERVAL_S": "1",
        "COACH_WORKING_MAX_SIDE": "320",
    }


def deployment_env(tmp_path: Path, database_url: str) -> dict[str, str]:
    """:func:`celery_env` with the lease and redelivery of a real deployment (the settings'
    defaults), not the fault tests' short ones: for the benches."""
    env = celery_env(tmp_path, database_url)
    for setting in ("COACH_VISIBILITY_TIMEOUT_S", "COACH_JOB_LEASE_S"):
        env.pop(setting)
    return env


def start_worker(env: dict[str, str], log: Path, tree: Path = ROOT) -> subprocess.Popen[bytes]:
    return start([sys.executable, "-m", "celery", "-A", "service.worker", "worker", "--pool=solo",
                  "--concurrency=1", "--loglevel=INFO", "--without-gossip", "--without-mingle"],
                 env, log, tree)  # fmt: skip


def test_celery_worker_killed_mid_job_still_completes_the_trial_once(
    tmp_path: Path, postgres_url, swing_files
):
    env = celery_env(tmp_path, postgres_url)
    worker = start_worker(env, tmp_path / "worker1.log")
    process, base = serve(env, tmp_path)
    try:
        headers, reference, athlete = coach_with_reference(base, swing_files)
        accepted, job_url = long_trial_under_way(base, headers, swing_files, athlete, reference)
        stop(worker, signal.SIGKILL)  # the worker dies mid-job
        assert httpx.get(job_url, headers=headers).json()["state"] == "running"
        worker = start_worker(env | {"COACH_WORKER_NICE": "7"}, tmp_path / "worker2.log")
        job = wait_for(lambda: (j := httpx.get(job_url, headers=headers).json())["state"] == "done" and j,
                       240, "the retried job")  # fmt: skip
        assert job["attempts"] >= 2
        # The worker ran the job below the API's priority (field 19 of /proc/<pid>/stat; 17
        # after the command name and the state).
        assert int(_stat(worker.pid)[16]) == int(_stat(process.pid)[16]) + 7  # type: ignore[index]
        trial = httpx.get(f"{base}/v1/trials/{accepted['trial']['id']}", headers=headers).json()
        assert trial["status"] == "done"
        assert trial["results"]["tracking"]["frames"] == swing_files["long"].joints.shape[0]
        engine = sa.create_engine(postgres_url)
        with engine.connect() as connection:
            trials = connection.execute(sa.text("select count(*) from trial")).scalar_one()
        engine.dispose()
        assert trials == 1
    finally:
        stop(process)
        stop(worker)
