"""Resumable uploads: a video sent in pieces, resumed after a lost connection, used by a trial."""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.models import Coach
from service.orphans import sweep_orphans
from service.settings import Settings
from service.storage import open_storage
from service.uploads import (
    append,
    completed_bytes,
    create_upload,
    delete_upload,
    folder,
    get_upload,
)

from .test_api import athlete_and_session, ready_reference

PIECE = {"content-type": "application/offset+octet-stream"}


def send(client: TestClient, headers: dict[str, str], url: str, offset: int, data: bytes) -> Any:
    return client.patch(
        url, headers={**headers, **PIECE, "Upload-Offset": str(offset)}, content=data
    )


def test_a_trial_uploaded_in_pieces_and_resumed_is_analysed(
    client: TestClient, coach_headers, clips, settings
):
    reference = ready_reference(client, coach_headers, clips)
    athlete_id, session_id = athlete_and_session(client, coach_headers)
    video = (clips["folder"] / "trial.mp4").read_bytes()
    created = client.post(
        "/v1/uploads",
        headers=coach_headers,
        json={"length": len(video), "content_type": "video/mp4"},
    )
    assert created.status_code == 201, created.text
    upload = created.json()
    url = created.headers["Location"]
    assert url.endswith(f"/v1/uploads/{upload['id']}")
    assert upload["offset"] == 0
    assert upload["complete"] is False
    first = len(video) * 2 // 5
    answer = send(client, coach_headers, url, 0, video[:first])
    assert answer.status_code == 200, answer.text
    assert answer.headers["Upload-Offset"] == str(first)
    # The connection was lost before the answer came: the client sends the same piece again,
    # at the offset it last knew, and is told where the upload stands.
    again = send(client, coach_headers, url, 0, video[:first])
    assert again.status_code == 409
    assert again.json()["field"] == "Upload-Offset"
    assert f"send from offset {first}" in again.json()["detail"]
    # It asks, and goes on from there.
    head = client.head(url, headers=coach_headers)
    assert head.status_code == 200
    assert head.headers["Upload-Offset"] == str(first)
    assert client.get(url, headers=coach_headers).json()["offset"] == first
    # Not complete yet: no trial can use it.
    early = client.post(
        "/v1/trials", headers=coach_headers,
        data={"athlete_id": athlete_id, "reference_id": reference["id"], "upload_id": upload["id"]},
    )  # fmt: skip
    assert early.status_code == 409
    assert early.json()["field"] == "upload_id"
    middle = (first + len(video)) // 2
    assert send(client, coach_headers, url, first, video[first:middle]).status_code == 200
    done = send(client, coach_headers, url, middle, video[middle:])
    assert done.json()["complete"] is True
    form = {"athlete_id": athlete_id, "reference_id": reference["id"],
            "session_id": session_id, "upload_id": upload["id"]}  # fmt: skip
    keyed = {**coach_headers, "Idempotency-Key": "swing-7"}
    trial = client.post("/v1/trials", headers=keyed, data=form)
    assert trial.status_code == 202, trial.text
    trial_id = trial.json()["trial"]["id"]
    # The answer was lost: the same request again, though the upload is used up by now, gives
    # the first trial back; the key with another upload is refused.
    replay = client.post("/v1/trials", headers=keyed, data=form)
    assert replay.status_code == 202, replay.text  # the first answer again
    assert replay.headers["Idempotent-Replayed"] == "true"
    assert replay.json()["trial"]["id"] == trial_id
    assert replay.json()["job"]["id"] == trial.json()["job"]["id"]
    other = client.post("/v1/trials", headers=keyed, data={**form, "upload_id": athlete_id})
    assert other.status_code == 422
    assert other.json()["field"] == "Idempotency-Key"
    # Without a key, a used-up upload is simply gone.
    gone = client.post("/v1/trials", headers=coach_headers, data=form)
    assert gone.status_code == 404
    assert gone.json()["field"] == "upload_id"
    stored = list(settings.storage_dir.glob(f"coaches/*/trials/{trial_id}/video.mp4"))
    assert [p.read_bytes() == video for p in stored] == [True]
    result = client.get(f"/v1/trials/{trial_id}", headers=coach_headers).json()
    assert result["status"] == "done", result
    assert result["results"]["assessment"]["tempo"]["ratio"] > 1
    # Used up.
    assert client.get(url, headers=coach_headers).status_code == 404


def test_bytes_that_arrived_before_a_connection_dropped_are_kept(settings: Settings):
    storage = open_storage(settings)
    coach = Coach(id=uuid.uuid4(), name="Ann")
    upload = create_upload(storage, settings, coach, 30, "video/mp4")

    def cut_off() -> Iterator[bytes]:
        yield b"x" * 12
        raise ConnectionResetError("the phone lost its signal")

    with pytest.raises(ConnectionResetError):
        append(storage, settings, coach, upload.id, 0, cut_off())
    assert get_upload(storage, settings, coach, upload.id).offset == 12
    assert append(storage, settings, coach, upload.id, 12, [b"y" * 18]).complete


def test_an_upload_begun_as_one_data_file_goes_on_in_pieces(settings: Settings):
    storage = open_storage(settings)
    coach = Coach(id=uuid.uuid4(), name="Ann")
    upload = create_upload(storage, settings, coach, 10, "video/mp4")
    # Its first bytes as uploads kept them before pieces were kept apart.
    storage.local(f"{folder(coach.id, upload.id)}/data").write_bytes(b"head")
    assert get_upload(storage, settings, coach, upload.id).offset == 4
    assert append(storage, settings, coach, upload.id, 4, [b"tail.."]).complete
    chunks, _ = completed_bytes(storage, settings, coach, upload.id)
    assert b"".join(chunks) == b"headtail.."


def test_uploads_refuse_what_does_not_fit_and_name_the_field(
    client: TestClient, coach_headers, settings
):
    too_long = client.post(
        "/v1/uploads", headers=coach_headers, json={"length": settings.max_upload_bytes + 1}
    )
    assert too_long.status_code == 413
    assert too_long.json()["field"] == "length"
    not_video = client.post(
        "/v1/uploads", headers=coach_headers, json={"length": 10, "content_type": "image/png"}
    )
    assert not_video.status_code == 415
    assert not_video.json()["field"] == "content_type"
    created = client.post("/v1/uploads", headers=coach_headers, json={"length": 10})
    url = created.headers["Location"]
    # A piece past the declared length is refused whole: nothing of it is kept.
    over = send(client, coach_headers, url, 0, b"z" * 11)
    assert over.status_code == 422
    assert client.get(url, headers=coach_headers).json()["offset"] == 0
    wrong_type = client.patch(
        url, headers={**coach_headers, "Upload-Offset": "0", "content-type": "video/mp4"},
        content=b"abc",
    )  # fmt: skip
    assert wrong_type.status_code == 415
    no_offset = client.patch(url, headers={**coach_headers, **PIECE}, content=b"abc")
    assert no_offset.status_code == 422
    # Another coach sees no such upload.
    other = client.post("/v1/coaches", json={"name": "Bo"}).json()["api_key"]
    assert client.get(url, headers={"Authorization": f"Bearer {other}"}).status_code == 404
    # A trial names its video one way only.
    both = client.post(
        "/v1/trials", headers=coach_headers,
        data={"athlete_id": created.json()["id"], "reference_id": created.json()["id"],
              "upload_id": created.json()["id"]},
        files={"video": ("t.mp4", b"....", "video/mp4")},
    )  # fmt: skip
    assert both.status_code == 422
    assert both.json()["field"] == "video"
    assert client.delete(url, headers=coach_headers).status_code == 204
    assert client.get(url, headers=coach_headers).status_code == 404


def test_uploads_left_unused_are_swept_once_they_expire(
    client: TestClient, coach_headers, settings
):
    created = client.post("/v1/uploads", headers=coach_headers, json={"length": 10})
    storage = client.app.state.storage  # type: ignore[attr-defined]
    database = client.app.state.database  # type: ignore[attr-defined]
    (folder,) = Path(storage.root).glob(f"coaches/*/uploads/{created.json()['id']}")
    day = settings.upload_expiry_s
    assert sweep_orphans(database, storage, 3600, day) == []
    old = time.time() - day - 60
    for path in [folder, *folder.iterdir()]:
        os.utime(path, (old, old))
    removed = sweep_orphans(database, storage, 3600, day)
    assert removed == [str(folder.relative_to(storage.root))]
    assert not folder.exists()


def test_a_coach_holds_a_bounded_number_of_open_uploads(settings: Settings):
    import json

    from service.errors import Conflict

    bounded = settings.model_copy(update={"max_open_uploads": 3})
    storage = open_storage(bounded)
    coach, other = Coach(id=uuid.uuid4(), name="Ann"), Coach(id=uuid.uuid4(), name="Bo")
    held = [create_upload(storage, bounded, coach, 10, "video/mp4") for _ in range(3)]
    with pytest.raises(Conflict, match="3 uploads are open") as refused:
        create_upload(storage, bounded, coach, 10, "video/mp4")
    assert refused.value.field == "length"
    # Each coach has its own.
    create_upload(storage, bounded, other, 10, "video/mp4")
    # A deleted upload frees its place; so does one past its expiry, before the sweep comes.
    delete_upload(storage, bounded, coach, held[0].id)
    create_upload(storage, bounded, coach, 10, "video/mp4")
    meta = storage.local(f"{folder(coach.id, held[1].id)}/upload.json")
    old = json.loads(meta.read_text())
    old["created_at"] = "2020-01-01T00:00:00+00:00"
    meta.write_text(json.dumps(old))
    create_upload(storage, bounded, coach, 10, "video/mp4")
    with pytest.raises(Conflict):
        create_upload(storage, bounded, coach, 10, "video/mp4")


def test_the_open_upload_limit_is_a_problem_document(client: TestClient, coach_headers, settings):
    for _ in range(settings.max_open_uploads):
        assert client.post("/v1/uploads", headers=coach_headers, json={"length": 10}).is_success
    refused = client.post("/v1/uploads", headers=coach_headers, json={"length": 10})
    assert refused.status_code == 409
    assert refused.headers["content-type"].startswith("application/problem+json")
    assert refused.json()["field"] == "length"
    assert "COACH_MAX_OPEN_UPLOADS" in refused.json()["detail"]
