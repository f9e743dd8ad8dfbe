from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from coach_core.skeleton import JOINT_NAMES
from coach_core.video import iter_frames

from ..conftest import pck, write_mp4


def upload_reference(
    client: TestClient, headers: dict[str, str], clips: dict[str, Any]
) -> dict[str, Any]:
    path: Path = clips["folder"] / "reference.mp4"
    with path.open("rb") as handle:
        response = client.post(
            "/v1/references", headers=headers, data={"name": "model swing", "motion": "golf"},
            files={"video": ("reference.mp4", handle, "video/mp4")},
        )  # fmt: skip
    assert response.status_code == 202, response.text
    return response.json()


def label_from_truth(
    client: TestClient, headers: dict[str, str], reference: dict[str, Any], truth: np.ndarray
) -> dict[str, Any]:
    labels = {
        str(k["frame"]): {
            n: [float(v) for v in truth[k["frame"]][i]] for i, n in enumerate(JOINT_NAMES)
        }
        for k in reference["keyframes"]
    }
    response = client.put(
        f"/v1/references/{reference['id']}/labels", headers=headers, json={"keyframes": labels}
    )
    assert response.status_code == 202, response.text
    return response.json()


def ready_reference(
    client: TestClient, headers: dict[str, str], clips: dict[str, Any]
) -> dict[str, Any]:
    created = upload_reference(client, headers, clips)
    reference = client.get(f"/v1/references/{created['reference']['id']}", headers=headers).json()
    assert reference["status"] == "labelling", reference
    labelled = label_from_truth(client, headers, reference, clips["reference"].joints)
    reference = client.get(f"/v1/references/{labelled['reference']['id']}", headers=headers).json()
    assert reference["status"] == "ready", reference
    return reference


def athlete_and_session(client: TestClient, headers: dict[str, str]) -> tuple[str, str]:
    athlete = client.post("/v1/athletes", headers=headers, json={"name": "Sam"}).json()
    practice = client.post(
        "/v1/sessions", headers=headers, json={"athlete_id": athlete["id"], "name": "range"}
    )
    assert practice.status_code == 201, practice.text
    return athlete["id"], practice.json()["id"]


def upload_trial(
    client, headers, clips, athlete_id, reference_id, session_id=None, key=None, path=None
):  # type: ignore[no-untyped-def]
    path = path or clips["folder"] / "trial.mp4"
    extra = {"Idempotency-Key": key} if key else {}
    data = {"athlete_id": athlete_id, "reference_id": reference_id}
    if session_id:
        data["session_id"] = session_id
    with path.open("rb") as handle:
        return client.post(
            "/v1/trials", headers={**headers, **extra}, data=data,
            files={"video": ("trial.mp4", handle, "video/mp4")},
        )  # fmt: skip


def test_reference_and_trial_workflow_end_to_end(client: TestClient, coach_headers, clips):
    reference = ready_reference(client, coach_headers, clips)
    thumb = client.get(reference["keyframes"][0]["thumbnail_url"], headers=coach_headers)
    assert thumb.status_code == 200
    assert thumb.headers["content-type"] == "image/png"
    athlete_id, session_id = athlete_and_session(client, coach_headers)
    response = upload_trial(client, coach_headers, clips, athlete_id, reference["id"], session_id)
    assert response.status_code == 202, response.text
    accepted = response.json()
    job = client.get(accepted["job"]["url"], headers=coach_headers).json()
    assert job["state"] == "done"
    assert job["progress_done"] == job["progress_total"] > 0
    trial = client.get(f"/v1/trials/{accepted['trial']['id']}", headers=coach_headers).json()
    assert trial["status"] == "done", trial
    results = trial["results"]
    assert results["tracking"]["frames"] == clips["trial"].joints.shape[0]
    events = results["assessment"]["events"]["seconds"]
    for name in ("top", "impact"):
        # Small clip, background estimated: the engine's timing is measured in bench/.
        assert abs(events[name] - clips["trial"].events[name]) < 4.0 / 30
    # The frame shown as each event is the one nearest its sub-frame time.
    marked = results["assessment"]["events"]
    for name, frame in marked["frames"].items():
        assert marked["shown"][name] == pytest.approx(frame, abs=0.5)
    assert results["assessment"]["similarity"]["ranking"][0]["reference"] == reference["id"]
    joints = client.get(f"/v1/trials/{trial['id']}/joints", headers=coach_headers).json()
    assert np.asarray(joints["joints"]).shape == clips["trial"].joints.shape
    # The plots, and the stills of trial and reference at address, top and impact.
    assert sorted(results["plots"]) == ["hand_height", "pace", "stills"]
    for name in results["plots"]:
        image = client.get(f"/v1/trials/{trial['id']}/plots/{name}.png", headers=coach_headers)
        assert image.status_code == 200
        assert image.content[:4] == b"\x89PNG"
    assert (
        client.get(f"/v1/trials/{trial['id']}/plots/other.png", headers=coach_headers).status_code
        == 404
    )
    for pose in ("top", "motion"):
        similar = client.get(
            f"/v1/trials/{trial['id']}/similar", headers=coach_headers, params={"pose": pose}
        )
        assert similar.status_code == 200, similar.text
        body = similar.json()
        assert body["searched"] == 1
        assert body["rank"] == 1
        assert body["references"][0]["reference_id"] == reference["id"]
        assert 0.0 <= body["references"][0]["distance"] < 0.05


def test_tracked_joints_match_the_truth(client: TestClient, coach_headers, clips, settings):
    import json

    reference = ready_reference(client, coach_headers, clips)
    athlete_id, _ = athlete_and_session(client, coach_headers)
    accepted = upload_trial(client, coach_headers, clips, athlete_id, reference["id"]).json()
    from service.db import Database
    from service.models import Trial

    database = Database(settings.database_url)
    with database.session_scope() as session:
        key = session.get(Trial, __import__("uuid").UUID(accepted["trial"]["id"])).joints_key
    database.engine.dispose()
    joints = np.asarray(json.loads((settings.storage_dir / key).read_text())["joints"])
    assert pck(joints, clips["trial"].joints, 0.2) >= 0.9


def test_idempotency_key_replays_the_first_response_and_is_bound_to_its_request(
    client: TestClient, coach_headers, clips, settings
):
    from concurrent.futures import ThreadPoolExecutor

    reference = ready_reference(client, coach_headers, clips)
    athlete_id, practice = athlete_and_session(client, coach_headers)

    def send(_: int) -> Any:
        return upload_trial(client, coach_headers, clips, athlete_id, reference["id"], key="k-1")

    with ThreadPoolExecutor(6) as pool:  # at once, one key
        responses = list(pool.map(send, range(6)))
    assert [r.status_code for r in responses] == [202] * 6, [r.text for r in responses]
    replayed = [r.headers.get("idempotent-replayed") == "true" for r in responses]
    assert replayed.count(False) == 1
    assert len({r.json()["trial"]["id"] for r in responses}) == 1
    assert len({r.json()["job"]["id"] for r in responses}) == 1  # the replay names the job too
    import sqlalchemy as sa

    engine = sa.create_engine(settings.database_url)
    with engine.connect() as connection:
        assert connection.execute(sa.text("select count(*) from trial")).scalar_one() == 1
    engine.dispose()
    # The same key with another request: refused, and the first trial stays as it was.
    other = upload_trial(client, coach_headers, clips, athlete_id, reference["id"],
                         session_id=practice, key="k-1")  # fmt: skip
    assert other.status_code == 422
    assert other.json()["field"] == "Idempotency-Key"
    first = responses[replayed.index(False)].json()["trial"]
    assert (
        client.get(f"/v1/trials/{first['id']}", headers=coach_headers).json()["session_id"] is None
    )
    stored = [
        p for p in (settings.storage_dir / "coaches").rglob("video.mp4") if "trials" in str(p)
    ]
    assert len(stored) == 1


def test_another_coach_sees_404_for_foreign_ids(client: TestClient, coach_headers, clips):
    reference = ready_reference(client, coach_headers, clips)
    other = client.post("/v1/coaches", json={"name": "Bob"}).json()["api_key"]
    response = client.get(
        f"/v1/references/{reference['id']}", headers={"Authorization": f"Bearer {other}"}
    )
    assert response.status_code == 404
    body = response.json()
    assert body["status"] == 404
    assert body["field"] == "reference_id"
    assert response.headers["content-type"].startswith("application/problem+json")


def test_missing_or_wrong_key_is_401(client: TestClient):
    assert client.get("/v1/athletes").status_code == 401
    response = client.get("/v1/athletes", headers={"Authorization": "Bearer vc_nope"})
    assert response.status_code == 401
    assert response.json()["title"] == "Missing or unknown API key"


def test_bad_uploads_get_problems_and_leave_nothing(
    client: TestClient, coach_headers, clips, settings
):
    storage = settings.storage_dir
    before = sorted(p for p in storage.rglob("*") if p.is_file())
    cases = [
        (b"these are not frames", "video/mp4", 415, "/problems/unsupported-media-type"),
        (b"hello", "text/plain", 415, "/problems/unsupported-media-type"),
        (
            (clips["folder"] / "reference.mp4").read_bytes()[:3000],
            "video/mp4",
            422,
            "/problems/bad-video",
        ),
    ]
    for content, kind, status, problem in cases:
        response = client.post(
            "/v1/references", headers=coach_headers, data={"name": "x"},
            files={"video": ("clip.mp4", content, kind)},
        )  # fmt: skip
        assert response.status_code == status, response.text
        assert response.json()["type"] == problem
        assert response.json()["field"] == "video"
    assert sorted(p for p in storage.rglob("*") if p.is_file()) == before
    assert client.get("/v1/references", headers=coach_headers).json() == []


def test_trial_against_a_reference_that_is_not_ready_is_409(
    client: TestClient, coach_headers, clips
):
    created = upload_reference(client, coach_headers, clips)
    athlete_id, _ = athlete_and_session(client, coach_headers)
    response = upload_trial(client, coach_headers, clips, athlete_id, created["reference"]["id"])
    assert response.status_code == 409
    assert response.json()["field"] == "reference_id"


def test_labels_with_unknown_joints_or_outside_points_are_422(
    client: TestClient, coach_headers, clips
):
    created = upload_reference(client, coach_headers, clips)
    reference_id = created["reference"]["id"]
    frame = str(
        client.get(f"/v1/references/{reference_id}", headers=coach_headers).json()["keyframes"][0][
            "frame"
        ]
    )
    for joints, field in (
        ({"nose": [1, 1]}, f"keyframes.{frame}.nose"),
        ({"head": [999, 5]}, f"keyframes.{frame}.head"),
    ):
        response = client.put(
            f"/v1/references/{reference_id}/labels",
            headers=coach_headers,
            json={"keyframes": {frame: joints}},
        )
        assert response.status_code == 422, response.text
        assert response.json()["field"] == field
    # Nothing was stored: the reference still waits for labels.
    assert (
        client.get(f"/v1/references/{reference_id}", headers=coach_headers).json()["status"]
        == "labelling"
    )


def test_validation_errors_are_problem_documents(client: TestClient, coach_headers):
    response = client.post("/v1/athletes", headers=coach_headers, json={"name": ""})
    assert response.status_code == 422
    assert response.json()["field"] == "name"
    response = client.post(
        "/v1/sessions", headers=coach_headers, json={"athlete_id": "not-a-uuid", "name": "x"}
    )
    assert response.status_code == 422
    assert response.json()["field"] == "athlete_id"


@pytest.mark.slow
def test_reanalyse_against_another_reference_and_compare(
    client: TestClient, coach_headers, clips, tmp_path
):
    import cv2

    first = ready_reference(client, coach_headers, clips)
    # A second reference of the same swing, uploaded with its background plate.
    plate = tmp_path / "plate.png"
    cv2.imwrite(str(plate), clips["reference"].background)
    with (clips["folder"] / "reference.mp4").open("rb") as video, plate.open("rb") as image:
        response = client.post(
            "/v1/references", headers=coach_headers, data={"name": "with plate"},
            files={"video": ("r.mp4", video, "video/mp4"), "background": ("p.png", image, "image/png")},
        )  # fmt: skip
    assert response.status_code == 202, response.text
    second = client.get(
        f"/v1/references/{response.json()['reference']['id']}", headers=coach_headers
    ).json()
    label_from_truth(client, coach_headers, second, clips["reference"].joints)
    athlete_id, _ = athlete_and_session(client, coach_headers)
    trial = upload_trial(client, coach_headers, clips, athlete_id, first["id"]).json()["trial"]
    again = client.post(
        f"/v1/trials/{trial['id']}/reanalyse",
        headers=coach_headers,
        json={"reference_id": second["id"]},
    )
    assert again.status_code == 202, again.text
    done = client.get(f"/v1/trials/{trial['id']}", headers=coach_headers).json()
    assert done["status"] == "done"
    assert done["reference_id"] == second["id"]
    assert done["results"]["assessment"]["pace"]["reference"] == second["id"]

    comparison = client.post("/v1/comparisons", headers=coach_headers, json={
        "trial_ids": [trial["id"]], "reference_ids": [first["id"], second["id"]], "pose": "top",
    })  # fmt: skip
    assert comparison.status_code == 200, comparison.text
    body = comparison.json()
    matrix = np.asarray(body["dissimilarity"])
    assert matrix.shape == (3, 3)
    assert np.allclose(matrix, matrix.T)
    assert np.all(np.diag(matrix) == 0)
    assert np.asarray(body["mds"]).shape == (3, 2)
    assert 0.0 <= body["rank_inconsistency"] <= 1.0
    too_few = client.post(
        "/v1/comparisons", headers=coach_headers, json={"trial_ids": [trial["id"]]}
    )
    assert too_few.status_code == 422
    assert too_few.json()["field"] == "trial_ids"


@pytest.mark.slow
def test_session_report_json_and_html_agree(client: TestClient, coach_headers, clips, settings):
    reference = ready_reference(client, coach_headers, clips)
    athlete_id, session_id = athlete_and_session(client, coach_headers)
    for kind in ("report", "report.pdf"):  # nothing analysed yet: said, not an empty report
        early = client.get(f"/v1/sessions/{session_id}/{kind}", headers=coach_headers)
        assert early.status_code == 409, kind
        assert early.json()["field"] == "session_id", kind
    for key in ("a", "b"):
        response = upload_trial(
            client, coach_headers, clips, athlete_id, reference["id"], session_id, key=key
        )
        assert response.status_code == 202
    report = client.get(f"/v1/sessions/{session_id}/report", headers=coach_headers)
    assert report.status_code == 200, report.text
    body = report.json()
    assert len(body["trials"]) == 2
    assert body["pending"] == []
    ratios = [t["tempo"]["ratio"] for t in body["trials"]]
    assert body["consistency"]["tempo_ratio"]["mean"] == pytest.approx(np.mean(ratios))
    assert body["most_like_reference"]["trial_id"] in {t["trial_id"] for t in body["trials"]}
    for trial in body["trials"]:  # the distance on the coach's 0-100 scale
        assert trial["likeness_to_reference"] == pytest.approx(
            100 * (1 - np.sqrt(trial["distance_to_reference"])), abs=0.05
        )
    most, least = body["most_like_reference"], body["least_like_reference"]
    assert most["likeness"] >= least["likeness"]
    assert len(body["mds_backswing_tops"]["coordinates"]) == 3  # two trials and the reference
    # Written by itself once the session's last trial was analysed.
    stored = list(settings.storage_dir.glob(f"coaches/*/sessions/{session_id}/report.json"))
    assert len(stored) == 1
    import json as json_module

    assert json_module.loads(stored[0].read_text())["trials"] == body["trials"]
    # That stored report is what is served while it is current.
    marked = json_module.loads(stored[0].read_text())
    marked["session"]["name"] = "as written by the worker"
    stored[0].write_text(json_module.dumps(marked))
    served = client.get(f"/v1/sessions/{session_id}/report", headers=coach_headers).json()
    assert served["session"]["name"] == "as written by the worker"
    assert (stored[0].parent / "report.pdf").read_bytes().startswith(b"%PDF")
    page = client.get(f"/v1/sessions/{session_id}/report.html", headers=coach_headers)
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    text = page.text
    for trial in body["trials"]:
        assert f'data-trial="{trial["trial_id"]}"' in text
        cell = f'<td data-field="tempo_ratio" data-label="tempo">{trial["tempo"]["ratio"]:.2f}</td>'
        assert cell in text
    assert text.count("data:image/png;base64,") == 2
    assert f"(likeness {most['likeness']:.0f} of 100)" in text
    assert "Likeness is out of 100" in text
    # And as a PDF: the table page, the pace curves, the map of tops; its pages rendered to
    # pictures (test-artifacts/session_report_page_N.png) that are not blank.
    import pypdfium2

    pdf = client.get(f"/v1/sessions/{session_id}/report.pdf", headers=coach_headers)
    assert pdf.status_code == 200
    assert pdf.headers["content-type"] == "application/pdf"
    document = pypdfium2.PdfDocument(pdf.content)
    assert len(document) == 3
    words = document[0].get_textpage().get_text_range()
    assert "Sam: range" in words
    assert "2 analysed trials" in words
    for trial in body["trials"]:
        assert f"{trial['tempo']['ratio']:.2f}" in words
    spread = body["consistency"]["tempo_ratio"]["std"]
    assert f"standard deviation {spread:.2f}" in words
    artifacts = Path(__file__).resolve().parents[2] / "test-artifacts"
    artifacts.mkdir(exist_ok=True)
    for k in range(len(document)):
        picture = document[k].render(scale=1.5).to_pil().convert("L")
        picture.save(artifacts / f"session_report_page_{k + 1}.png")
        ink = np.asarray(picture) < 128
        assert 0.005 < ink.mean() < 0.5, k
    # A trial removed since: the stored report no longer holds, and is computed afresh.
    gone = body["trials"][0]["trial_id"]
    assert client.delete(f"/v1/trials/{gone}", headers=coach_headers).status_code == 204
    fresh = client.get(f"/v1/sessions/{session_id}/report", headers=coach_headers).json()
    assert fresh["session"]["name"] == "range"
    assert [t["trial_id"] for t in fresh["trials"]] == [body["trials"][1]["trial_id"]]
    again = client.get(f"/v1/sessions/{session_id}/report.pdf", headers=coach_headers)
    words = pypdfium2.PdfDocument(again.content)[0].get_textpage().get_text_range()
    assert "1 analysed trial" in words
    assert "1 analysed trials" not in words


@pytest.mark.slow
def test_a_trial_whose_header_overstates_its_frames_is_analysed_with_a_warning(
    client: TestClient, coach_headers, clips, tmp_path
):
    reference = ready_reference(client, coach_headers, clips)
    athlete_id, _ = athlete_and_session(client, coach_headers)
    frames = list(iter_frames(clips["folder"] / "trial.mp4"))
    frames += [frames[-1]] * 40  # a longer held finish, then the file's tail cut off
    whole = tmp_path / "whole.mp4"
    write_mp4(whole, frames, [i / 30.0 for i in range(len(frames))])
    data = whole.read_bytes()
    cut = clips["folder"].parent / "cut_trial.mp4"
    cut.write_bytes(data[: int(len(data) * 0.93)])
    response = upload_trial(client, coach_headers, clips, athlete_id, reference["id"], path=cut)
    assert response.status_code == 202, response.text
    trial = client.get(f"/v1/trials/{response.json()['trial']['id']}", headers=coach_headers).json()
    assert trial["status"] == "done", trial
    results = trial["results"]
    assert any(f"declares {len(frames)} frames" in w for w in results["warnings"])
    assert results["tracking"]["frames"] < len(frames)
    assert results["assessment"]["swings"][0]["analysed"] is True


def test_a_trial_without_a_swing_says_so_instead_of_giving_numbers(
    client: TestClient, coach_headers, clips, tmp_path
):
    reference = ready_reference(client, coach_headers, clips)
    athlete_id, _ = athlete_and_session(client, coach_headers)
    first = next(iter_frames(clips["folder"] / "trial.mp4"))
    still = tmp_path / "still.mp4"
    write_mp4(still, [first] * 45, [i / 30.0 for i in range(45)])
    response = upload_trial(client, coach_headers, clips, athlete_id, reference["id"], path=still)
    assert response.status_code == 202, response.text
    trial = client.get(f"/v1/trials/{response.json()['trial']['id']}", headers=coach_headers).json()
    assert trial["status"] == "done", trial.get("error")
    assert trial["results"]["assessment"] is None
    assert "no full swing in this clip" in trial["results"]["assessment_error"]


def test_labels_are_proposed_confirmed_and_key_frames_added_or_removed(
    client: TestClient, coach_headers, clips
):
    headers = coach_headers
    path: Path = clips["folder"] / "reference.mp4"
    with path.open("rb") as handle:
        quick = client.post(
            "/v1/references", headers=headers, data={"name": "quick", "keyframes": "6"},
            files={"video": ("reference.mp4", handle, "video/mp4")},
        ).json()  # fmt: skip
    quick = client.get(f"/v1/references/{quick['reference']['id']}", headers=headers).json()
    assert quick["keyframe_budget"] == 6
    assert len(quick["keyframes"]) == 6
    created = upload_reference(client, headers, clips)
    url = f"/v1/references/{created['reference']['id']}"
    reference = client.get(url, headers=headers).json()
    assert reference["keyframe_budget"] is None
    frames = [k["frame"] for k in reference["keyframes"]]
    truth = clips["reference"].joints
    # Nothing labelled: no proposal yet, the key frames in time order.
    nothing = client.get(f"{url}/proposals", headers=headers).json()
    assert nothing == {"order": frames, "keyframes": {}}
    # A frame labelled with every joint hidden gives nothing to propose from: still no proposal.
    hidden = {"keyframes": {str(frames[0]): dict.fromkeys(JOINT_NAMES)}}
    client.put(f"{url}/labels", headers=headers, json=hidden)
    response = client.get(f"{url}/proposals", headers=headers)
    assert response.status_code == 200, response.text
    assert response.json()["keyframes"] == {}
    first = {n: [float(v) for v in truth[frames[0]][i]] for i, n in enumerate(JOINT_NAMES)}
    client.put(f"{url}/labels", headers=headers, json={"keyframes": {str(frames[0]): first}})
    proposals = client.get(f"{url}/proposals", headers=headers).json()
    assert sorted(int(f) for f in proposals["keyframes"]) == frames[1:]
    assert proposals["order"][0] == frames[1]
    second = proposals["keyframes"][str(frames[1])]
    assert second["origin"] == "this"
    assert second["source"] == frames[0]
    points = np.array([[second["joints"][n]["x"], second["joints"][n]["y"]] for n in JOINT_NAMES])
    torso = np.linalg.norm(truth[frames[1], 1] - truth[frames[1], 8])
    # The next key frame in time, proposed from the first: most points need no correction.
    close = np.linalg.norm(points - truth[frames[1]], axis=1) < 0.1 * torso
    assert close.sum() >= 10, close
    # The reference keeps its clip's frames: points are followed there by optical flow.
    assert any(point["carried"] for point in second["joints"].values())
    # A key frame added anywhere, with its thumbnail; one removed with its labels.
    new = next(f for f in range(frames[0] + 1, len(truth)) if f not in frames)
    added = client.post(f"{url}/keyframes", headers=headers, json={"frame": new})
    assert added.status_code == 201, added.text
    assert new in [k["frame"] for k in added.json()["keyframes"]]
    assert client.get(f"{url}/keyframes/{new}/thumbnail", headers=headers).status_code == 200
    assert str(new) in client.get(f"{url}/proposals", headers=headers).json()["keyframes"]
    removed = client.delete(f"{url}/keyframes/{frames[0]}", headers=headers)
    assert removed.status_code == 200, removed.text
    after = removed.json()["reference"]
    assert frames[0] not in [k["frame"] for k in after["keyframes"]]
    assert str(frames[0]) not in after["labels"]["keyframes"]
    assert after["status"] == "labelling"
    # Bad requests name the field; nothing stored is lost.
    outside = client.post(f"{url}/keyframes", headers=headers, json={"frame": 10_000})
    assert outside.status_code == 422
    assert outside.json()["field"] == "frame"
    assert "not in the clip" in outside.json()["detail"]
    missing = client.delete(f"{url}/keyframes/{frames[0]}", headers=headers)
    assert missing.status_code == 404
    assert missing.json()["field"] == "frame"
    with path.open("rb") as handle:
        zero = client.post(
            "/v1/references", headers=headers, data={"name": "none", "keyframes": "0"},
            files={"video": ("reference.mp4", handle, "video/mp4")},
        )  # fmt: skip
    assert zero.status_code == 422
    assert "keyframes" in zero.json()["field"]
    assert len(client.get(url, headers=headers).json()["keyframes"]) == len(frames)  # +1 -1


def test_labels_patched_a_frame_at_a_time_keep_the_others(client: TestClient, coach_headers, clips):
    headers = coach_headers
    created = upload_reference(client, headers, clips)
    url = f"/v1/references/{created['reference']['id']}"
    frames = [k["frame"] for k in client.get(url, headers=headers).json()["keyframes"]]
    truth = clips["reference"].joints

    def joints(frame: int) -> dict[str, list[float]]:
        return {n: [float(v) for v in truth[frame][i]] for i, n in enumerate(JOINT_NAMES)}

    client.put(f"{url}/labels", headers=headers,
               json={"keyframes": {str(frames[0]): joints(frames[0])}, "events": {"top": 30}})  # fmt: skip
    patched = client.patch(
        f"{url}/labels", headers=headers,
        json={"keyframes": {str(frames[1]): joints(frames[1])}, "events": {"impact": 40}},
    )  # fmt: skip
    assert patched.status_code == 202, patched.text
    body = patched.json()
    assert body["job"] is None
    assert sorted(body["reference"]["labels"]["keyframes"]) == sorted(
        [str(frames[0]), str(frames[1])]
    )
    assert body["reference"]["status"] == "labelling"
    # A frame patched again is replaced whole: here with its head hidden.
    hidden_head = {**joints(frames[1]), "head": None}
    again = client.patch(f"{url}/labels", headers=headers,
                         json={"keyframes": {str(frames[1]): hidden_head}}).json()  # fmt: skip
    assert again["reference"]["labels"]["keyframes"][str(frames[1])]["head"] is None
    assert str(frames[0]) in again["reference"]["labels"]["keyframes"]
    # Null unlabels a frame and removes an event; an event alone can be patched.
    cleared = client.patch(f"{url}/labels", headers=headers,
                           json={"keyframes": {str(frames[1]): None}, "events": {"top": None}})  # fmt: skip
    assert cleared.status_code == 202, cleared.text
    assert list(cleared.json()["reference"]["labels"]["keyframes"]) == [str(frames[0])]
    assert cleared.json()["reference"]["events"] == {"impact": 40.0}
    restored = client.patch(f"{url}/labels", headers=headers,
                            json={"keyframes": {str(frames[1]): hidden_head}})  # fmt: skip
    assert restored.status_code == 202, restored.text
    top = client.patch(f"{url}/labels", headers=headers, json={"events": {"top": 30}})
    assert top.json()["reference"]["events"] == {"top": 30.0, "impact": 40.0}
    # A bad frame in a patch is refused, naming it; what was stored stays.
    bad = client.patch(f"{url}/labels", headers=headers,
                       json={"keyframes": {str(frames[2]): {"elbow": [1.0, 2.0]}}})  # fmt: skip
    assert bad.status_code == 422
    assert "elbow" in bad.json()["detail"]
    # A frame that is not a key frame is refused, to set or to remove; "012" is frame 12.
    not_key = next(f for f in range(1000) if f not in frames)
    for value in (None, joints(frames[0])):
        refused = client.patch(f"{url}/labels", headers=headers,
                               json={"keyframes": {str(not_key): value}})  # fmt: skip
        assert refused.status_code == 422, refused.text
        assert refused.json()["field"] == f"keyframes.{not_key}"
        assert "not a key frame" in refused.json()["detail"]
    padded = client.patch(f"{url}/labels", headers=headers,
                          json={"keyframes": {f"0{frames[0]}": joints(frames[0])}})  # fmt: skip
    assert padded.status_code == 202, padded.text
    kept = client.get(url, headers=headers).json()
    assert sorted(kept["labels"]["keyframes"]) == sorted([str(frames[0]), str(frames[1])])
    # The last frames patched in: the reference is tracked, with both events kept.
    rest = {str(f): joints(f) for f in frames[2:]}
    done = client.patch(f"{url}/labels", headers=headers, json={"keyframes": rest})
    assert done.status_code == 202, done.text
    assert done.json()["job"] is not None
    ready = client.get(url, headers=headers).json()
    assert ready["status"] == "ready", ready
    assert ready["events"] == {"top": 30.0, "impact": 40.0}


def test_two_frames_patched_at_once_are_both_kept(
    client: TestClient, coach_headers, clips, monkeypatch
):
    from service import services

    created = upload_reference(client, coach_headers, clips)
    url = f"/v1/references/{created['reference']['id']}"
    frames = [k["frame"] for k in client.get(url, headers=coach_headers).json()["keyframes"]]
    truth = clips["reference"].joints

    def patch(frame: int) -> Any:
        joints = {n: [float(v) for v in truth[frame][i]] for i, n in enumerate(JOINT_NAMES)}
        return client.patch(f"{url}/labels", headers=coach_headers,
                            json={"keyframes": {str(frame): joints}})  # fmt: skip

    answers: dict[str, Any] = {}
    other = threading.Thread(target=lambda: answers.update(second=patch(frames[1])))
    merged = services._labelled_frames
    calls: list[int] = []

    def while_another_patches(reference: Any) -> dict[str, Any]:
        # The first merge lets a second PATCH run meanwhile, half a second, before it reads the
        # stored labels: each would have written over the other's frame.
        calls.append(1)
        if len(calls) == 1:
            other.start()
            time.sleep(0.5)
        return merged(reference)

    monkeypatch.setattr(services, "_labelled_frames", while_another_patches)
    first = patch(frames[0])
    other.join(timeout=60)
    assert first.status_code == 202, first.text
    assert answers["second"].status_code == 202, answers["second"].text
    stored = client.get(url, headers=coach_headers).json()["labels"]["keyframes"]
    assert sorted(stored) == sorted([str(frames[0]), str(frames[1])])
