"""The service under faults and hostile input, against real processes: what is lost or stuck.

    .venv/bin/python bench/faults.py [--scenarios NAME ...]

Each scenario starts the service as a user would (uvicorn; the embedded default, or production:
PostgreSQL, Redis and Celery workers, optionally an S3-compatible object store, SeaweedFS) in a
temporary folder, does what the scenario names to it, waits for every accepted upload's job to
end, and prints one row:

- requests: HTTP requests made;
- lost: uploads answered 2xx whose trial is missing or not analysed at the end;
- stuck: jobs neither done nor failed at the end;
- 5xx: answers 500 or over, not counting 503 (or 507) while a dependency is down on purpose;
- orphans: stored files no row refers to, once the service's own sweep has run, and cut-off
  ``.part`` files.

Targets (issue "the service under faults"): 0 lost, 0 stuck, 0 orphans, no 5xx but the
allowed 503s. The load scenario is ``bench/api_load.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import sqlalchemy as sa

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


from coach_core.synthetic import write_clip  # noqa: E402
from tests.seaweedfs import KEY, SECRET, free_ports, halt, launch, wait_ready  # noqa: E402
from tests.service.test_hostile import png_header  # noqa: E402
from tests.service.test_processes import (  # noqa: E402
    celery_env,
    children,
    long_trial_under_way,
    make_reference,
    scratch_postgres,
    serve,
    start_worker,
    stop,
)
from tests.service.test_processes import embedded_env as tests_embedded_env  # noqa: E402

UUID_LENGTH = 36


@dataclass
class Probe:
    """HTTP calls of one scenario, counted; ``down`` while a dependency is down on purpose."""

    base: str = ""
    headers: dict[str, str] = field(default_factory=dict)
    requests: int = 0
    errors: list[str] = field(default_factory=list)
    accepted: list[str] = field(default_factory=list)
    down: bool = False

    def call(self, method: str, path: str, **arguments: Any) -> httpx.Response:
        arguments.setdefault("timeout", 60)
        arguments["headers"] = {**self.headers, **arguments.get("headers", {})}
        self.requests += 1
        response = httpx.request(method, f"{self.base}{path}", **arguments)
        allowed = self.down and response.status_code in (503, 507)
        if response.status_code >= 500 and not allowed:
            self.errors.append(f"{method} {path}: {response.status_code} {response.text[:120]}")
        return response

    def upload(self, video: Path, athlete: str, reference: str, **extra: Any) -> httpx.Response:
        with video.open("rb") as handle:
            response = self.call(
                "POST", "/v1/trials", data={"athlete_id": athlete, "reference_id": reference},
                files={"video": ("t.mp4", handle, "video/mp4")}, **extra,
            )  # fmt: skip
        if response.status_code in (200, 201, 202):
            self.accepted.append(response.json()["trial"]["id"])
        return response


@dataclass
class Row:
    scenario: str
    requests: int
    lost: int
    stuck: int
    server_errors: int
    orphans: int
    notes: str = ""


def clips(folder: Path) -> dict[str, Any]:
    reference = write_clip(folder / "reference.mp4", motion="golf", width=240, height=320, seed=1)
    write_clip(folder / "trial.mp4", motion="golf", width=240, height=320, seed=2)
    write_clip(folder / "long.mp4", motion="golf", width=240, height=320, seed=3,
               duration_s=12.0, loop=True)  # fmt: skip
    return {"folder": folder, "truth": reference.joints}


def coach(probe: Probe, media: dict[str, Any]) -> tuple[str, str]:
    """A coach (its key into ``probe``), a ready reference and an athlete."""
    created = probe.call("POST", "/v1/coaches", json={"name": "Ann"}).json()
    probe.headers = {"Authorization": f"Bearer {created['api_key']}"}
    reference = make_reference(probe.base, probe.headers, media["folder"] / "reference.mp4",
                               media["truth"])  # fmt: skip
    probe.requests += 4  # those make_reference made: upload, job, reference, labels
    athlete = probe.call("POST", "/v1/athletes", json={"name": "Sam"}).json()["id"]
    return reference, athlete


def under_way(probe: Probe, media: dict[str, Any], athlete: str, reference: str) -> None:
    """A 12 s trial uploaded and its job some frames in (:func:`long_trial_under_way`)."""
    accepted, _ = long_trial_under_way(probe.base, probe.headers, media, athlete, reference)
    probe.requests += 1  # the upload; the progress polls are not counted
    probe.accepted.append(accepted["trial"]["id"])


def settle(probe: Probe, timeout: float = 300) -> tuple[int, int]:
    """Waits for every job to end; (lost uploads, stuck jobs)."""

    def open_jobs() -> list[dict[str, Any]]:
        jobs = probe.call("GET", "/v1/jobs", params={"limit": 100}).json()
        return [j for j in jobs if j["state"] not in ("done", "failed")]

    deadline = time.monotonic() + timeout
    while open_jobs() and time.monotonic() < deadline:
        time.sleep(1.0)
    stuck = len(open_jobs())
    lost = 0
    for trial_id in dict.fromkeys(probe.accepted):
        answer = probe.call("GET", f"/v1/trials/{trial_id}")
        if answer.status_code != 200 or answer.json()["status"] != "done":
            lost += 1
            found = answer.json() if answer.status_code == 200 else {}
            print(f"    lost: trial {trial_id}: {answer.status_code} {found.get('status')} "
                  f"{found.get('error')}")  # fmt: skip
    return lost, stuck


def orphans(database_url: str, storage: Path) -> int:
    """Stored files of trials, references or sessions no row refers to, and ``.part`` files."""
    engine = sa.create_engine(database_url)
    with engine.connect() as connection:
        known = {
            kind: {str(r[0]) for r in connection.execute(sa.text(f"select id from {table}"))}
            for kind, table in (("trials", "trial"), ("references", "reference"),
                                ("sessions", "practice_session"))
        }  # fmt: skip
    engine.dispose()
    count = 0
    for path in storage.rglob("*"):
        if not path.is_file():
            continue
        parts = path.relative_to(storage).parts
        if path.name.startswith(".") and path.name.endswith(".part"):
            count += 1
        elif len(parts) >= 5 and parts[0] == "coaches" and parts[2] in known:
            name = parts[3]
            if len(name) == UUID_LENGTH and name.replace("-", "") not in {
                k.replace("-", "") for k in known[parts[2]]
            }:
                count += 1
    return count


def embedded_env(work: Path, **extra: str) -> dict[str, str]:
    """The tests' embedded default, with a short lease and sweep (a killed job is seen soon)."""
    return {**tests_embedded_env(work), "COACH_JOB_LEASE_S": "6",
            "COACH_DISPATCH_INTERVAL_S": "1", **extra}  # fmt: skip


def production_env(work: Path, database_url: str, **extra: str) -> dict[str, str]:
    """The tests' Celery setup, with a job never claimed handed over again after 5 s."""
    return {**celery_env(work, database_url), "COACH_JOB_REDELIVER_AFTER_S": "5", **extra}


def row(name: str, probe: Probe, lost: int, stuck: int, orphaned: int, notes: str = "") -> Row:
    for error in probe.errors[:5]:
        print(f"    5xx: {error}")
    return Row(name, probe.requests, lost, stuck, len(probe.errors), orphaned, notes)


def pool_killed(work: Path, media: dict[str, Any]) -> Row:
    """Embedded: kill -9 of the pool's process mid-job, uploads going on meanwhile."""
    env = embedded_env(work)
    process, base = serve(env, work)
    probe = Probe(base)
    try:
        reference, athlete = coach(probe, media)
        under_way(probe, media, athlete, reference)
        for pid in children(process.pid):
            os.kill(pid, signal.SIGKILL)
        for _ in range(3):
            probe.upload(media["folder"] / "trial.mp4", athlete, reference)
        lost, stuck = settle(probe)
    finally:
        stop(process)
    return row("embedded: pool process killed mid-job", probe, lost, stuck,
               orphans(env["COACH_DATABASE_URL"], work / "storage"))  # fmt: skip


class Slow:
    """A file read slowly, as over a poor network: ``pause`` seconds per piece."""

    def __init__(self, path: Path, pause: float) -> None:
        self.handle = path.open("rb")
        self.pause = pause

    def read(self, size: int = -1) -> bytes:
        time.sleep(self.pause)
        return self.handle.read(size)


def api_killed_mid_upload(work: Path, media: dict[str, Any]) -> Row:
    """Embedded: kill -9 of the API (and its pool) while four uploads stream in slowly and two
    are being analysed; the service is started again and its sweep runs."""
    env = embedded_env(work, COACH_ORPHAN_SWEEP_S="2")
    process, base = serve(env, work)
    probe = Probe(base)
    reference, athlete = coach(probe, media)
    for _ in range(2):
        probe.upload(media["folder"] / "trial.mp4", athlete, reference)

    def upload_slowly() -> None:
        try:
            probe.call(
                "POST", "/v1/trials", data={"athlete_id": athlete, "reference_id": reference},
                files={"video": ("t.mp4", Slow(media["folder"] / "long.mp4", 0.2), "video/mp4")},
            )  # fmt: skip
        except httpx.HTTPError:
            return  # the server died under it: expected

    senders = [threading.Thread(target=upload_slowly) for _ in range(4)]
    for sender in senders:
        sender.start()
    time.sleep(2.0)
    stop(process, signal.SIGKILL)
    for sender in senders:
        sender.join()
    process, base = serve(env, work)
    probe.base = base
    try:
        time.sleep(6.0)  # the sweep, at least twice
        lost, stuck = settle(probe)
    finally:
        stop(process)
    return row("embedded: API killed mid-upload, restarted", probe, lost, stuck,
               orphans(env["COACH_DATABASE_URL"], work / "storage"),
               f"{len(probe.accepted)} uploads accepted before the kill")  # fmt: skip


def broker_down(work: Path, media: dict[str, Any]) -> Row:
    """Production: uploads while the broker does not answer; the broker back, a worker up."""
    with scratch_postgres("coach_faults") as database:
        env = production_env(work, database)
        worker = start_worker(env, work / "worker.log")
        process, base = serve(env, work)
        probe = Probe(base)
        try:
            reference, athlete = coach(probe, media)
            stop(process)
            stop(worker)
            process, base = serve({**env, "COACH_BROKER_URL": "redis://127.0.0.1:1/0"}, work)
            probe.base, probe.down = base, True
            for _ in range(3):
                probe.upload(media["folder"] / "trial.mp4", athlete, reference)
            probe.call("GET", "/ready")
            stop(process)
            probe.down = False
            worker = start_worker(env, work / "worker2.log")
            process, base = serve(env, work)
            probe.base = base
            lost, stuck = settle(probe)
        finally:
            stop(process)
            stop(worker)
        found = orphans(database, work / "storage")
    return row("production: broker down at upload", probe, lost, stuck, found,
               f"{len(probe.accepted)} uploads accepted while it was down")  # fmt: skip


def worker_killed(work: Path, media: dict[str, Any]) -> Row:
    """Production: kill -9 of the Celery worker mid-job; another worker started."""
    with scratch_postgres("coach_faults") as database:
        env = production_env(work, database)
        worker = start_worker(env, work / "worker.log")
        process, base = serve(env, work)
        probe = Probe(base)
        try:
            reference, athlete = coach(probe, media)
            under_way(probe, media, athlete, reference)
            stop(worker, signal.SIGKILL)
            probe.upload(media["folder"] / "trial.mp4", athlete, reference)
            worker = start_worker(env, work / "worker2.log")
            lost, stuck = settle(probe)
        finally:
            stop(process)
            stop(worker)
        found = orphans(database, work / "storage")
    return row("production: Celery worker killed mid-job", probe, lost, stuck, found)


def store_down(work: Path, media: dict[str, Any]) -> Row:
    """Production on an object store (SeaweedFS): uploads while the store is down, then back."""
    folder = work / "seaweedfs"
    folder.mkdir()
    ports = free_ports()
    store, url = launch(folder, ports)
    wait_ready(store, url, folder)
    with scratch_postgres("coach_faults") as database:
        env = production_env(
            work, database, COACH_STORAGE_BACKEND="s3", COACH_S3_ENDPOINT_URL=url,
            COACH_S3_BUCKET=f"faults-{uuid.uuid4().hex[:8]}", COACH_S3_ACCESS_KEY_ID=KEY,
            COACH_S3_SECRET_ACCESS_KEY=SECRET,
        )  # fmt: skip
        worker = start_worker(env, work / "worker.log")
        process, base = serve(env, work)
        probe = Probe(base)
        try:
            reference, athlete = coach(probe, media)
            probe.upload(media["folder"] / "trial.mp4", athlete, reference)
            halt(store)
            probe.down = True
            refused = [probe.upload(media["folder"] / "trial.mp4", athlete, reference)
                       for _ in range(3)]  # fmt: skip
            probe.call("GET", "/ready")
            store, url = launch(folder, ports)
            wait_ready(store, url, folder)
            probe.down = False
            for _ in range(2):
                probe.upload(media["folder"] / "trial.mp4", athlete, reference)
            lost, stuck = settle(probe)
        finally:
            stop(process)
            stop(worker)
            halt(store)
        found = orphans(database, work / "storage")
    codes = sorted({r.status_code for r in refused})
    return row("production + object store: store down", probe, lost, stuck, found,
               f"uploads while down answered {codes}")  # fmt: skip


def hostile(work: Path, media: dict[str, Any]) -> Row:
    """Embedded: bad and hostile input; every answer a 4xx problem, and a TeX-like name drawn
    as typed."""
    env = embedded_env(work)
    process, base = serve(env, work)
    probe = Probe(base)
    statuses: list[int] = []
    try:
        reference, athlete = coach(probe, media)
        video = (media["folder"] / "trial.mp4").read_bytes()
        attempts: list[Callable[[], httpx.Response]] = [
            lambda: probe.call("POST", "/v1/references", data={"name": "plate"}, files={
                "video": ("r.mp4", video, "video/mp4"),
                "background": ("p.png", png_header(30000, 30000), "image/png")}),
            lambda: probe.call("POST", "/v1/trials", data={"athlete_id": athlete,
                "reference_id": reference}, files={"video": ("t.mp4", png_header(64, 64),
                "video/mp4")}),
            lambda: probe.call("POST", "/v1/athletes", json={"name": "a\u0000b"}),
            lambda: probe.call("POST", "/v1/athletes", content=b"{not json",
                               headers={"content-type": "application/json"}),
            lambda: probe.call("GET", "/v1/nothing-here"),
            lambda: probe.call("DELETE", "/v1/coaches"),
            lambda: probe.call("POST", "/v1/comparisons", json={"trial_ids": [athlete] * 40}),
            lambda: probe.call("PUT", f"/v1/references/{reference}/labels",
                               content=b"{" + b" " * (30 * 1024 * 1024) + b"}",
                               headers={"content-type": "application/json"}),
            lambda: probe.call("POST", "/v1/trials", content=b"x" * 1024,
                               headers={"content-type": "multipart/form-data; boundary=zz"}),
            lambda: probe.call("GET", "/v1/trials", params={"offset": 10**30}),
        ]  # fmt: skip
        for attempt in attempts:
            statuses.append(attempt().status_code)
        tex = probe.call("POST", "/v1/athletes", json={"name": "$\\frac{1}{$"}).json()["id"]
        probe.upload(media["folder"] / "trial.mp4", tex, reference)
        lost, stuck = settle(probe)
    finally:
        stop(process)
    refused = sum(400 <= s < 500 for s in statuses)
    return row("embedded: hostile and malformed input", probe, lost, stuck,
               orphans(env["COACH_DATABASE_URL"], work / "storage"),
               f"{refused}/{len(statuses)} refused with a 4xx")  # fmt: skip


def one_key(work: Path, media: dict[str, Any]) -> Row:
    """Embedded: 20 concurrent uploads with one Idempotency-Key."""
    env = embedded_env(work)
    process, base = serve(env, work)
    probe = Probe(base)
    answers: list[httpx.Response] = []
    try:
        reference, athlete = coach(probe, media)
        key = uuid.uuid4().hex
        threads = [
            threading.Thread(target=lambda: answers.append(probe.upload(
                media["folder"] / "trial.mp4", athlete, reference,
                headers={"Idempotency-Key": key})))
            for _ in range(20)
        ]  # fmt: skip
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        lost, stuck = settle(probe)
        trials = probe.call("GET", "/v1/trials", params={"limit": 100}).json()
    finally:
        stop(process)
    codes: dict[int, int] = {}
    for answer in answers:
        codes[answer.status_code] = codes.get(answer.status_code, 0) + 1
    return row("embedded: 20 concurrent uploads, one key", probe, lost, stuck,
               orphans(env["COACH_DATABASE_URL"], work / "storage"),
               f"answers {dict(sorted(codes.items()))}, trials stored {len(trials)}")  # fmt: skip


SCENARIOS: dict[str, Callable[[Path, dict[str, Any]], Row]] = {
    "pool-killed": pool_killed,
    "api-killed": api_killed_mid_upload,
    "broker-down": broker_down,
    "worker-killed": worker_killed,
    "store-down": store_down,
    "hostile": hostile,
    "one-key": one_key,
}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenarios", nargs="*", choices=sorted(SCENARIOS),
                        default=list(SCENARIOS))  # fmt: skip
    args = parser.parse_args()
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="faults-") as temporary:
        root = Path(temporary)
        (root / "clips").mkdir()
        media = clips(root / "clips")
        for name in args.scenarios:
            work = root / name
            work.mkdir()
            print(f"== {name}", flush=True)
            began = time.monotonic()
            try:
                result = SCENARIOS[name](work, media)
            except Exception as error:  # a scenario that breaks is a finding, shown
                result = Row(name, 0, -1, -1, -1, -1, f"BROKE: {type(error).__name__}: {error}")
            result.notes = (result.notes + f"; {time.monotonic() - began:.0f} s").lstrip("; ")
            print(f"   {json.dumps(result.__dict__)}", flush=True)
            rows.append(result)
    print()
    print(f"| {'scenario':<44} | requests | lost | stuck | 5xx | orphans | notes")
    print(f"| {'-' * 44} | -------- | ---- | ----- | --- | ------- | -----")
    for r in rows:
        print(f"| {r.scenario:<44} | {r.requests:>8} | {r.lost:>4} | {r.stuck:>5} | "
              f"{r.server_errors:>3} | {r.orphans:>7} | {r.notes}")  # fmt: skip


if __name__ == "__main__":
    main()
