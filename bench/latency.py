"""From a trial's upload to its results, on the embedded default or on Celery, on loopback.

    .venv/bin/python bench/latency.py [--repeats 5] [--max-side 640] [--against DIR]
                                      [--mode embedded|celery] [--trial-size 1080x1920]
                                      [--poll S]

Starts the service in a temporary folder: by default the embedded one (SQLite, local storage,
in-process pool); with ``--mode celery`` production's (a scratch database on the machine's
PostgreSQL, Redis as the broker, one Celery worker beside the API). Makes a labelled synthetic
reference, then uploads a 10 s 30 fps synthetic trial (360x480, or ``--trial-size``; H.264, as
phones write it) ``--repeats`` times,
one after the other, and prints the median (and range) of the seconds from the end of the
upload to: its results (the trial ``done``: events, tempo, metrics, pace, similarity), and to
its drawn plots and videos (the job ``done``). The trial and then its job are read with
``wait``, as an app waits for them; ``--poll S`` reads both every S seconds instead (a poll
costs the API a few milliseconds of a core, which the analysis shares).

``--against DIR`` serves a second checkout of the project (a baseline, for example
``git worktree add /tmp/base <commit>``) beside this one, trial by trial alternately, and
prints the ratio of the medians.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from coach_core.synthetic import render_clip, write_clip  # noqa: E402
from coach_core.video import write_video  # noqa: E402
from service.states import PENDING, UNFINISHED  # noqa: E402
from tests.service.test_processes import (  # noqa: E402
    deployment_env,
    make_reference,
    scratch_postgres,
    serve,
    start_worker,
    stop,
)


def serve_from(
    tree: Path, work: Path, max_side: int, database: str | None = None
) -> list[tuple[subprocess.Popen[bytes], str]]:
    """The service of checkout ``tree``, its data in ``work``: on the embedded default, or with
    a ``database`` on PostgreSQL, production's (Celery on Redis, one worker). The API's
    process and its address first, then the worker's, if any."""
    if database is None:
        env = {**os.environ, "COACH_DATABASE_URL": f"sqlite:///{work / 'coach.db'}",
               "COACH_STORAGE_DIR": str(work / "storage")}  # fmt: skip
    else:
        env = deployment_env(work, database)
    env.update({"PYTHONPATH": str(tree), "COACH_WORKING_MAX_SIDE": str(max_side)})
    api = serve(env, work, tree)
    if database is None:
        return [api]
    return [api, (start_worker(env, work / "worker.log", tree), "")]


def prepared(base: str, clips: Path, truth: Any) -> tuple[dict[str, str], str, str]:
    """A coach's headers, a ready reference labelled from truth, and an athlete."""
    key = httpx.post(f"{base}/v1/coaches", json={"name": "latency"}).json()["api_key"]
    headers = {"Authorization": f"Bearer {key}"}
    reference_id = make_reference(base, headers, clips / "reference.mp4", truth)
    athlete = httpx.post(f"{base}/v1/athletes", headers=headers, json={"name": "Sam"})
    return headers, reference_id, athlete.json()["id"]


def time_trial(
    base: str, headers: dict[str, str], trial: Path, reference_id: str, athlete: str,
    poll: float | None = None,
) -> tuple[float, float]:  # fmt: skip
    """Seconds from the end of one trial's upload to its results, and to its job's end.

    As an app waits for them: the trial read with ``wait`` (answered once its results are
    stored), then its job (once the videos are written); or, with ``poll``, both read every
    ``poll`` seconds on one kept-alive connection (a new client for each request,
    ``httpx.get``, costs this process about 40 ms of CPU, its TLS context, which at 50 ms
    takes a core from the analysis being timed; the polls themselves cost the API too)."""
    with httpx.Client(headers=headers, timeout=120) as client:
        with trial.open("rb") as handle:
            accepted = client.post(
                f"{base}/v1/trials", data={"athlete_id": athlete, "reference_id": reference_id},
                files={"video": ("trial.mp4", handle, "video/mp4")},
            ).json()  # fmt: skip
        uploaded = time.perf_counter()
        trial_url = f"{base}/v1/trials/{accepted['trial']['id']}"
        if poll is None:
            while client.get(trial_url, params={"wait": 60}).json()["status"] in PENDING:
                continue
            stored = time.perf_counter()
            job_url = accepted["job"]["url"]
            while client.get(job_url, params={"wait": 60}).json()["state"] in UNFINISHED:
                continue
            return stored - uploaded, time.perf_counter() - uploaded
        results_at = None
        while True:
            if results_at is None:
                if client.get(trial_url).json()["status"] in ("done", "failed"):
                    results_at = time.perf_counter()
            job = client.get(accepted["job"]["url"]).json()
            if job["state"] in ("done", "failed"):
                videos_at = time.perf_counter()
                return (results_at or videos_at) - uploaded, videos_at - uploaded
            time.sleep(poll)


def size(text: str) -> tuple[int, int]:
    """A frame size argument, ``WxH`` in pixels."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be WIDTHxHEIGHT, such as 1080x1920, got {text!r}"
        ) from None
    if width < 16 or height < 16:
        raise argparse.ArgumentTypeError(f"must be at least 16x16 pixels, got {text!r}")
    return width, height


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--max-side", type=int, default=640)
    parser.add_argument("--against", type=Path, help="a baseline checkout, served beside this one")
    parser.add_argument("--mode", choices=("embedded", "celery"), default="embedded")
    parser.add_argument(
        "--trial-size", type=size, default=(360, 480), metavar="WxH",
        help="the trial's frame size (default 360x480; phones film 1080x1920 and larger)",
    )  # fmt: skip
    parser.add_argument(
        "--poll", type=float, metavar="S",
        help="read the trial and its job every S seconds (0.05, say) instead of waiting for "
        "them (the requests' wait parameter)",
    )  # fmt: skip
    args = parser.parse_args()
    if args.poll is not None and not 0 < args.poll <= 10:
        parser.error(f"--poll must be over 0 and at most 10 seconds, got {args.poll}")
    work = Path(tempfile.mkdtemp(prefix="coach-latency-"))
    reference = write_clip(work / "reference.mp4", motion="golf", width=360, height=480, seed=1)
    width, height = args.trial_size
    _, frames = render_clip("golf", width=width, height=height, seed=2, duration_s=10.0,
                            loop=True, keep_frames=False)  # fmt: skip
    write_video(work / "trial.mp4", frames, reference.fps)
    trees = {"this tree": HERE.parent}
    if args.against is not None:
        trees["baseline"] = args.against.resolve()
    servers: dict[str, list[tuple[subprocess.Popen[bytes], str]]] = {}
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in trees}
    with contextlib.ExitStack() as stack:
        try:
            for name, tree in trees.items():
                folder = work / name.replace(" ", "-")
                folder.mkdir()
                database = None
                if args.mode == "celery":  # each tree migrates its own database
                    database = stack.enter_context(scratch_postgres("coach_latency", False))
                servers[name] = serve_from(tree, folder, args.max_side, database)
            ready = {
                name: prepared(processes[0][1], work, reference.joints)
                for name, processes in servers.items()
            }
            for _ in range(args.repeats):
                for name, processes in servers.items():
                    headers, reference_id, athlete = ready[name]
                    times[name].append(time_trial(
                        processes[0][1], headers, work / "trial.mp4", reference_id, athlete,
                        args.poll,
                    ))  # fmt: skip
        finally:
            for processes in servers.values():
                for process, _ in processes[::-1]:
                    stop(process)
    medians: dict[tuple[str, str], float] = {}
    reading = "read with wait" if args.poll is None else f"polled every {args.poll} s"
    for name, values in times.items():
        for k, what in enumerate(("results", "videos")):
            seconds = [v[k] for v in values]
            medians[(name, what)] = statistics.median(seconds)
            print(f"{name:<9} upload to {what:<7}: median {medians[(name, what)]:.2f} s "
                  f"(range {min(seconds):.2f}-{max(seconds):.2f}, {len(seconds)} trials of 10 s "
                  f"at {width}x{height}, working size {args.max_side} px, "
                  f"{args.mode}, {reading})")  # fmt: skip
    if args.against is not None:
        for what in ("results", "videos"):
            ratio = medians[("this tree", what)] / medians[("baseline", what)]
            print(f"this tree / baseline, upload to {what}: {ratio:.2f}x")


if __name__ == "__main__":
    main()
