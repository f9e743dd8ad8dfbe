"""What the OpenAPI document tells a client: every operation described, the API key's two
schemes declared and required wherever a coach's key is, lists paged."""

from __future__ import annotations

import re
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import TypeAdapter, ValidationError

from service import examples, schemas
from service.schemas import TrialOut
from service.services import KEY_PREFIX_LENGTH

from .test_api import athlete_and_session

#: Operations anyone may call: registration (guarded by the admin token when set), health,
#: the pages (which ask for the key themselves) and the root.
OPEN = {("post", "/v1/coaches"), ("get", "/"), ("get", "/health"), ("get", "/ready")}


def test_every_operation_is_described_and_secured(client: TestClient):
    document = client.get("/openapi.json").json()
    schemes = document["components"]["securitySchemes"]
    assert {s["type"] for s in schemes.values()} == {"http", "apiKey"}
    operations = [
        (method, path, operation)
        for path, methods in document["paths"].items()
        for method, operation in methods.items()
    ]
    assert len(operations) > 35
    undescribed = [(m, p) for m, p, o in operations if not o.get("description")]
    assert undescribed == []
    unsecured = [
        (m, p)
        for m, p, o in operations
        if (m, p) not in OPEN and not p.startswith("/pages/") and not o.get("security")
    ]
    assert unsecured == []
    # Every answer with a body says what is in it: no bare object (FastAPI's `{}` for an
    # untyped route), so a client generated from the document knows each field.
    bare = [
        (m, p, code)
        for m, p, o in operations
        for code, answer in o["responses"].items()
        if code.startswith("2")
        for kind, content in (answer.get("content") or {}).items()
        if kind == "application/json"
        and not {"$ref", "items", "properties", "additionalProperties", "anyOf"}
        & set(content.get("schema", {}))
    ]
    assert bare == []


def test_root_links_the_documents(client: TestClient):
    root = client.get("/").json()
    assert root["docs"] == "/docs"
    assert root["openapi"] == "/openapi.json"
    assert client.get(root["openapi"]).status_code == 200


def test_lists_are_paged_and_filtered(client: TestClient, coach_headers):
    for _ in range(5):
        athlete_and_session(client, coach_headers)
    page = client.get("/v1/athletes?limit=2&offset=1", headers=coach_headers)
    assert page.status_code == 200
    assert len(page.json()) == 2
    assert page.headers["x-total-count"] == "5"
    assert 'rel="next"' in page.headers["link"]
    assert "offset=3" in page.headers["link"]
    everyone = client.get("/v1/athletes", headers=coach_headers).json()
    assert [a["id"] for a in page.json()] == [a["id"] for a in everyone[1:3]]
    last = client.get("/v1/athletes?limit=2&offset=4", headers=coach_headers)
    assert len(last.json()) == 1
    assert "link" not in last.headers
    one = everyone[2]["id"]
    sessions = client.get(f"/v1/sessions?athlete_id={one}", headers=coach_headers).json()
    assert len(sessions) == 1
    assert sessions[0]["athlete_id"] == one
    assert client.get("/v1/trials?status=done", headers=coach_headers).json() == []
    wrong = client.get("/v1/trials?status=finished", headers=coach_headers)
    assert wrong.status_code == 422
    assert wrong.json()["field"] == "status"
    assert client.get("/v1/jobs?state=failed", headers=coach_headers).json() == []


def test_an_offset_beyond_any_list_is_a_422_not_a_500(client: TestClient, coach_headers):
    response = client.get("/v1/athletes?offset=100000000000000000000", headers=coach_headers)
    assert response.status_code == 422
    assert response.json()["field"] == "offset"


def test_times_with_an_offset_are_compared_in_utc(client: TestClient, coach_headers):
    from datetime import UTC, datetime, timedelta, timezone

    client.post("/v1/athletes", headers=coach_headers, json={"name": "Sam"})
    # The same instant written in UTC+05:00: the athlete made a minute ago is after it.
    earlier = (datetime.now(UTC) - timedelta(minutes=1)).astimezone(timezone(timedelta(hours=5)))
    later = earlier + timedelta(minutes=2)
    created = client.post("/v1/athletes", headers=coach_headers, json={"name": "Jo"}).json()
    since = client.get("/v1/sessions", headers=coach_headers, params={"since": earlier.isoformat()})
    assert since.status_code == 200
    athletes = client.get("/v1/athletes", headers=coach_headers).json()
    assert created["id"] in [a["id"] for a in athletes]
    practice = client.post("/v1/sessions", headers=coach_headers,
                           json={"athlete_id": created["id"], "name": "range"}).json()  # fmt: skip
    found = client.get("/v1/sessions", headers=coach_headers,
                       params={"since": earlier.isoformat(), "until": later.isoformat()}).json()  # fmt: skip
    assert [s["id"] for s in found] == [practice["id"]]
    none = client.get("/v1/sessions", headers=coach_headers,
                      params={"until": earlier.isoformat()}).json()  # fmt: skip
    assert none == []


def test_a_trials_results_are_typed_down_to_each_measure(client: TestClient):
    schemas = client.get("/openapi.json").json()["components"]["schemas"]

    def ref(schema: dict) -> str:
        """The component a property refers to, through Optional's anyOf."""
        options = schema.get("anyOf", [schema])
        return next(o["$ref"].rsplit("/", 1)[1] for o in options if "$ref" in o)

    trial = schemas["TrialOut"]["properties"]
    assert ref(trial["results"]) == "TrialResultsOut"
    assert ref(trial["status"]) == "TrialStatus"
    results = schemas["TrialResultsOut"]["properties"]
    assert ref(results["assessment"]) == "AssessmentOut"
    assessment = schemas["AssessmentOut"]["properties"]
    assert ref(assessment["metrics"]["additionalProperties"]) == "MeasureOut"
    assert {"events", "tempo", "view", "pace", "similarity"} <= set(assessment)
    measure = schemas["MeasureOut"]["properties"]
    assert {"value", "unit", "confidence", "reason", "doubt", "label", "reference"} <= set(measure)
    assert schemas["TempoOut"]["properties"]["ratio"]["description"]


def test_every_operation_shows_an_example(client: TestClient):
    """Each parameter, each JSON request and each successful JSON answer carries an example
    (captured from a real run by ``python -m service.examples``); every operation has one of
    them at least."""
    document = client.get("/openapi.json").json()
    missing, bare = [], []
    for path, methods in document["paths"].items():
        for method, operation in methods.items():
            shown = 0
            for parameter in operation.get("parameters", []):
                if "example" in parameter:
                    shown += 1
                else:
                    missing.append((method, path, parameter["name"]))
            request = operation.get("requestBody", {}).get("content", {})
            bodies = [("request", request.get("application/json"))] + [
                (code, (answer.get("content") or {}).get("application/json"))
                for code, answer in operation["responses"].items()
                if code.startswith("2")
            ]
            for where, media in bodies:
                if media is None:
                    continue
                if "example" in media:
                    shown += 1
                else:
                    missing.append((method, path, where))
            if shown == 0:
                bare.append((method, path))
    assert missing == []
    assert bare == []


def _kind(schema: dict[str, Any], document: dict[str, Any]) -> str | None:
    """The JSON type a schema stands for, through a reference."""
    if "$ref" in schema:
        return _kind(document["components"]["schemas"][schema["$ref"].rsplit("/", 1)[-1]], document)
    return schema.get("type")


def _undeclared(value: Any, schema: dict[str, Any], document: dict[str, Any], at: str) -> list[str]:
    """Where ``value`` holds a field its OpenAPI ``schema`` does not declare (models keep
    unknown fields, so a renamed field would otherwise pass)."""
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        return _undeclared(value, document["components"]["schemas"][name], document, at)
    if "anyOf" in schema:
        # The options of the value's own kind ("null" declares no field, and would hide one).
        kind = {dict: "object", list: "array"}.get(type(value))
        options = [o for o in schema["anyOf"] if kind is None or _kind(o, document) == kind]
        fits = [_undeclared(value, option, document, at) for option in options]
        return min(fits, key=len, default=[])
    if isinstance(value, list) and "items" in schema:
        return [p for item in value for p in _undeclared(item, schema["items"], document, at)]
    if isinstance(value, dict) and "properties" in schema:
        found = [f"{at}.{key}" for key in value if key not in schema["properties"]]
        for key, item in value.items():
            if key in schema["properties"]:
                found += _undeclared(item, schema["properties"][key], document, f"{at}.{key}")
        return found
    if isinstance(value, dict) and isinstance(schema.get("additionalProperties"), dict):
        inner = schema["additionalProperties"]
        return [p for k, v in value.items() for p in _undeclared(v, inner, document, f"{at}.{k}")]
    return []


def _model(schema: dict[str, Any]) -> Any:
    """The type a schema of the document stands for: a model of ``service.schemas`` by its
    name, a list of one, or a map of strings."""
    if "$ref" in schema:
        return getattr(schemas, schema["$ref"].rsplit("/", 1)[-1])
    if schema.get("type") == "array":
        return list[_model(schema["items"])]  # type: ignore[misc]
    if schema.get("additionalProperties") == {"type": "string"}:
        return dict[str, str]
    raise AssertionError(f"no model for {schema}")


def test_the_examples_are_valid_requests_and_answers(client: TestClient):
    """An example that no longer fits its schema fails here: capture them anew."""
    document = client.get("/openapi.json").json()
    checked = 0
    for methods in document["paths"].values():
        for operation in methods.values():
            bodies = [operation.get("requestBody", {}).get("content", {})]
            bodies += [answer.get("content") or {} for answer in operation["responses"].values()]
            for content in bodies:
                media = content.get("application/json", {})
                if "example" in media:
                    TypeAdapter(_model(media["schema"])).validate_python(media["example"])
                    assert _undeclared(media["example"], media["schema"], document, "") == []
                    checked += 1
    assert checked >= 40


def test_the_examples_hold_no_secret():
    """A key in the examples shows its prefix only; the rest is written over."""
    text = examples.EXAMPLES_FILE.read_text()
    keys = re.findall(r'"(vc_[^"]*)"', text)
    assert keys
    for key in keys:
        assert set(key[KEY_PREFIX_LENGTH:]) <= {"x"}, key


def test_a_changed_answer_fails_its_example():
    """The check above can fail: an answer without a required field is refused."""
    stored = examples.load_examples()
    trial = dict(stored["GET /v1/trials/{trial_id}"]["responses"]["200"])
    del trial["status"]
    with pytest.raises(ValidationError):
        TypeAdapter(TrialOut).validate_python(trial)
    TypeAdapter(TrialOut).validate_python(stored["GET /v1/trials/{trial_id}"]["responses"]["200"])
