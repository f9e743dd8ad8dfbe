"""Many clients at once against the embedded default (SQLite, in-process pool) on loopback.

    .venv/bin/python bench/api_load.py [--clients 50] [--seconds 30]

Starts the service in a temporary folder, registers one coach, then runs ``--clients`` threads
for ``--seconds``, each looping: list athletes, create an athlete, create a session for it,
read the session back at once. Prints requests per second, failures by cause (a 5xx, a
connection error, a 404 for a session just created: each is a defect; target 0), and the
latency of ``GET /v1/athletes`` (p50, p95).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import httpx

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from tests.service.test_processes import embedded_env, serve, stop  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="api-load-") as folder:
        process, base = serve(embedded_env(Path(folder)), Path(folder))
        try:
            key = httpx.post(f"{base}/v1/coaches", json={"name": "Load"}).json()["api_key"]
            headers = {"Authorization": f"Bearer {key}"}
            failures: Counter[str] = Counter()
            listing: list[float] = []
            done = [0]
            lock = threading.Lock()
            deadline = time.monotonic() + args.seconds

            def client(n: int) -> None:
                with httpx.Client(base_url=base, headers=headers, timeout=60) as http:
                    while time.monotonic() < deadline:
                        try:
                            start = time.perf_counter()
                            listed = http.get("/v1/athletes")
                            took = time.perf_counter() - start
                            athlete = http.post("/v1/athletes", json={"name": f"a{n}"})
                            outcomes = [listed, athlete]
                            if athlete.status_code == 201:
                                made = http.post("/v1/sessions", json={
                                    "athlete_id": athlete.json()["id"], "name": "s"})  # fmt: skip
                                outcomes.append(made)
                                if made.status_code == 201:
                                    read = http.get(f"/v1/sessions/{made.json()['id']}")
                                    outcomes.append(read)
                                    if read.status_code == 404:
                                        with lock:
                                            failures["404 for a session just created"] += 1
                            with lock:
                                listing.append(took)
                                done[0] += len(outcomes)
                                for response in outcomes:
                                    if response.status_code >= 500:
                                        detail = response.text[:80].replace("\n", " ")
                                        failures[f"{response.status_code} {detail}"] += 1
                        except httpx.HTTPError as error:
                            with lock:
                                failures[f"{type(error).__name__}"] += 1

            threads = [threading.Thread(target=client, args=(n,)) for n in range(args.clients)]
            began = time.monotonic()
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            elapsed = time.monotonic() - began
        finally:
            stop(process)
            log = (Path(folder) / "api.log").read_text(errors="replace")
            (HERE / "out").mkdir(exist_ok=True)
            (HERE / "out" / "api_load.log").write_text(log)
    total = done[0] + sum(failures.values())
    print(f"{args.clients} clients for {elapsed:.0f} s: {done[0]} requests answered "
          f"({done[0] / elapsed:.0f}/s), {sum(failures.values())} failed "
          f"({100 * sum(failures.values()) / max(total, 1):.2f}%)")  # fmt: skip
    for cause, count in failures.most_common():
        print(f"  {count:6d}  {cause}")
    if listing:
        quantiles = statistics.quantiles(listing, n=20)
        print(f"GET /v1/athletes: p50 {1000 * statistics.median(listing):.0f} ms, "
              f"p95 {1000 * quantiles[18]:.0f} ms over {len(listing)} requests")  # fmt: skip


if __name__ == "__main__":
    main()
