"""An athlete read back, and the athlete's own range of each measure over their trials."""

from __future__ import annotations

import uuid

from fastapi.testclient import TestClient

from service.db import Database
from service.models import Athlete, Reference, Trial
from service.settings import Settings


def _metrics(height: float | None, arm: float) -> dict:
    reason = None if height is not None else "the right wrist was hidden or unclear at the top"
    return {
        "assessment": {
            "metrics": {
                "backswing_height": {"value": height, "unit": "body heights", "reason": reason,
                                     "label": "Backswing height"},
                "lead_arm_angle": {"value": arm, "unit": "degrees", "label": "Lead arm at the top"},
            }
        }
    }  # fmt: skip


def test_an_athletes_range_covers_their_analysed_trials_only(
    client: TestClient, coach_headers: dict[str, str], settings: Settings
):
    athlete = client.post("/v1/athletes", headers=coach_headers, json={"name": "Sam"}).json()
    other = client.post("/v1/athletes", headers=coach_headers, json={"name": "Kim"}).json()
    read = client.get(f"/v1/athletes/{athlete['id']}", headers=coach_headers)
    assert read.status_code == 200
    assert read.json() == athlete
    empty = client.get(f"/v1/athletes/{athlete['id']}/metrics", headers=coach_headers).json()
    assert empty == {"athlete_id": athlete["id"], "trials": 0, "metrics": {}}
    database = Database(settings.database_url)
    with database.session_scope() as session:
        coach_id = session.get(Athlete, uuid.UUID(athlete["id"])).coach_id
        reference = Reference(coach_id=coach_id, name="model", status="ready", video_key="v")
        session.add(reference)
        session.flush()

        def trial(who: str, status: str, results: dict | None) -> Trial:
            return Trial(coach_id=coach_id, athlete_id=uuid.UUID(who), reference_id=reference.id,
                         status=status, video_key="t", results=results)  # fmt: skip

        session.add_all([
            trial(athlete["id"], "done", _metrics(0.40, 150.0)),
            trial(athlete["id"], "done", _metrics(0.50, 170.0)),
            trial(athlete["id"], "done", _metrics(None, 160.0)),  # height undecidable here
            trial(athlete["id"], "failed", _metrics(9.0, 9.0)),  # not analysed: left out
            trial(other["id"], "done", _metrics(0.90, 90.0)),  # another athlete's
        ])  # fmt: skip
    database.engine.dispose()
    spread = client.get(f"/v1/athletes/{athlete['id']}/metrics", headers=coach_headers).json()
    assert spread["trials"] == 3
    height = spread["metrics"]["backswing_height"]
    assert height == {"label": "Backswing height", "unit": "body heights", "trials": 2,
                      "min": 0.40, "max": 0.50, "median": 0.45}  # fmt: skip
    arm = spread["metrics"]["lead_arm_angle"]
    assert (arm["min"], arm["median"], arm["max"], arm["trials"]) == (150.0, 160.0, 170.0, 3)


def test_another_coachs_athlete_is_not_found(client: TestClient, coach_headers: dict[str, str]):
    athlete = client.post("/v1/athletes", headers=coach_headers, json={"name": "Sam"}).json()
    key = client.post("/v1/coaches", json={"name": "Other"}).json()["api_key"]
    stranger = {"Authorization": f"Bearer {key}"}
    for path in (f"/v1/athletes/{athlete['id']}", f"/v1/athletes/{athlete['id']}/metrics"):
        response = client.get(path, headers=stranger)
        assert response.status_code == 404, path
        assert response.json()["detail"] == f"no athlete {athlete['id']}"
    assert client.get(f"/v1/athletes/{uuid.uuid4()}", headers=coach_headers).status_code == 404
