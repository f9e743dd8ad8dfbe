"""An example on every operation of the OpenAPI document, taken from a real run.

The examples in ``openapi_examples.json`` are what the service answered in a walk-through on a
synthetic swing (a coach, an athlete and a session, a reference labelled from the renderer's
truth, an upload, a trial analysed, compared and reported), with its ids replaced by fixed ones,
its times moved to a fixed day, its keys' secrets written over and long per-frame curves cut
short (a frame count, such as ``n_frames``, keeps the clip's). They are captured anew after an
API change with::

    .venv/bin/python -m service.examples

and the tests check that each example still validates against its operation's schema.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import uuid
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from fastapi import FastAPI

from coach_core.skeleton import N_JOINTS

from .services import KEY_PREFIX_LENGTH

EXAMPLES_FILE = Path(__file__).with_name("openapi_examples.json")

#: Per-frame lists (longer than a skeleton's joints) are cut to this many values, and maps by
#: frame number to this many frames.
SHORT_LIST = 6
SHORT_FRAMES = 2

#: Fields whose values are written over but for their first characters (a key's prefix).
SECRET = re.compile(r"(^|_)(api_key|token|secret|password)$", re.IGNORECASE)

#: The first time of the walk-through is shown as this; the others keep their distance from it.
EPOCH = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)

_TIME = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?(Z|[+-]\d\d:\d\d)$")

_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")


def load_examples() -> dict[str, dict[str, Any]]:
    """The stored examples: ``"METHOD /path"`` to ``{"parameters": {name: value}, "request":
    body, "responses": {code: body}}`` (each part where the operation has it)."""
    if not EXAMPLES_FILE.exists():
        return {}
    examples: dict[str, dict[str, Any]] = json.loads(EXAMPLES_FILE.read_text())
    return examples


def add_examples(document: dict[str, Any], examples: dict[str, dict[str, Any]]) -> None:
    """Put each stored example into the OpenAPI ``document``: beside each parameter, and beside
    the schema of each JSON body."""
    for path, methods in document.get("paths", {}).items():
        for method, operation in methods.items():
            example = examples.get(f"{method.upper()} {path}")
            if example is None:
                continue
            for parameter in operation.get("parameters", []):
                value = example.get("parameters", {}).get(parameter["name"].lower())
                if value is not None:
                    parameter["example"] = value
            body = operation.get("requestBody", {}).get("content", {})
            if "request" in example:
                for kind, media in body.items():
                    if kind == "application/json":
                        media["example"] = example["request"]
            for code, value in example.get("responses", {}).items():
                answer = operation.get("responses", {}).get(code)
                if answer is None:
                    continue
                media = answer.setdefault("content", {}).setdefault("application/json", {})
                media["example"] = value


def install(app: FastAPI) -> None:
    """Serve the stored examples in ``app``'s OpenAPI document."""
    build = app.openapi
    stored = load_examples()

    def openapi() -> dict[str, Any]:
        document = build()  # FastAPI's, kept until its routes change
        add_examples(document, stored)  # the same values again on a kept document
        return document

    app.openapi = openapi  # type: ignore[method-assign]


class _Anonymiser:
    """Replaces every id met with a fixed one, the same id with the same replacement, and
    shortens per-frame lists."""

    def __init__(self) -> None:
        self.ids: dict[str, str] = {}
        self.start: datetime | None = None

    def time(self, value: str) -> str:
        moment = datetime.fromisoformat(value.replace("Z", "+00:00"))
        self.start = self.start or moment
        shown = EPOCH + timedelta(seconds=round((moment - self.start).total_seconds()))
        return shown.isoformat().replace("+00:00", "Z")

    def text(self, value: str) -> str:
        if _TIME.match(value):
            return self.time(value)

        def fixed(match: re.Match[str]) -> str:
            found = match.group(0)
            if found not in self.ids:
                self.ids[found] = str(uuid.UUID(int=len(self.ids) + 1))
            return self.ids[found]

        # Links as a service on its default address would give them.
        return _UUID.sub(fixed, value).replace("http://testserver", "http://127.0.0.1:8000")

    def __call__(self, value: Any) -> Any:
        if isinstance(value, str):
            return self.text(value)
        if isinstance(value, list):
            short = value if len(value) <= N_JOINTS else value[:SHORT_LIST]
            return [self(item) for item in short]
        if isinstance(value, dict):
            items = list(value.items())
            if len(items) > SHORT_FRAMES and all(str(key).isdigit() for key, _ in items):
                items = items[:SHORT_FRAMES]
            return {
                self.text(str(key)): _blank(item) if SECRET.search(str(key)) else self(item)
                for key, item in items
            }
        return value


def _parameters(route: str, url: str) -> dict[str, Any]:
    """The path and query parameters of ``url``, a call of ``route`` (``{name}`` in place of
    each path parameter)."""
    path, _, query = url.partition("?")
    pattern = re.sub(r"\\{(\w+)\\}", r"(?P<\1>[^/]+?)", re.escape(route))
    match = re.fullmatch(pattern, path)
    found: dict[str, Any] = dict(match.groupdict()) if match else {}
    for pair in filter(None, query.split("&")):
        name, _, value = pair.partition("=")
        found[name] = int(value) if value.isdigit() else value
    return found


def _stamp(moment: datetime) -> str:
    """A time as the API's filters take it (UTC, ``Z``)."""
    return moment.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _blank(secret: Any) -> Any:
    """A secret with all but its prefix written over."""
    if not isinstance(secret, str):
        return secret
    return secret[:KEY_PREFIX_LENGTH] + "x" * max(len(secret) - KEY_PREFIX_LENGTH, 0)


def capture() -> dict[str, dict[str, Any]]:
    """Walk through the API on a synthetic swing, in process, and keep one call of each
    operation: its parameters, the JSON body it was sent and its JSON answer."""
    seen: dict[str, dict[str, Any]] = {}
    clean = _Anonymiser()
    # The service's defaults, whatever this shell sets (an admin token, other limits); the
    # settings are given back afterwards.
    shell = {n: os.environ.pop(n) for n in [n for n in os.environ if n.startswith("COACH_")]}
    try:
        return _walk(seen, clean)
    finally:
        os.environ.update(shell)


def _walk(seen: dict[str, dict[str, Any]], clean: _Anonymiser) -> dict[str, dict[str, Any]]:
    """The walk-through of :func:`capture`, filling ``seen``."""
    from fastapi.testclient import TestClient

    from coach_core.skeleton import JOINT_NAMES
    from coach_core.synthetic import SwingParams, write_clip

    from .__main__ import upgrade
    from .app import create_app
    from .jobs import Dispatcher, run_job
    from .models import now
    from .settings import Settings

    class Inline(Dispatcher):
        """Runs each job at once, in this process; or, while ``held``, when told to."""

        def __init__(self, settings: Settings) -> None:
            self.values = settings.values()
            self.held: list[uuid.UUID] | None = None

        def enqueue(self, job_id: uuid.UUID) -> None:
            if self.held is None:
                run_job(str(job_id), self.values)
            else:
                self.held.append(job_id)

    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        settings = Settings(
            database_url=f"sqlite:///{root / 'coach.db'}", storage_dir=root / "storage",
            working_max_side=320, dispatch_interval_s=0,
        )  # fmt: skip
        upgrade(settings.database_url)
        reference_clip = write_clip(root / "reference.mp4", motion="golf", width=240, height=320,
                                    seed=1)  # fmt: skip
        # The athlete's swing: a shorter backswing than the model's, so the two differ.
        quicker = SwingParams(backswing_s=0.6, top_angle=150.0)
        write_clip(root / "trial.mp4", motion="golf", width=240, height=320, seed=2,
                   swing=quicker)  # fmt: skip
        dispatcher = Inline(settings)
        app = create_app(settings, dispatcher=dispatcher)
        with TestClient(app) as client:

            def call(method: str, route: str, url: str, keep: bool = True, **kwargs: Any) -> Any:
                response = client.request(method, url, **kwargs)
                if response.status_code >= 400:
                    raise RuntimeError(f"{method} {url}: {response.status_code} {response.text}")
                if not keep:
                    return response.json()
                entry = seen.setdefault(f"{method} {route}", {"responses": {}})
                parameters = _parameters(route, url)
                for name, value in (kwargs.get("headers") or {}).items():
                    if name.lower() not in ("authorization", "content-type"):
                        parameters[name.lower()] = value
                if parameters:
                    entry["parameters"] = clean(parameters)
                if "json" in kwargs:
                    entry["request"] = clean(kwargs["json"])
                kind = response.headers.get("content-type", "")
                if kind.startswith("application/json"):
                    entry["responses"][str(response.status_code)] = clean(response.json())
                    return response.json()
                return None

            # (The token is checked only where the service sets one: not in this walk-through.)
            coach = call("POST", "/v1/coaches", "/v1/coaches", json={"name": "Ann Coach"},
                         headers={"X-Admin-Token": "the-operators-token"})  # fmt: skip
            auth = {"Authorization": f"Bearer {coach['api_key']}"}
            spare = call("POST", "/v1/keys", "/v1/keys", headers=auth)
            call("GET", "/v1/keys", "/v1/keys", headers=auth)
            prefix = spare["key"]["prefix"]
            call("DELETE", "/v1/keys/{prefix}", f"/v1/keys/{prefix}", headers=auth)
            athlete = call("POST", "/v1/athletes", "/v1/athletes", headers=auth,
                           json={"name": "Sam", "handed": "right"})  # fmt: skip
            a = athlete["id"]
            call("GET", "/v1/athletes", "/v1/athletes?limit=20&offset=0", headers=auth)
            call("GET", "/v1/athletes/{athlete_id}", f"/v1/athletes/{a}", headers=auth)
            practice = call("POST", "/v1/sessions", "/v1/sessions", headers=auth,
                            json={"athlete_id": a, "name": "Tuesday range"})  # fmt: skip
            s = practice["id"]
            since, until = (_stamp(now() + timedelta(hours=h)) for h in (-1, 1))
            call("GET", "/v1/sessions", f"/v1/sessions?athlete_id={a}&since={since}"
                 f"&until={until}&limit=20&offset=0", headers=auth)  # fmt: skip
            call("GET", "/v1/sessions/{session_id}", f"/v1/sessions/{s}", headers=auth)
            with (root / "reference.mp4").open("rb") as video:
                created = call(
                    "POST", "/v1/references", "/v1/references", headers=auth,
                    data={"name": "model swing", "motion": "golf"},
                    files={"video": ("reference.mp4", video, "video/mp4")},
                )  # fmt: skip
            r = created["reference"]["id"]
            path = f"/v1/references/{r}"
            reference = call("GET", "/v1/references/{reference_id}", path, headers=auth)
            frames = [k["frame"] for k in reference["keyframes"]]
            truth = reference_clip.joints

            def labels(chosen: list[int]) -> dict[str, Any]:
                return {
                    str(f): {n: [round(float(v), 1) for v in truth[f][i]]
                             for i, n in enumerate(JOINT_NAMES)}
                    for f in chosen
                }  # fmt: skip

            call("PUT", "/v1/references/{reference_id}/labels", f"{path}/labels", headers=auth,
                 json={"keyframes": labels(frames[:1])})  # fmt: skip
            call("GET", "/v1/references/{reference_id}/proposals", f"{path}/proposals",
                 headers=auth)  # fmt: skip
            call("PATCH", "/v1/references/{reference_id}/labels", f"{path}/labels",
                 headers=auth, json={"keyframes": labels(frames[1:2])})  # fmt: skip
            added = next(f for f in range(1, len(truth)) if f not in frames)
            call("POST", "/v1/references/{reference_id}/keyframes", f"{path}/keyframes",
                 headers=auth, json={"frame": added})  # fmt: skip
            call("DELETE", "/v1/references/{reference_id}/keyframes/{frame}",
                 f"{path}/keyframes/{added}", headers=auth)  # fmt: skip
            events = {name: round(t * reference_clip.fps, 1)
                      for name, t in reference_clip.events.items()}  # fmt: skip
            call(
                "PUT",
                "/v1/references/{reference_id}/labels",
                f"{path}/labels",
                headers=auth,
                json={"keyframes": labels(frames), "events": events},
            )
            call("GET", "/v1/references/{reference_id}", f"{path}?wait=30", headers=auth)
            call("GET", "/v1/references", "/v1/references?status=ready&motion=golf&limit=20"
                 "&offset=0", headers=auth)  # fmt: skip
            video_bytes = (root / "trial.mp4").read_bytes()
            upload = call(
                "POST",
                "/v1/uploads",
                "/v1/uploads",
                headers=auth,
                json={"length": len(video_bytes), "content_type": "video/mp4"},
            )
            u = f"/v1/uploads/{upload['id']}"
            half = len(video_bytes) // 2
            for start, end in ((0, half), (half, len(video_bytes))):
                call("PATCH", "/v1/uploads/{upload_id}", u, content=video_bytes[start:end],
                     headers={**auth, "Upload-Offset": str(start),
                              "Content-Type": "application/offset+octet-stream"})  # fmt: skip
            call("GET", "/v1/uploads/{upload_id}", u, headers=auth)
            call("HEAD", "/v1/uploads/{upload_id}", u, headers=auth)
            accepted = call("POST", "/v1/trials", "/v1/trials",
                            headers={**auth, "Idempotency-Key": "swing-1"},
                            data={"athlete_id": a, "reference_id": r, "session_id": s,
                                  "upload_id": upload["id"]})  # fmt: skip
            t = accepted["trial"]["id"]
            job = accepted["job"]["id"]
            call("GET", "/v1/trials/{trial_id}", f"/v1/trials/{t}?wait=30", headers=auth)
            call("GET", "/v1/trials", f"/v1/trials?athlete_id={a}&session_id={s}"
                 f"&reference_id={r}&status=done&since={since}&until={until}&limit=20&offset=0",
                 headers=auth)  # fmt: skip
            call("GET", "/v1/trials/{trial_id}/joints", f"/v1/trials/{t}/joints", headers=auth)
            call("GET", "/v1/trials/{trial_id}/similar", f"/v1/trials/{t}/similar?pose=top&limit=5",
                 headers=auth)  # fmt: skip
            call("GET", "/v1/jobs", f"/v1/jobs?state=done&kind=analyse_trial&target_id={t}"
                 "&limit=20&offset=0", headers=auth)  # fmt: skip
            call("GET", "/v1/jobs/{job_id}", f"/v1/jobs/{job}?wait=30", headers=auth)
            call("POST", "/v1/trials/{trial_id}/reanalyse", f"/v1/trials/{t}/reanalyse",
                 headers=auth, json={"reference_id": r})  # fmt: skip
            with (root / "reference.mp4").open("rb") as video:
                again = call("POST", "/v1/trials", "/v1/trials", headers=auth,
                             data={"athlete_id": a, "reference_id": r, "session_id": s},
                             files={"video": ("swing.mp4", video, "video/mp4")})  # fmt: skip
            # A job that fails (its video gone from storage before it ran), retried once the
            # video is back.
            dispatcher.held = []
            with (root / "trial.mp4").open("rb") as video:
                lost = call("POST", "/v1/trials", "/v1/trials", headers=auth,
                            data={"athlete_id": a, "reference_id": r},
                            files={"video": ("lost.mp4", video, "video/mp4")})  # fmt: skip
            stored = next(settings.storage_dir.rglob(f"*{lost['trial']['id']}*/*.mp4"))
            kept = stored.read_bytes()
            stored.unlink()
            for held in dispatcher.held:
                run_job(str(held), dispatcher.values)
            dispatcher.held = None
            failed = call("GET", "/v1/jobs/{job_id}", f"/v1/jobs/{lost['job']['id']}",
                          headers=auth, keep=False)  # fmt: skip
            if failed["state"] != "failed":
                raise RuntimeError(f"the job meant to fail is {failed['state']}")
            stored.write_bytes(kept)
            call("POST", "/v1/jobs/{job_id}/retry", f"/v1/jobs/{failed['id']}/retry",
                 headers=auth)  # fmt: skip
            call("POST", "/v1/comparisons", "/v1/comparisons", headers=auth,
                 json={"trial_ids": [t, again["trial"]["id"]], "reference_ids": [r],
                       "pose": "top"})  # fmt: skip
            call("GET", "/v1/athletes/{athlete_id}/metrics", f"/v1/athletes/{a}/metrics",
                 headers=auth)  # fmt: skip
            call("GET", "/v1/sessions/{session_id}/report", f"/v1/sessions/{s}/report",
                 headers=auth)  # fmt: skip
            for route in ("/", "/health", "/ready"):
                call("GET", route, route)
            # The files and pages, then what erasure looks like (on rows made for it).
            first = frames[0]
            call("GET", "/v1/references/{reference_id}/keyframes/{frame}/thumbnail",
                 f"{path}/keyframes/{first}/thumbnail", headers=auth)  # fmt: skip
            results = call("GET", "/v1/trials/{trial_id}", f"/v1/trials/{t}", headers=auth,
                           keep=False)["results"]  # fmt: skip
            call(
                "GET",
                "/v1/trials/{trial_id}/videos/{name}.mp4",
                f"/v1/trials/{t}/videos/{results['videos'][0]}.mp4",
                headers=auth,
            )
            call(
                "GET",
                "/v1/trials/{trial_id}/plots/{name}.png",
                f"/v1/trials/{t}/plots/{results['plots'][0]}.png",
                headers=auth,
            )
            for kind in ("html", "pdf"):
                call("GET", f"/v1/sessions/{{session_id}}/report.{kind}",
                     f"/v1/sessions/{s}/report.{kind}", headers=auth)  # fmt: skip
            call("GET", "/pages/references/{reference_id}/label", f"/pages/references/{r}/label")
            call("GET", "/pages/trials/{trial_id}", f"/pages/trials/{t}")
            call("GET", "/pages/sessions/{session_id}/report", f"/pages/sessions/{s}/report")
            spare_upload = call(
                "POST",
                "/v1/uploads",
                "/v1/uploads",
                headers=auth,
                keep=False,
                json={"length": 1000, "content_type": "video/mp4"},
            )
            call("DELETE", "/v1/uploads/{upload_id}", f"/v1/uploads/{spare_upload['id']}",
                 headers=auth)  # fmt: skip
            call("DELETE", "/v1/trials/{trial_id}", f"/v1/trials/{lost['trial']['id']}",
                 headers=auth)  # fmt: skip
            leaving = call("POST", "/v1/athletes", "/v1/athletes", headers=auth, keep=False,
                           json={"name": "Alex"})  # fmt: skip
            gone = call("POST", "/v1/sessions", "/v1/sessions", headers=auth, keep=False,
                        json={"athlete_id": leaving["id"], "name": "Cancelled"})  # fmt: skip
            call("DELETE", "/v1/sessions/{session_id}", f"/v1/sessions/{gone['id']}",
                 headers=auth)  # fmt: skip
            call("DELETE", "/v1/athletes/{athlete_id}", f"/v1/athletes/{leaving['id']}",
                 headers=auth)  # fmt: skip
            with (root / "trial.mp4").open("rb") as video:
                unused = call("POST", "/v1/references", "/v1/references", headers=auth,
                              keep=False, data={"name": "unused", "motion": "golf"},
                              files={"video": ("unused.mp4", video, "video/mp4")})  # fmt: skip
            call("DELETE", "/v1/references/{reference_id}",
                 f"/v1/references/{unused['reference']['id']}", headers=auth)  # fmt: skip
    return seen


def main() -> None:
    examples = capture()
    EXAMPLES_FILE.write_text(json.dumps(examples, indent=1, sort_keys=True) + "\n")
    print(f"{len(examples)} operations' examples written to {EXAMPLES_FILE}")  # noqa: T201


if __name__ == "__main__":
    main()
