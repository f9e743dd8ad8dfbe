"""The S3-compatible storage backend against a real object store (SeaweedFS): what one
machine writes, another reads; what is deleted is gone from both; a store that does not
answer is a 503, not a lost upload."""

from __future__ import annotations

import contextlib
import shutil
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from botocore.exceptions import ClientError
from fastapi.testclient import TestClient

from service.app import create_app
from service.jobs import Dispatcher, run_job, sweep
from service.settings import Settings
from service.storage import S3Store, Storage, StorageUnavailable
from tests.seaweedfs import KEY, SECRET, S3Server, free_ports, halt, launch, s3_server, wait_ready

from .conftest import InlineDispatcher
from .test_api import athlete_and_session, ready_reference, upload_trial
from .test_uploads import send

pytestmark = pytest.mark.s3


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[S3Server]:
    with s3_server(tmp_path_factory.mktemp("seaweedfs")) as running:
        yield running


@pytest.fixture
def bucket(server: S3Server) -> Iterator[str]:
    """A new bucket, removed at the end (a bucket holds volumes of the server's own)."""
    name = f"coach-{uuid.uuid4().hex[:12]}"
    yield name
    remote = store(server, name)
    with contextlib.suppress(StorageUnavailable, ClientError):
        remote.remove(remote.under(""))
        remote.client.delete_bucket(Bucket=name)


def store(server: S3Server, bucket: str) -> S3Store:
    return S3Store(
        bucket, endpoint_url=server.url, access_key_id=server.key,
        secret_access_key=server.secret,
    )  # fmt: skip


def test_what_one_machine_writes_another_reads_and_deletes(
    server: S3Server, bucket: str, tmp_path: Path
):
    here = Storage(tmp_path / "here", store(server, bucket))
    there = Storage(tmp_path / "there", store(server, bucket))
    here.write_stream("coaches/c/trials/t/video.mp4", [b"abc", b"def"])
    # A folder written in place (a reference's model), then sent whole.
    folder = here.path("coaches/c/references/r")
    folder.mkdir(parents=True)
    (folder / "reference.json").write_text('{"n": 1}')
    (folder / "keyframes.npz").write_bytes(bytes(range(256)) * 40)
    here.publish("coaches/c/references/r")

    assert not (tmp_path / "there" / "coaches").exists()
    assert there.path("coaches/c/trials/t/video.mp4").read_bytes() == b"abcdef"
    fetched = there.path("coaches/c/references/r")
    assert sorted(p.name for p in fetched.iterdir()) == ["keyframes.npz", "reference.json"]
    assert (fetched / "keyframes.npz").read_bytes() == bytes(range(256)) * 40
    assert there.exists("coaches/c/references/r/reference.json")
    stored = store(server, bucket).under("")
    assert sorted(stored) == [
        "coaches/c/references/r/keyframes.npz",
        "coaches/c/references/r/reference.json",
        "coaches/c/trials/t/video.mp4",
    ]
    # Written again on one machine: the other's copy is brought up to date.
    here.write_stream("coaches/c/references/r/reference.json", [b'{"n": 22}'])
    assert there.path("coaches/c/references/r/reference.json").read_text() == '{"n": 22}'
    # A key that only shares a prefix is not part of a folder.
    here.write_stream("coaches/c/references/r2/reference.json", [b"{}"])
    assert sorted(store(server, bucket).under("coaches/c/references/r")) == [
        "coaches/c/references/r/keyframes.npz",
        "coaches/c/references/r/reference.json",
    ]

    there.delete("coaches/c/references/r")
    assert not there.local("coaches/c/references/r").exists()
    # The first machine's copies go once it looks: the store is the record.
    assert not here.exists("coaches/c/references/r/reference.json")
    assert not here.path("coaches/c/references/r").exists()
    assert sorted(store(server, bucket).under("")) == [
        "coaches/c/references/r2/reference.json",
        "coaches/c/trials/t/video.mp4",
    ]
    assert "coaches/c/trials/t/video.mp4" in Storage(tmp_path / "third", here.remote).files()


def test_a_copy_written_here_and_not_sent_yet_is_kept_and_a_same_size_rewrite_is_fetched(
    server: S3Server, bucket: str, tmp_path: Path
):
    here = Storage(tmp_path / "here", store(server, bucket))
    there = Storage(tmp_path / "there", store(server, bucket))
    here.write_stream("u/data", [b"12345"])
    with here.path("u/data").open("ab") as handle:  # a piece being appended, not sent yet
        handle.write(b"678")
    assert here.path("u").joinpath("data").read_bytes() == b"12345678"
    assert there.path("u/data").read_bytes() == b"12345"
    here.publish("u/data")
    assert there.path("u/data").read_bytes() == b"12345678"
    # Rewritten elsewhere within the same second, to the same size.
    here.write_stream("u/data", [b"abcdefgh"])
    assert there.path("u/data").read_bytes() == b"abcdefgh"
    # A file written here that was never sent is no copy of a deleted one: it stays.
    (there.path("u") / "new").write_bytes(b"n")
    assert there.path("u").joinpath("new").read_bytes() == b"n"


def test_files_sent_before_are_not_sent_again(server: S3Server, bucket: str, tmp_path: Path):
    sent: list[str] = []
    remote = store(server, bucket)
    put = remote.put

    def counted(key: str, source: Path) -> Any:
        sent.append(key)
        return put(key, source)

    remote.put = counted  # type: ignore[method-assign]
    storage = Storage(tmp_path / "local", remote)
    storage.write_stream("a/video.mp4", [b"x" * 5000])
    (storage.path("a") / "plot.png").write_bytes(b"png")
    storage.publish("a")
    storage.publish("a")
    assert sent == ["a/video.mp4", "a/plot.png"]


def test_an_upload_refused_by_its_check_never_reaches_the_store(
    server: S3Server, bucket: str, tmp_path: Path
):
    storage = Storage(tmp_path / "local", store(server, bucket))

    def refuse(_: Path) -> None:
        raise ValueError("not a video")

    with pytest.raises(ValueError, match="not a video"):
        storage.write_stream("a/video.mp4", [b"png"], verify=refuse)
    assert store(server, bucket).under("") == {}


def test_a_store_that_does_not_answer_is_said_and_refused(tmp_path: Path):
    remote = S3Store("coach-down", endpoint_url="http://127.0.0.1:1", timeout_s=1.0)
    storage = Storage(tmp_path / "local", remote)
    problem = storage.check()
    assert problem is not None
    assert "does not answer" in problem
    with pytest.raises(StorageUnavailable):
        storage.write_stream("a/b.json", [b"{}"])


def coach(client: TestClient) -> dict[str, str]:
    created = client.post("/v1/coaches", json={"name": "Ann"})
    assert created.status_code == 201, created.text
    return {"Authorization": f"Bearer {created.json()['api_key']}"}


def s3_settings(settings: Settings, server: S3Server, bucket: str, folder: Path) -> Settings:
    return Settings(
        **{
            **settings.model_dump(), "storage_dir": folder, "storage_backend": "s3",
            "s3_endpoint_url": server.url, "s3_bucket": bucket, "s3_access_key_id": server.key,
            "s3_secret_access_key": server.secret,
        }
    )  # fmt: skip


def test_a_trial_analysed_on_another_machine_is_served_from_the_store(
    server: S3Server, bucket: str, settings: Settings, tmp_path: Path, clips
):
    """The API keeps its files in one folder, the worker in another (another machine): the
    reference, trial, joints, plots and videos reach each other through the object store."""
    api = s3_settings(settings, server, bucket, tmp_path / "api")
    worker = s3_settings(settings, server, bucket, tmp_path / "worker")
    app = create_app(api, dispatcher=InlineDispatcher(worker))
    with TestClient(app) as client:
        ready = client.get("/ready").json()
        assert ready["checks"]["storage"] == "ok", ready
        headers = {
            "Authorization": f"Bearer {client.post('/v1/coaches', json={'name': 'A'}).json()['api_key']}"
        }
        reference = ready_reference(client, headers, clips)
        athlete, session = athlete_and_session(client, headers)
        created = upload_trial(client, headers, clips, athlete, reference["id"], session)
        assert created.status_code == 202, created.text
        trial_id = created.json()["trial"]["id"]
        trial = client.get(f"/v1/trials/{trial_id}", headers=headers).json()
        assert trial["status"] == "done", trial
        assert trial["results"]["videos"], trial["results"]
        # The worker's files are not in the API's folder, only in the store: drop what the
        # API holds and every file is still served.
        shutil.rmtree(tmp_path / "api" / "coaches")
        joints = client.get(f"/v1/trials/{trial_id}/joints", headers=headers)
        assert joints.status_code == 200
        assert len(joints.json()["joints"]) > 10
        name = trial["results"]["videos"][0]
        video = client.get(f"/v1/trials/{trial_id}/videos/{name}.mp4", headers=headers)
        assert video.status_code == 200
        assert video.content[4:8] == b"ftyp"
        for plot in trial["results"]["plots"]:
            picture = client.get(f"/v1/trials/{trial_id}/plots/{plot}.png", headers=headers)
            assert picture.status_code == 200
            assert picture.content[:4] == b"\x89PNG"
        keys = store(server, bucket).under("")
        assert any(k.endswith(f"trials/{trial_id}/joints.json") for k in keys)
        assert any(k.endswith(f"trials/{trial_id}/video.mp4") for k in keys)
        # Erasure reaches the store.
        assert client.delete(f"/v1/trials/{trial_id}", headers=headers).status_code == 204
        assert not any(f"trials/{trial_id}/" in k for k in store(server, bucket).under(""))


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)  # a test of storage
def test_a_resumable_upload_goes_on_through_another_api_machine(
    server: S3Server, bucket: str, settings: Settings, tmp_path: Path, clips
):
    """Pieces of one upload sent to two API processes with their own folders (a load
    balancer between them) make one video, analysed as a trial."""
    one = s3_settings(settings, server, bucket, tmp_path / "one")
    two = s3_settings(settings, server, bucket, tmp_path / "two")
    video = (clips["folder"] / "trial.mp4").read_bytes()
    half = len(video) // 2
    with (
        TestClient(create_app(one, dispatcher=InlineDispatcher(one))) as first,
        TestClient(create_app(two, dispatcher=InlineDispatcher(two))) as second,
    ):
        headers = coach(first)
        reference = ready_reference(first, headers, clips)
        athlete, session = athlete_and_session(first, headers)
        created = first.post(
            "/v1/uploads", headers=headers, json={"length": len(video), "content_type": "video/mp4"}
        )
        assert created.status_code == 201, created.text
        url = created.headers["Location"]
        assert send(first, headers, url, 0, video[:half]).status_code == 200
        head = second.head(url, headers=headers)
        assert head.headers["Upload-Offset"] == str(half)
        assert send(second, headers, url, half, video[half:]).status_code == 200
        # Each piece went to the store once, as an object of its own: an upload's bytes are
        # moved once, however many pieces it comes in.
        upload = f"/uploads/{created.json()['id']}/pieces/"
        held = store(server, bucket).under("")
        pieces = sorted((k.rsplit("/", 1)[1], v.size) for k, v in held.items() if upload in k)
        assert pieces == [(f"{0:015d}", half), (f"{half:015d}", len(video) - half)]
        trial = first.post(
            "/v1/trials", headers=headers,
            data={"athlete_id": athlete, "reference_id": reference["id"], "session_id": session,
                  "upload_id": created.json()["id"]},
        )  # fmt: skip
        assert trial.status_code == 202, trial.text
        done = second.get(f"/v1/trials/{trial.json()['trial']['id']}", headers=headers).json()
        assert done["status"] == "done", done
        assert done["results"]["tracking"]["frames"] > 10


def test_a_piece_the_store_did_not_take_is_sent_with_the_next(
    server: S3Server, bucket: str, settings: Settings, tmp_path: Path
):
    from service.models import Coach
    from service.uploads import append, completed_bytes, create_upload

    here = Storage(tmp_path / "here", store(server, bucket))
    coach = Coach(id=uuid.uuid4(), name="Ann")
    upload = create_upload(here, settings, coach, 8, "video/mp4")
    working = here.remote
    dead = S3Store(bucket, endpoint_url="http://127.0.0.1:1", access_key_id=KEY,
                   secret_access_key=SECRET, timeout_s=1.0)  # fmt: skip

    def store_goes_down() -> Iterator[bytes]:
        yield b"abcd"
        here.remote = dead  # the store stops answering while the piece arrives

    with pytest.raises(StorageUnavailable):
        append(here, settings, coach, upload.id, 0, store_goes_down())
    here.remote = working
    # The piece is kept here; the next one, once the store answers again, takes it along.
    assert append(here, settings, coach, upload.id, 4, [b"efgh"]).complete
    there = Storage(tmp_path / "there", store(server, bucket))
    chunks, _ = completed_bytes(there, settings, coach, upload.id)
    assert b"".join(chunks) == b"abcdefgh"


def test_an_upload_while_the_store_is_down_is_a_503_and_nothing_is_kept(
    settings: Settings, tmp_path: Path, clips
):
    down = Settings(
        **{
            **settings.model_dump(),
            "storage_dir": tmp_path / "api",
            "storage_backend": "s3",
            "s3_endpoint_url": "http://127.0.0.1:1",
        }
    )
    app = create_app(down, dispatcher=InlineDispatcher(down))
    with TestClient(app) as client:
        ready = client.get("/ready")
        assert ready.status_code == 503
        assert "object store" in ready.json()["checks"]["storage"]
        headers = {
            "Authorization": f"Bearer {client.post('/v1/coaches', json={'name': 'A'}).json()['api_key']}"
        }
        with (clips["folder"] / "reference.mp4").open("rb") as handle:
            response = client.post(
                "/v1/references", headers=headers, data={"name": "model", "motion": "golf"},
                files={"video": ("reference.mp4", handle, "video/mp4")},
            )  # fmt: skip
        assert response.status_code == 503, response.text
        assert response.headers["content-type"] == "application/problem+json"
        assert response.headers["retry-after"] == "5"
        assert "object store" in response.json()["detail"]
        listed = client.get("/v1/references", headers=headers)
        assert listed.status_code == 200
        assert listed.json() == []
        assert not [p for p in (tmp_path / "api").rglob("*") if p.is_file()]  # not even a part


class Queue(Dispatcher):
    """Keeps the jobs handed over, to be run when the test says."""

    def __init__(self) -> None:
        self.jobs: list[uuid.UUID] = []

    def enqueue(self, job_id: uuid.UUID) -> None:
        self.jobs.append(job_id)


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)  # a test of storage
def test_a_job_that_finds_the_store_down_waits_and_runs_once_it_is_back(
    settings: Settings, tmp_path: Path, clips
):
    """The store goes down between an upload and its job: the job is put back in the queue
    (not failed), and runs once the store answers again; with every attempt spent, it fails
    and says why."""
    folder = tmp_path / "seaweedfs"
    folder.mkdir()
    ports = free_ports()
    server, url = launch(folder, ports)
    try:
        wait_ready(server, url, folder)
        up = S3Server(url, KEY, SECRET)
        chosen = s3_settings(settings, up, f"coach-{uuid.uuid4().hex[:12]}", tmp_path / "api")
        chosen = Settings(**{**chosen.model_dump(), "job_retry_backoff_s": 2.0,
                             "job_max_attempts": 2})  # fmt: skip
        queue = Queue()
        app = create_app(chosen, dispatcher=queue)
        with TestClient(app) as client:
            headers = coach(client)
            # The reference is made with every job run as it is handed over.
            app.state.dispatcher = InlineDispatcher(chosen)
            reference = ready_reference(client, headers, clips)
            athlete, session = athlete_and_session(client, headers)
            app.state.dispatcher = queue
            trials = []
            for _ in range(2):
                created = upload_trial(client, headers, clips, athlete, reference["id"], session)
                assert created.status_code == 202, created.text
                trials.append(created.json())
            halt(server)
            first, second = (t["job"]["id"] for t in trials)
            assert run_job(first, chosen.values()) == "queued"
            waiting = client.get(f"/v1/jobs/{first}", headers=headers).json()
            assert waiting["state"] == "queued"
            assert "object store" in waiting["error"]
            trial = client.get(f"/v1/trials/{trials[0]['trial']['id']}", headers=headers).json()
            assert trial["status"] == "queued"
            assert sweep(app.state.database, queue, chosen) == 0  # it waits its backoff first
            # The second one finds the store down on both its attempts.
            assert run_job(second, chosen.values()) == "queued"
            assert run_job(second, chosen.values()) == "failed"
            failed = client.get(f"/v1/jobs/{second}", headers=headers).json()
            assert "during each of its 2 attempts" in failed["error"]

            server, url = launch(folder, ports)
            wait_ready(server, url, folder)
            time.sleep(2.0)  # past the backoff, whatever the restart took
            queue.jobs.clear()
            assert sweep(app.state.database, queue, chosen) == 1
            assert [str(j) for j in queue.jobs] == [first]
            assert run_job(first, chosen.values()) == "done"
            done = client.get(f"/v1/jobs/{first}", headers=headers).json()
            assert done["attempts"] == 2
            assert done["error"] is None
            trial = client.get(f"/v1/trials/{trials[0]['trial']['id']}", headers=headers).json()
            assert trial["status"] == "done"
    finally:
        halt(server)
