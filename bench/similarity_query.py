"""Similarity query latency over 10,000 stored references, through HTTP on loopback.

    .venv/bin/python bench/similarity_query.py [--references 10000] [--database sqlite|postgres]

Runs the real workflow once (a synthetic reference labelled from truth, a trial analysed), then
stores ``--references`` more ready references whose features are perturbed copies of real swing
features (variations of backswing height and arm reach), and times
``GET /v1/trials/{id}/similar`` for the top pose and for the whole motion: the first query
(which loads the feature bank) and then the median and 95th percentile of 50 more.
Target: under 100 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path

import httpx
import numpy as np
import sqlalchemy as sa

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from coach_core.assess import similarity_features  # noqa: E402
from coach_core.events import detect_golf_events  # noqa: E402
from coach_core.synthetic import SwingParams, render_clip, write_clip  # noqa: E402
from service.db import Database  # noqa: E402
from service.models import Reference  # noqa: E402
from tests.service.test_processes import make_reference, serve, stop, upload_trial, wait_for  # noqa: E402


def unit(vector: np.ndarray) -> bytes:
    return (vector / np.linalg.norm(vector)).astype(np.complex64).tobytes()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--references", type=int, default=10_000)
    parser.add_argument("--database", choices=["sqlite", "postgres"], default="sqlite")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="coach-similar-"))
    admin = None
    if args.database == "sqlite":
        url = f"sqlite:///{work / 'coach.db'}"
    else:
        name = f"coach_similar_{uuid.uuid4().hex[:8]}"
        admin = sa.create_engine(
            "postgresql+psycopg://postgres@127.0.0.1:5432/test", isolation_level="AUTOCOMMIT"
        )
        with admin.connect() as connection:
            connection.execute(sa.text(f'CREATE DATABASE "{name}"'))
        url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    env = {**os.environ, "COACH_DATABASE_URL": url, "COACH_STORAGE_DIR": str(work / "storage"),
           "COACH_WORKING_MAX_SIDE": "320"}  # fmt: skip
    reference_clip = write_clip(
        work / "reference.mp4", motion="golf", width=240, height=320, seed=1
    )
    write_clip(work / "trial.mp4", motion="golf", width=240, height=320, seed=2)
    process, base = serve(env, work)
    try:
        key = httpx.post(f"{base}/v1/coaches", json={"name": "bank"}).json()["api_key"]
        headers = {"Authorization": f"Bearer {key}"}
        reference_id = make_reference(base, headers, work / "reference.mp4", reference_clip.joints)
        athlete = httpx.post(f"{base}/v1/athletes", headers=headers, json={"name": "Sam"}).json()[
            "id"
        ]
        trial_id = upload_trial(base, headers, work / "trial.mp4", athlete, reference_id)["trial"][
            "id"
        ]
        trial_url = f"{base}/v1/trials/{trial_id}"
        wait_for(
            lambda: httpx.get(trial_url, headers=headers).json()["status"] == "done",
            120,
            "the trial",
        )

        # A bank of swings: features of rendered swings with varied height and reach, jittered.
        rng = np.random.default_rng(0)
        seeds = []
        for top in np.linspace(130, 175, 10):
            for reach in (0.85, 0.9, 0.95):
                swing = SwingParams(top_angle=float(top), arm_reach=reach)
                joints = render_clip("golf", swing=swing, width=240, height=320, keep_frames=False)[
                    0
                ].joints
                seeds.append(similarity_features(joints, detect_golf_events(joints, 30.0)))
        database = Database(url)
        with database.session_scope() as session:
            coach_id = session.execute(
                sa.text("select coach_id from reference limit 1")
            ).scalar_one()
            template = session.get(Reference, uuid.UUID(str(reference_id)))
            assert template is not None
            rows = []
            for i in range(args.references):
                top, motion = seeds[i % len(seeds)]
                top = top + 0.002 * (rng.normal(size=top.size) + 1j * rng.normal(size=top.size))
                motion = motion + 0.002 * (
                    rng.normal(size=motion.size) + 1j * rng.normal(size=motion.size)
                )
                rows.append(Reference(
                    coach_id=coach_id if not isinstance(coach_id, str) else uuid.UUID(coach_id),
                    name=f"stored {i}", motion="golf", status="ready", video_key=template.video_key,
                    top_features=unit(top), motion_features=unit(motion),
                ))  # fmt: skip
            session.add_all(rows)
        database.engine.dispose()

        # One kept-alive connection, as a dashboard's client keeps: a new client per request
        # costs the client tens of milliseconds of its own (its TLS context), which is no part of
        # the query.
        with httpx.Client(headers=headers, timeout=60) as client:
            for pose in ("top", "motion"):
                url_similar = f"{base}/v1/trials/{trial_id}/similar"
                start = time.perf_counter()
                first = client.get(url_similar, params={"pose": pose})
                cold = time.perf_counter() - start
                assert first.status_code == 200, first.text
                times = []
                for _ in range(50):
                    start = time.perf_counter()
                    response = client.get(url_similar, params={"pose": pose})
                    times.append(time.perf_counter() - start)
                    assert response.status_code == 200
                times.sort()
                body = first.json()
                p50 = 1000 * statistics.median(times)
                p95 = 1000 * times[int(0.95 * (len(times) - 1))]
                nearest = body["references"][0]
                print(f"{pose:<6} over {body['searched']} references ({args.database}): first "
                      f"query {1000 * cold:.0f} ms (loads the bank), then p50 {p50:.1f} ms, "
                      f"p95 {p95:.1f} ms; "
                      f"nearest {nearest['name']} ({nearest['distance']:.5f})")  # fmt: skip
    finally:
        stop(process)
        if admin is not None:
            with admin.connect() as connection:
                connection.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))


if __name__ == "__main__":
    main()
