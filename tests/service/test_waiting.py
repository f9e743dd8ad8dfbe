"""Reading a trial or a job with ``wait``: the answer comes once it has finished, while the
analysis runs in another thread against the same database (SQLite, and PostgreSQL where it
runs), or with its state at the end of the wait."""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.jobs import Dispatcher, run_job
from service.settings import Settings

from .test_api import athlete_and_session, ready_reference, upload_reference, upload_trial


class LaterDispatcher(Dispatcher):
    """Runs each job in this process: at once, or, once ``later`` is set, in a thread after
    ``delay`` seconds (never, with a delay of None)."""

    def __init__(self, settings: Settings) -> None:
        self.values = settings.values()
        self.later = False
        self.delay: float | None = 0.0
        self.threads: list[threading.Timer] = []

    def enqueue(self, job_id: uuid.UUID) -> None:
        if not self.later:
            run_job(str(job_id), self.values)
        elif self.delay is not None:
            timer = threading.Timer(self.delay, run_job, (str(job_id), self.values))
            self.threads.append(timer)
            timer.start()


@pytest.fixture
def later(settings: Settings) -> Iterator[tuple[TestClient, LaterDispatcher]]:
    dispatcher = LaterDispatcher(settings)
    with TestClient(create_app(settings, dispatcher=dispatcher)) as client:
        yield client, dispatcher
    for timer in dispatcher.threads:
        timer.join(timeout=120)


def new_coach(client: TestClient) -> dict[str, str]:
    """The auth headers of a new coach."""
    key = client.post("/v1/coaches", json={"name": "A"}).json()["api_key"]
    return {"Authorization": f"Bearer {key}"}


def started_trial(
    client: TestClient, dispatcher: LaterDispatcher, headers: dict[str, str], clips, delay
) -> dict:  # type: ignore[no-untyped-def]
    reference = ready_reference(client, headers, clips)
    athlete_id, session_id = athlete_and_session(client, headers)
    dispatcher.later, dispatcher.delay = True, delay
    response = upload_trial(client, headers, clips, athlete_id, reference["id"], session_id)
    assert response.status_code == 202, response.text
    accepted: dict = response.json()
    return accepted


def test_a_trial_read_with_wait_answers_once_its_results_are_stored(later, clips) -> None:  # type: ignore[no-untyped-def]
    client, dispatcher = later
    headers = new_coach(client)
    accepted = started_trial(client, dispatcher, headers, clips, delay=0.5)
    url = f"/v1/trials/{accepted['trial']['id']}"
    assert client.get(url, headers=headers).json()["status"] == "queued"
    start = time.monotonic()
    trial = client.get(url, headers=headers, params={"wait": 60}).json()
    waited = time.monotonic() - start
    assert trial["status"] == "done", trial
    assert trial["results"]["assessment"]["events"]["frames"]["top"] > 0
    assert 0.4 < waited < 60
    job = client.get(accepted["job"]["url"], headers=headers, params={"wait": 60}).json()
    assert job["state"] == "done", job
    assert job["progress_done"] == job["progress_total"] > 0


def test_a_wait_that_ends_first_answers_with_the_state_then(later, clips) -> None:  # type: ignore[no-untyped-def]
    client, dispatcher = later
    headers = new_coach(client)
    accepted = started_trial(client, dispatcher, headers, clips, delay=None)  # never runs
    for url, field, state in (
        (f"/v1/trials/{accepted['trial']['id']}", "status", "queued"),
        (accepted["job"]["url"], "state", "queued"),
    ):
        start = time.monotonic()
        answer = client.get(url, headers=headers, params={"wait": 0.3})
        assert answer.status_code == 200, answer.text
        assert answer.json()[field] == state
        assert time.monotonic() - start >= 0.3


def test_a_reference_read_with_wait_answers_once_its_key_frames_are_proposed(later, clips) -> None:  # type: ignore[no-untyped-def]
    client, dispatcher = later
    headers = new_coach(client)
    dispatcher.later, dispatcher.delay = True, 0.5
    created = upload_reference(client, headers, clips)
    url = f"/v1/references/{created['reference']['id']}"
    assert client.get(url, headers=headers).json()["status"] == "processing"
    reference = client.get(url, headers=headers, params={"wait": 60}).json()
    assert reference["status"] == "labelling", reference
    assert len(reference["keyframes"]) >= 3


@pytest.mark.parametrize("wait", ["-1", "61", "soon"])
def test_a_wait_out_of_range_is_422_naming_it(client: TestClient, coach_headers, wait) -> None:  # type: ignore[no-untyped-def]
    ids = uuid.uuid4()
    for url in (f"/v1/trials/{ids}", f"/v1/jobs/{ids}", f"/v1/references/{ids}"):
        response = client.get(url, headers=coach_headers, params={"wait": wait})
        assert response.status_code == 422, response.text
        assert response.json()["field"] == "wait"
