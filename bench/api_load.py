"""Many clients at once against the service on loopback, while trials are analysed.

    .venv/bin/python bench/api_load.py [--mode embedded|production] [--clients 50]
                                       [--seconds 60] [--analyses 2] [--pace S]
                                       [--tree DIR]

Starts the service in a temporary folder: the embedded default (SQLite, in-process pool), or
production (PostgreSQL, Redis and one Celery worker per core, on the machine's own servers).
It registers one coach with a ready synthetic reference, then, for ``--seconds``:

- ``--clients`` threads each loop: list athletes, create an athlete, create a session for it,
  read the session back at once; without pause (the service saturated: by Little's law the
  latency is then the clients' number over the throughput), or, with ``--pace S``, starting a
  loop every ``S`` seconds, as a dashboard that refreshes;
- one more thread keeps ``--analyses`` trial analyses (a 10 s synthetic clip each) under way,
  uploading the next as one ends, so the light requests are measured while the workers are busy.

Prints requests per second, failures by cause (a 5xx, a connection error, a 404 for a session
just created: each is a defect; target 0), the analyses finished and failed, and the latency of
``GET /v1/athletes`` (p50, p95; target p95 under 200 ms). ``--tree DIR`` serves another checkout
of the project (a baseline, for example ``git worktree add /tmp/base <commit>``) in its place.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import httpx

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from coach_core.synthetic import write_clip  # noqa: E402
from tests.service.test_processes import (  # noqa: E402
    deployment_env,
    embedded_env,
    make_reference,
    scratch_postgres,
    serve,
    start_worker,
    stop,
)


class Load:
    """What the clients saw, shared between their threads."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.failures: Counter[str] = Counter()
        self.listing: list[float] = []
        self.answered = 0
        self.analyses: Counter[str] = Counter()

    def record(self, responses: list[httpx.Response], took: float) -> None:
        with self.lock:
            self.listing.append(took)
            self.answered += len(responses)
            for response in responses:
                if response.status_code >= 500:
                    detail = response.text[:80].replace("\n", " ")
                    self.failures[f"{response.status_code} {detail}"] += 1

    def fail(self, cause: str) -> None:
        with self.lock:
            self.failures[cause] += 1


def client(
    base: str, headers: dict[str, str], n: int, deadline: float, pace: float, load: Load
) -> None:
    """One dashboard-like client, looping until ``deadline``, a loop every ``pace`` seconds
    (0: without pause)."""
    # Paced clients start spread over one period, as independent dashboards would.
    next_loop = time.monotonic() + pace * (n % 97) / 97
    with httpx.Client(base_url=base, headers=headers, timeout=60) as http:
        while time.monotonic() < deadline:
            time.sleep(max(next_loop - time.monotonic(), 0.0))
            next_loop = max(next_loop + pace, time.monotonic())
            try:
                start = time.perf_counter()
                listed = http.get("/v1/athletes")
                took = time.perf_counter() - start
                athlete = http.post("/v1/athletes", json={"name": f"a{n}"})
                responses = [listed, athlete]
                if athlete.status_code == 201:
                    made = http.post(
                        "/v1/sessions", json={"athlete_id": athlete.json()["id"], "name": "s"}
                    )
                    responses.append(made)
                    if made.status_code == 201:
                        read = http.get(f"/v1/sessions/{made.json()['id']}")
                        responses.append(read)
                        if read.status_code == 404:
                            load.fail("404 for a session just created")
                load.record(responses, took)
            except httpx.HTTPError as error:
                load.fail(type(error).__name__)


def analyses(
    base: str, headers: dict[str, str], trial: Path, reference: str, in_flight: int,
    deadline: float, load: Load,
) -> None:  # fmt: skip
    """Keep ``in_flight`` trial analyses under way until ``deadline``."""
    payload = trial.read_bytes()
    running: list[str] = []
    with httpx.Client(base_url=base, headers=headers, timeout=120) as http:
        athlete = http.post("/v1/athletes", json={"name": "Sam"}).json()["id"]
        while time.monotonic() < deadline:
            try:
                for trial_id in list(running):
                    status = http.get(f"/v1/trials/{trial_id}").json()["status"]
                    if status in ("done", "failed"):
                        running.remove(trial_id)
                        with load.lock:
                            load.analyses[status] += 1
                while len(running) < in_flight:
                    accepted = http.post(
                        "/v1/trials", data={"athlete_id": athlete, "reference_id": reference},
                        files={"video": ("t.mp4", payload, "video/mp4")},
                    )  # fmt: skip
                    if accepted.status_code != 202:
                        load.fail(f"trial upload {accepted.status_code}")
                        break
                    running.append(accepted.json()["trial"]["id"])
            except httpx.HTTPError as error:
                load.fail(f"trial upload {type(error).__name__}")
            time.sleep(0.5)
    with load.lock:
        load.analyses["still under way at the end"] += len(running)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=["embedded", "production"], default="embedded")
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--analyses", type=int, default=2, help="trial analyses kept under way")
    parser.add_argument("--pace", type=float, default=0.0, help="seconds between a client's loops")
    parser.add_argument("--tree", type=Path, default=HERE.parent, help="the checkout served")
    args = parser.parse_args()
    load = Load()
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="api-load-") as name, contextlib.ExitStack() as stack:
        folder = Path(name)
        reference = write_clip(folder / "reference.mp4", motion="golf", width=240, height=320,
                               seed=1)  # fmt: skip
        write_clip(folder / "trial.mp4", motion="golf", width=240, height=320, seed=2,
                   duration_s=10.0, loop=True)  # fmt: skip
        workers: list[Any] = []
        if args.mode == "embedded":
            env = embedded_env(folder)
        else:
            # Migrated by the service served on it (``--tree`` may be another checkout).
            database = stack.enter_context(scratch_postgres("coach_load", migrate=False))
            env = deployment_env(folder, database)
        env["PYTHONPATH"] = str(args.tree.resolve())
        process, base = serve(env, folder, args.tree.resolve())
        try:
            if args.mode == "production":
                workers = [
                    start_worker(env, folder / f"worker{i}.log", args.tree.resolve())
                    for i in range(cores)
                ]
            key = httpx.post(f"{base}/v1/coaches", json={"name": "Load"}).json()["api_key"]
            headers = {"Authorization": f"Bearer {key}"}
            reference_id = make_reference(base, headers, folder / "reference.mp4",
                                          reference.joints)  # fmt: skip
            deadline = time.monotonic() + args.seconds
            threads = [
                threading.Thread(target=client, args=(base, headers, n, deadline, args.pace, load))
                for n in range(args.clients)
            ]
            if args.analyses:
                threads.append(threading.Thread(target=analyses, args=(
                    base, headers, folder / "trial.mp4", reference_id, args.analyses, deadline,
                    load)))  # fmt: skip
            began = time.monotonic()
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            elapsed = time.monotonic() - began
        finally:
            for worker in workers:
                stop(worker)
            stop(process)
            (HERE / "out").mkdir(exist_ok=True)
            log = (folder / "api.log").read_text(errors="replace")
            (HERE / "out" / "api_load.log").write_text(log)
    failed = sum(load.failures.values())
    paced = f"a loop every {args.pace:g} s" if args.pace else "without pause"
    print(f"{args.mode}, {args.clients} clients ({paced}) for {elapsed:.0f} s with "
          f"{args.analyses} analyses under way: {load.answered} requests answered "
          f"({load.answered / elapsed:.0f}/s), "
          f"{failed} failed ({100 * failed / max(load.answered + failed, 1):.2f}%)")  # fmt: skip
    for cause, count in load.failures.most_common():
        print(f"  {count:6d}  {cause}")
    if args.analyses:
        print("analyses: " + ", ".join(f"{n} {what}" for what, n in sorted(load.analyses.items())))
    if load.listing:
        quantiles = statistics.quantiles(load.listing, n=20)
        print(f"GET /v1/athletes: p50 {1000 * statistics.median(load.listing):.0f} ms, "
              f"p95 {1000 * quantiles[18]:.0f} ms over {len(load.listing)} requests")  # fmt: skip


if __name__ == "__main__":
    main()
