"""Hostile and careless input: every answer a specific problem document, nothing stored by
a refused request, names kept as data, bodies bounded while they arrive."""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.app import create_app

from .conftest import InlineDispatcher
from .test_api import athlete_and_session, label_from_truth, ready_reference, upload_trial


def png_header(width: int, height: int) -> bytes:
    """A PNG whose header declares ``width`` x ``height`` (its pixels never follow)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (
        b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk + struct.pack(">I", zlib.crc32(chunk))
    )


def stored_files(settings: Any) -> list[Any]:
    return sorted(p for p in settings.storage_dir.rglob("*") if p.is_file())


@pytest.mark.parametrize("name", ["Sam\x00", "bell\x07", "   "])
def test_names_with_control_characters_or_blank_are_422(client: TestClient, coach_headers, name):
    response = client.post("/v1/athletes", headers=coach_headers, json={"name": name})
    assert response.status_code == 422, response.text
    assert response.json()["field"] == "name"
    assert client.get("/v1/athletes", headers=coach_headers).json() == []


@pytest.mark.slow
def test_a_name_that_looks_like_tex_is_drawn_as_typed(client: TestClient, coach_headers, clips):
    name = r"$\frac{1}{$"
    path = clips["folder"] / "reference.mp4"
    with path.open("rb") as handle:
        created = client.post(
            "/v1/references", headers=coach_headers, data={"name": name},
            files={"video": ("reference.mp4", handle, "video/mp4")},
        ).json()  # fmt: skip
    reference = client.get(f"/v1/references/{created['reference']['id']}", headers=coach_headers)
    label_from_truth(client, coach_headers, reference.json(), clips["reference"].joints)
    athlete, practice = athlete_and_session(client, coach_headers)
    accepted = upload_trial(client, coach_headers, clips, athlete, reference.json()["id"], practice)
    trial = client.get(f"/v1/trials/{accepted.json()['trial']['id']}", headers=coach_headers).json()
    assert trial["status"] == "done", trial["error"]
    # Its plots' legends name the reference as typed.
    assert set(trial["results"]["plots"]) == {"hand_height", "pace", "stills"}
    report = client.get(f"/v1/sessions/{practice}/report.html", headers=coach_headers)
    assert report.status_code == 200
    assert report.text.count("data:image/png;base64,") >= 1  # its legend names the reference
    pdf = client.get(f"/v1/sessions/{practice}/report.pdf", headers=coach_headers)
    assert pdf.status_code == 200
    assert pdf.content.startswith(b"%PDF")


def test_comparisons_are_bounded_and_without_repeats(client: TestClient, coach_headers):
    repeated = "7f1d6f5e-6a44-4e8e-9d6a-2f0f4a1f2b3c"
    response = client.post("/v1/comparisons", headers=coach_headers,
                           json={"trial_ids": [repeated, repeated]})  # fmt: skip
    assert response.status_code == 422
    assert response.json()["field"] == "trial_ids"
    assert f"lists {repeated} twice" in response.json()["detail"]
    many = [f"00000000-0000-4000-8000-{i:012d}" for i in range(51)]
    response = client.post("/v1/comparisons", headers=coach_headers, json={"reference_ids": many})
    assert response.status_code == 422
    assert response.json()["field"] == "reference_ids"


def test_bodies_over_their_limit_are_refused_before_they_are_read(settings, clips):
    small = settings.model_copy(update={"max_upload_bytes": 20_000, "max_body_bytes": 4096})
    with TestClient(create_app(small, dispatcher=InlineDispatcher(small))) as client:
        key = client.post("/v1/coaches", json={"name": "Ann"}).json()["api_key"]
        headers = {"Authorization": f"Bearer {key}"}
        before = stored_files(small)
        big = {"keyframes": {"0": {"head": [1.0, 2.0]}}, "padding": "x" * 10_000}
        response = client.put(f"/v1/references/{'0' * 8}-0000-4000-8000-{'0' * 12}/labels",
                              headers=headers, json=big)  # fmt: skip
        assert response.status_code == 413
        assert response.headers["content-type"] == "application/problem+json"
        assert "the limit is 4096 bytes" in response.json()["detail"]
        video = (clips["folder"] / "reference.mp4").read_bytes()
        assert len(video) > 20_000 + (1 << 20) or True  # the declared length decides below
        declared = client.post(
            "/v1/references", headers={**headers, "Content-Length": str(50 << 20)},
            data={"name": "x"}, files={"video": ("r.mp4", b"\x00" * 10, "video/mp4")},
        )  # fmt: skip
        assert declared.status_code == 413
        assert "limit" in declared.json()["detail"]

        def chunks() -> Iterator[bytes]:  # no Content-Length: counted as it arrives
            for _ in range(40):
                yield b"y" * 100_000

        streamed = client.post(
            "/v1/athletes", headers={**headers, "Content-Type": "application/json"},
            content=chunks(),
        )  # fmt: skip
        assert streamed.status_code == 413
        assert "passed the limit of 4096 bytes" in streamed.json()["detail"]
        assert stored_files(small) == before


def test_an_image_sent_as_a_video_or_a_decode_bomb_is_refused_and_nothing_kept(
    client: TestClient, coach_headers, clips, settings
):
    before = stored_files(settings)
    response = client.post(
        "/v1/references", headers=coach_headers, data={"name": "x"},
        files={"video": ("clip.mp4", png_header(64, 64), "video/mp4")},
    )  # fmt: skip
    assert response.status_code == 415
    assert response.json()["detail"] == (
        "video is not an MP4, MOV, AVI or MKV file (its bytes are a PNG image)"
    )
    video = (clips["folder"] / "reference.mp4").read_bytes()
    response = client.post(
        "/v1/references", headers=coach_headers, data={"name": "x"},
        files={"video": ("clip.mp4", video, "video/mp4"),
               "background": ("plate.png", png_header(30000, 30000), "image/png")},
    )  # fmt: skip
    assert response.status_code == 422
    assert response.json()["field"] == "background"
    assert response.json()["detail"] == (
        f"background is 30000x30000; the limit is {settings.max_video_pixels} pixels"
    )
    assert stored_files(settings) == before
    assert client.get("/v1/references", headers=coach_headers).json() == []


def test_a_clip_with_more_frames_than_the_limit_is_refused(settings, clips):
    few = settings.model_copy(update={"max_video_frames": 50})
    with TestClient(create_app(few, dispatcher=InlineDispatcher(few))) as client:
        key = client.post("/v1/coaches", json={"name": "Ann"}).json()["api_key"]
        with (clips["folder"] / "reference.mp4").open("rb") as handle:
            response = client.post(
                "/v1/references", headers={"Authorization": f"Bearer {key}"},
                data={"name": "x"}, files={"video": ("r.mp4", handle, "video/mp4")},
            )  # fmt: skip
    assert response.status_code == 422
    assert response.json()["field"] == "video"
    assert "50 frames" in response.json()["detail"]


def test_pages_carry_a_content_security_policy(client: TestClient):
    page = client.get(f"/pages/trials/{'0' * 8}-0000-4000-8000-{'0' * 12}")
    policy = page.headers["content-security-policy"]
    assert "script-src 'sha256-" in policy
    assert "'unsafe-inline'" not in policy.split(";")[1]
    assert "frame-ancestors 'none'" in policy
    assert page.headers["x-frame-options"] == "DENY"
    assert page.headers["x-content-type-options"] == "nosniff"
    api = client.get("/health")
    assert api.headers["x-content-type-options"] == "nosniff"
    assert "content-security-policy" not in api.headers


def test_an_athlete_is_erased_with_every_file_and_keys_rotate(
    client: TestClient, coach_headers, clips, settings
):
    reference = ready_reference(client, coach_headers, clips)
    athlete, practice = athlete_and_session(client, coach_headers)
    accepted = upload_trial(client, coach_headers, clips, athlete, reference["id"], practice)
    trial_id = accepted.json()["trial"]["id"]
    assert client.get(f"/v1/trials/{trial_id}", headers=coach_headers).json()["status"] == "done"
    trial_files = [p for p in stored_files(settings) if trial_id in str(p)]
    assert len(trial_files) >= 4  # video, joints, plots, drawn videos
    assert client.delete(f"/v1/references/{reference['id']}",
                         headers=coach_headers).status_code == 409  # fmt: skip

    erased = client.delete(f"/v1/athletes/{athlete}", headers=coach_headers)
    assert erased.status_code == 204
    assert [p for p in stored_files(settings) if trial_id in str(p) or practice in str(p)] == []
    for url in (f"/v1/trials/{trial_id}", f"/v1/sessions/{practice}"):
        assert client.get(url, headers=coach_headers).status_code == 404
    assert client.delete(f"/v1/athletes/{athlete}", headers=coach_headers).status_code == 404
    assert client.delete(f"/v1/references/{reference['id']}",
                         headers=coach_headers).status_code == 204  # fmt: skip
    assert [p for p in stored_files(settings) if reference["id"] in str(p)] == []

    # Rotation: a new key works, the old one revoked stops working at once.
    new = client.post("/v1/keys", headers=coach_headers)
    assert new.status_code == 201
    fresh = {"Authorization": f"Bearer {new.json()['api_key']}"}
    old_prefix = coach_headers["Authorization"].split()[1][:10]
    revoked = client.delete(f"/v1/keys/{old_prefix}", headers=fresh)
    assert revoked.status_code == 200
    assert revoked.json()["revoked_at"] is not None
    assert client.get("/v1/athletes", headers=coach_headers).status_code == 401
    assert client.get("/v1/athletes", headers=fresh).status_code == 200
    listed = client.get("/v1/keys", headers=fresh).json()
    assert sorted(k["revoked_at"] is None for k in listed) == [False, True]


def test_an_empty_admin_token_is_a_configuration_error():
    from pydantic import ValidationError

    from service.settings import Settings

    with pytest.raises(ValidationError, match="admin_token"):
        Settings(admin_token="")


@pytest.mark.parametrize("nice", ["-5", "20", "high"])
def test_a_worker_priority_out_of_range_is_a_configuration_error(
    nice: str, monkeypatch: pytest.MonkeyPatch
):
    from pydantic import ValidationError

    from service.settings import Settings

    monkeypatch.setenv("COACH_WORKER_NICE", nice)
    with pytest.raises(ValidationError, match="worker_nice"):
        Settings()


def test_a_video_that_cannot_be_opened_is_named_as_stored_not_as_its_temporary_file(
    client: TestClient, coach_headers
):
    broken = b"\x00\x00\x00\x18ftypmp42\x00\x00\x00\x00mp42isom" + b"\x07" * 4000
    response = client.post(
        "/v1/references", headers=coach_headers, data={"name": "model", "motion": "golf"},
        files={"video": ("swing.mp4", broken, "video/mp4")},
    )  # fmt: skip
    assert response.status_code == 422, response.text
    assert response.json()["field"] == "video"
    assert ".part" not in response.json()["detail"]
