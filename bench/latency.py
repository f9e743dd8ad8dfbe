"""From a trial's upload to its results, on the embedded default, on loopback.

    .venv/bin/python bench/latency.py [--repeats 5] [--max-side 640]

Starts the service (SQLite, local storage, in-process pool) in a temporary folder, makes a
labelled synthetic reference, then uploads a 10 s 30 fps synthetic trial ``--repeats`` times,
one after the other, and prints the median (and range) of the seconds from the end of the
upload to: its results (the trial ``done``: events, tempo, metrics, pace, similarity), and to
its drawn videos (the job ``done``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from coach_core.synthetic import write_clip  # noqa: E402
from tests.service.test_processes import make_reference, serve, stop  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--max-side", type=int, default=640)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="coach-latency-"))
    reference = write_clip(work / "reference.mp4", motion="golf", width=360, height=480, seed=1)
    write_clip(work / "trial.mp4", motion="golf", width=360, height=480, seed=2, duration_s=10.0,
               loop=True)  # fmt: skip
    env = {**os.environ, "COACH_DATABASE_URL": f"sqlite:///{work / 'coach.db'}",
           "COACH_STORAGE_DIR": str(work / "storage"),
           "COACH_WORKING_MAX_SIDE": str(args.max_side)}  # fmt: skip
    process, base = serve(env, work)
    to_results, to_videos = [], []
    try:
        key = httpx.post(f"{base}/v1/coaches", json={"name": "latency"}).json()["api_key"]
        headers = {"Authorization": f"Bearer {key}"}
        reference_id = make_reference(base, headers, work / "reference.mp4", reference.joints)
        athlete = httpx.post(f"{base}/v1/athletes", headers=headers, json={"name": "Sam"})
        for _ in range(args.repeats):
            with (work / "trial.mp4").open("rb") as handle:
                accepted = httpx.post(
                    f"{base}/v1/trials", headers=headers, timeout=120,
                    data={"athlete_id": athlete.json()["id"], "reference_id": reference_id},
                    files={"video": ("trial.mp4", handle, "video/mp4")},
                ).json()  # fmt: skip
            uploaded = time.perf_counter()
            trial_url = f"{base}/v1/trials/{accepted['trial']['id']}"
            results_at = None
            while True:
                if results_at is None:
                    trial = httpx.get(trial_url, headers=headers).json()
                    if trial["status"] in ("done", "failed"):
                        results_at = time.perf_counter()
                job = httpx.get(accepted["job"]["url"], headers=headers).json()
                if job["state"] in ("done", "failed"):
                    videos_at = time.perf_counter()
                    results_at = results_at or videos_at
                    break
                time.sleep(0.05)
            to_results.append(results_at - uploaded)
            to_videos.append(videos_at - uploaded)
    finally:
        stop(process)
    for name, values in (("results", to_results), ("videos", to_videos)):
        print(f"upload to {name:<7}: median {statistics.median(values):.2f} s "
              f"(range {min(values):.2f}-{max(values):.2f}, {len(values)} trials of 10 s, "
              f"working size {args.max_side} px)")  # fmt: skip


if __name__ == "__main__":
    main()
