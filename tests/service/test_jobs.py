"""Jobs are never lost: the job row is committed with the upload, a failed hand-off is retried
by the sweep, a job whose worker died is handed over again after its lease, attempts are
bounded, a failed job can be retried, and a dead embedded pool is replaced. On the machine's
SQLite and PostgreSQL, with a broker that is really unreachable."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from service import jobs
from service.jobs import CeleryDispatcher, InProcessDispatcher, run_job, sweep
from service.models import Job, Trial, now
from service.settings import Settings
from service.states import JobKind

from .test_api import athlete_and_session, ready_reference, upload_trial

#: Nothing listens on port 1: every hand-off to this broker fails.
DEAD_BROKER = "redis://127.0.0.1:1/0"


@contextmanager
def broker_down(client: TestClient, settings: Settings) -> Iterator[None]:
    """Within: the app hands its jobs to a Celery broker that does not answer."""
    working = client.app.state.dispatcher  # type: ignore[attr-defined]
    client.app.state.dispatcher = CeleryDispatcher(  # type: ignore[attr-defined]
        settings.model_copy(update={"broker_url": DEAD_BROKER})
    )
    try:
        yield
    finally:
        client.app.state.dispatcher = working  # type: ignore[attr-defined]


def queued_trial_with_the_broker_down(
    client: TestClient, headers: dict[str, str], clips: dict[str, Any], settings: Settings
) -> tuple[dict[str, Any], Any]:
    reference = ready_reference(client, headers, clips)
    athlete, _ = athlete_and_session(client, headers)
    with broker_down(client, settings):
        response = upload_trial(client, headers, clips, athlete, reference["id"])
    assert response.status_code == 202, response.text
    return response.json(), client.app.state.dispatcher  # type: ignore[attr-defined]


def set_job(settings: Settings, job_id: str, **values: Any) -> None:
    engine = sa.create_engine(settings.database_url)
    with engine.begin() as connection:
        connection.execute(sa.update(Job).where(Job.id == uuid.UUID(job_id)).values(**values))
    engine.dispose()


def test_an_upload_whose_hand_off_fails_is_kept_and_delivered_by_the_sweep(
    client: TestClient, coach_headers, clips, settings
):
    accepted, working = queued_trial_with_the_broker_down(client, coach_headers, clips, settings)
    job = client.get(accepted["job"]["url"], headers=coach_headers).json()
    assert job["state"] == "queued"
    trial_url = f"/v1/trials/{accepted['trial']['id']}"
    assert client.get(trial_url, headers=coach_headers).json()["status"] == "queued"

    database = client.app.state.database  # type: ignore[attr-defined]
    assert sweep(database, working, settings) == 1
    assert working.states[-1] == "done"
    assert client.get(trial_url, headers=coach_headers).json()["status"] == "done"
    assert sweep(database, working, settings) == 0  # nothing left to hand over


def test_a_trial_deleted_while_its_analysis_runs_stops_it_quietly(
    client: TestClient, coach_headers, clips, settings, monkeypatch, caplog
):
    accepted, _ = queued_trial_with_the_broker_down(client, coach_headers, clips, settings)
    trial_url = f"/v1/trials/{accepted['trial']['id']}"
    analyse = jobs.HANDLERS[JobKind.ANALYSE_TRIAL]

    def deleted_meanwhile(*args: Any) -> None:
        # The coach deletes the trial (its row, its job, its video) once the job has started.
        assert client.delete(trial_url, headers=coach_headers).status_code == 204
        analyse(*args)

    monkeypatch.setitem(jobs.HANDLERS, JobKind.ANALYSE_TRIAL, deleted_meanwhile)
    with caplog.at_level("INFO", logger=jobs.log.name):
        state = run_job(accepted["job"]["id"], settings.model_dump())
    assert state == "missing"
    assert "what it worked on was deleted" in caplog.text
    assert not [r for r in caplog.records if r.levelname == "ERROR"]  # no failure logged
    assert client.get(trial_url, headers=coach_headers).status_code == 404
    assert client.get(accepted["job"]["url"], headers=coach_headers).status_code == 404


@pytest.mark.slow
def test_a_job_whose_worker_died_is_run_again_then_given_up_then_retried(
    client: TestClient, coach_headers, clips, settings
):
    accepted, working = queued_trial_with_the_broker_down(client, coach_headers, clips, settings)
    job_id = accepted["job"]["id"]
    database = client.app.state.database  # type: ignore[attr-defined]
    trial_url = f"/v1/trials/{accepted['trial']['id']}"

    # Claimed by a worker that is still beating: a second delivery leaves it alone.
    set_job(settings, job_id, state="running", attempts=1, updated_at=now(), dispatched_at=now())
    assert run_job(job_id, settings.model_dump(mode="json")) == "running"
    assert sweep(database, working, settings) == 0

    # Its heartbeat stopped a lease ago: the worker died; the job is handed over and finished.
    stale = now() - timedelta(seconds=settings.job_lease_s + 1)
    set_job(settings, job_id, updated_at=stale, dispatched_at=stale)
    assert sweep(database, working, settings) == 1
    job = client.get(accepted["job"]["url"], headers=coach_headers).json()
    assert (job["state"], job["attempts"]) == ("done", 2)
    # Handed over again just now, a stale job waits a lease for a worker: not re-sent each tick.
    set_job(settings, job_id, state="running", updated_at=stale, dispatched_at=now())
    assert sweep(database, working, settings) == 0

    # A job that killed its worker on every attempt fails with the reason, not for ever.
    set_job(settings, job_id, state="running", attempts=settings.job_max_attempts,
            updated_at=stale, dispatched_at=stale)  # fmt: skip
    engine = sa.create_engine(settings.database_url)
    with engine.begin() as connection:  # as during a run: the trial being analysed
        connection.execute(sa.update(Trial).where(Trial.id == uuid.UUID(accepted["trial"]["id"]))
                           .values(status="processing"))  # fmt: skip
    engine.dispose()
    assert sweep(database, working, settings) == 0
    job = client.get(accepted["job"]["url"], headers=coach_headers).json()
    assert job["state"] == "failed"
    assert f"each of its {settings.job_max_attempts} attempts" in job["error"]
    trial = client.get(trial_url, headers=coach_headers).json()
    assert trial["status"] == "failed"
    assert trial["error"] == job["error"]

    retried = client.post(f"/v1/jobs/{job_id}/retry", headers=coach_headers)
    assert retried.status_code == 202, retried.text
    assert retried.json()["id"] != job_id
    assert client.get(trial_url, headers=coach_headers).json()["status"] == "done"
    again = client.post(f"/v1/jobs/{job_id}/retry", headers=coach_headers)
    assert again.status_code == 409
    assert "later job" in again.json()["detail"]
    assert (
        client.post(f"/v1/jobs/{retried.json()['id']}/retry", headers=coach_headers).status_code
        == 409
    )


def test_a_dead_embedded_pool_is_replaced(settings: Settings):
    dispatcher = InProcessDispatcher(settings)
    try:
        # A job that does not exist, run to its end: the pool has an idle process.
        idle = dispatcher.executor.submit(run_job, str(uuid.uuid4()), dispatcher.settings_values)
        assert idle.result(timeout=60) == "missing"
        broken = dispatcher.executor
        for pid in list(broken._processes):  # type: ignore[attr-defined]
            os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 60
        while not getattr(broken, "_broken", False) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert getattr(broken, "_broken", False)  # concurrent.futures gives up on the pool
        # Readiness finds it and replaces it, without waiting for the next upload.
        assert dispatcher.check() is None
        assert dispatcher.executor is not broken
        dispatcher.enqueue(uuid.uuid4())
        future = dispatcher.executor.submit(run_job, str(uuid.uuid4()), dispatcher.settings_values)
        assert future.result(timeout=60) == "missing"
    finally:
        dispatcher.close()


@pytest.mark.parametrize("nice", [0, 7])
def test_embedded_jobs_run_below_the_api_s_priority(settings: Settings, nice: int):
    dispatcher = InProcessDispatcher(settings.model_copy(update={"worker_nice": nice}))
    try:
        # os.nice(0) answers the process's niceness without changing it.
        assert dispatcher.executor.submit(os.nice, 0).result(timeout=60) == os.nice(0) + nice
    finally:
        dispatcher.close()


@pytest.mark.skipif(
    not Path("/proc/self/autogroup").exists(), reason="the kernel groups no sessions"
)
def test_a_worker_leading_its_own_session_lowers_its_session_s_group_too():
    # Sessions share the cores evenly under autogroup scheduling, whatever their processes'
    # niceness: a worker in a session of its own must lower the session's group. A worker in
    # another's session (the embedded pool in the API's) leaves that group alone. Both run in a
    # new session, so that a wrong call lowers no group but theirs.
    code = (
        "import os\n"
        "from pathlib import Path\n"
        "from service.jobs import lower_priority\n"
        "group = Path('/proc/self/autogroup')\n"
        "os.setsid()\n"
        "fresh = group.read_text().strip()\n"
        "child = os.fork()\n"
        "if child == 0:\n"
        "    lower_priority(7)\n"
        "    os._exit(0 if group.read_text().strip() == fresh else 3)\n"
        "_, status = os.waitpid(child, 0)\n"
        "member = group.read_text().strip()\n"
        "lower_priority(7)\n"
        "print(os.waitstatus_to_exitcode(status), fresh, member, group.read_text().strip(), sep='|')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    member_exit, fresh, member, lowered = out.stdout.strip().split("|")
    assert member_exit == "0"  # the member left the group as it was
    assert fresh.endswith("nice 0")
    assert member == fresh
    assert lowered.endswith("nice 7")  # the leader lowered it


class _Group:
    """A session group whose writes the kernel refuses with ``error``."""

    def __init__(self, error: OSError) -> None:
        self.error, self.writes = error, 0

    def read_text(self) -> str:
        return "/autogroup-7 nice 0\n"

    def write_text(self, _: str) -> int:
        self.writes += 1
        raise self.error


@pytest.mark.parametrize(
    ("error", "writes"), [(BlockingIOError(11, "again"), 3), (PermissionError(1, "no"), 1)]
)
def test_a_session_group_the_kernel_refuses_is_retried_while_busy_then_named(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, error: OSError, writes: int
):
    from service import jobs

    group = _Group(error)
    monkeypatch.setattr(jobs, "AUTOGROUP", group)
    monkeypatch.setattr(jobs.time, "sleep", lambda _: None)
    jobs._lower_session_group(7, attempts=3)
    assert group.writes == writes  # the 100 ms limit waited out, a refusal not
    assert f"could not lower this worker's session group by 7: {error}" in caplog.text


def test_readiness_names_what_is_wrong(client: TestClient, settings):
    ready = client.get("/ready")
    assert ready.status_code == 200, ready.text
    assert ready.json() == {
        "status": "ready", "checks": {"database": "ok", "storage": "ok", "workers": "ok"}
    }  # fmt: skip
    with broker_down(client, settings):
        down = client.get("/ready")
    assert down.status_code == 503
    assert down.headers["retry-after"] == "5"
    body = down.json()
    assert body["status"] == "not ready"
    assert body["checks"]["workers"].startswith("the broker does not answer")
    assert body["checks"]["database"] == "ok"


def test_unknown_routes_and_methods_are_problem_documents(client: TestClient, coach_headers):
    missing = client.get("/v1/nothing-here", headers=coach_headers)
    assert missing.status_code == 404
    assert missing.headers["content-type"] == "application/problem+json"
    assert missing.json()["detail"] == "no route /v1/nothing-here"
    wrong = client.delete("/v1/athletes", headers=coach_headers)
    assert wrong.status_code == 405
    assert wrong.headers["content-type"] == "application/problem+json"
    assert wrong.json()["detail"] == "DELETE is not allowed on /v1/athletes; allowed: GET, POST"
    # Every method the path takes, each a route of its own (the router names the first only).
    assert wrong.headers["allow"] == "GET, POST"
    assert client.put("/v1/keys", headers=coach_headers).headers["allow"] == "GET, POST"
    trial = client.patch(f"/v1/trials/{uuid.uuid4()}", headers=coach_headers)
    assert trial.status_code == 405
    assert trial.headers["allow"] == "GET, DELETE"


def test_a_body_that_is_not_a_json_object_says_what_to_send(client: TestClient, coach_headers):
    # JSON without its content type: read as no object at all.
    bare = client.post("/v1/athletes", headers=coach_headers, content=b'{"name": "Sam"}')
    assert bare.status_code == 422
    assert bare.json()["field"] == "body"
    assert bare.json()["detail"].endswith(
        "send the body as a JSON object, with Content-Type: application/json"
    )
    # Sent as JSON (the media type in any case), but a list: the message is the validator's own.
    for kind in ("application/json", "application/JSON", "application/problem+json"):
        listed = client.post("/v1/athletes", headers={**coach_headers, "Content-Type": kind},
                             content=b'["Sam"]')  # fmt: skip
        assert listed.status_code == 422, kind
        assert listed.json()["field"] == "body"
        assert "Content-Type" not in listed.json()["detail"], kind
    # A media type FastAPI does not read as JSON: the hint, although it names JSON.
    text = client.post("/v1/athletes", headers={**coach_headers, "Content-Type": "text/json"},
                       content=b'{"name": "Sam"}')  # fmt: skip
    assert text.status_code == 422
    assert text.json()["detail"].endswith("with Content-Type: application/json")


def test_the_transaction_commits_before_the_response_is_sent(settings: Settings):
    from service.app import create_app

    from .conftest import InlineDispatcher

    order: list[str] = []
    app = create_app(settings, dispatcher=InlineDispatcher(settings))
    sa.event.listen(app.state.database.engine, "commit", lambda _: order.append("commit"))

    class Spy:
        def __init__(self, inner: Any) -> None:
            self.inner = inner

        async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
            async def spied(message: dict[str, Any]) -> None:
                if message["type"] == "http.response.start":
                    order.append(f"response {message['status']}")
                await send(message)

            await self.inner(scope, receive, spied)

    app.add_middleware(Spy)
    with TestClient(app) as client:
        order.clear()
        created = client.post("/v1/coaches", json={"name": "Ann"})
        assert created.status_code == 201
        assert order == ["commit", "response 201"]
        headers = {"Authorization": f"Bearer {created.json()['api_key']}"}
        order.clear()
        assert client.post("/v1/athletes", headers=headers, json={"name": "Sam"}).status_code == 201
        assert order == ["commit", "response 201"]


def test_files_no_row_refers_to_are_swept_once_old(client: TestClient, coach_headers, clips):
    from service.orphans import sweep_orphans

    reference = ready_reference(client, coach_headers, clips)
    storage = client.app.state.storage  # type: ignore[attr-defined]
    database = client.app.state.database  # type: ignore[attr-defined]
    (coach_folder,) = storage.path("coaches").iterdir()
    # What a killed upload leaves: a stored video without its row, and a cut-off part file.
    orphan = coach_folder / "trials" / str(uuid.uuid4())
    orphan.mkdir(parents=True)
    (orphan / "video.mp4").write_bytes(b"\0" * 1000)
    part = coach_folder / "trials" / ".video.mp4.0123.part"
    part.write_bytes(b"\0" * 10)
    kept = sorted(
        p for p in storage.root.rglob("*") if p.is_file() and p not in (part, orphan / "video.mp4")
    )

    assert sweep_orphans(database, storage, older_than_s=3600) == []  # too recent to tell
    old = time.time() - 7200
    for path in (orphan / "video.mp4", orphan, part):
        os.utime(path, (old, old))
    removed = sweep_orphans(database, storage, older_than_s=3600)
    assert sorted(removed) == sorted(str(p.relative_to(storage.root)) for p in (orphan, part))
    assert not orphan.exists()
    assert not part.exists()
    assert sorted(p for p in storage.root.rglob("*") if p.is_file()) == kept
    reference_now = client.get(f"/v1/references/{reference['id']}", headers=coach_headers).json()
    assert reference_now["status"] == "ready"


def test_a_database_that_does_not_answer_is_a_503_with_retry_after(tmp_path):
    from service.app import create_app

    from .conftest import InlineDispatcher

    down = Settings(
        database_url="postgresql+psycopg://postgres@127.0.0.1:1/test?connect_timeout=2",
        storage_dir=tmp_path / "storage", dispatch_interval_s=0,
    )  # fmt: skip
    with TestClient(create_app(down, dispatcher=InlineDispatcher(down))) as client:
        response = client.post("/v1/coaches", json={"name": "Ann"})
        assert response.status_code == 503
        assert response.headers["content-type"] == "application/problem+json"
        assert response.headers["retry-after"] == "5"
        assert "the database does not answer" in response.json()["detail"]
        ready = client.get("/ready")
        assert ready.status_code == 503
        assert ready.json()["checks"]["database"].startswith("the database does not answer")
        assert ready.json()["checks"]["storage"] == "ok"


def test_a_reference_being_tracked_has_nothing_left_to_propose(
    client: TestClient, coach_headers, clips, settings
):
    from .test_api import label_from_truth, upload_reference

    created = upload_reference(client, coach_headers, clips)
    reference = client.get(f"/v1/references/{created['reference']['id']}", headers=coach_headers)
    with broker_down(client, settings):  # its tracking job waits: the reference stays "tracking"
        label_from_truth(client, coach_headers, reference.json(), clips["reference"].joints)
    url = f"/v1/references/{reference.json()['id']}"
    assert client.get(url, headers=coach_headers).json()["status"] == "tracking"
    proposals = client.get(f"{url}/proposals", headers=coach_headers)
    assert proposals.status_code == 200
    assert proposals.json() == {"order": [], "keyframes": {}}
    relabel = client.put(f"{url}/labels", headers=coach_headers, json={"keyframes": {}})
    assert relabel.status_code == 409
    assert "being tracked" in relabel.json()["detail"]
