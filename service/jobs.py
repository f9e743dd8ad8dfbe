"""Job bodies. Each takes ids, opens its own database session, and is directly callable.

A job is claimed (queued or abandoned-running -> running) in its own transaction, works, and
records the outcome in another; a worker that dies mid-job leaves the job running, and the next
delivery (Celery's late acknowledgement, or the embedded pool's recovery at start) claims it
again. Results are written before the state changes to done, so a repeat overwrites, never
duplicates.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

from coach_core.assess import Motion, similarity_features
from coach_core.documents import read_motion
from coach_core.errors import CoachError
from coach_core.events import SwingEvents, detect_golf_events
from coach_core.keyframes import KeyFrameOptions
from coach_core.pipeline import assess_trial, plot_trial, track_trial, write_stills, write_videos
from coach_core.producer import warm_up
from coach_core.reference import build_reference_video, load_reference, save_reference
from coach_core.similarity import vector_dissimilarities
from coach_core.video import iter_frames

from . import repository as repo
from .db import Database
from .models import now
from .orphans import sweep_orphans
from .services import FeatureIndex, write_thumbnail
from .settings import Settings
from .states import PENDING, JobKind, JobState, ReferenceStatus, TrialStatus
from .storage import Storage, StorageUnavailable, open_storage, owned_folder

log = logging.getLogger("virtual_coach.jobs")

Progress = Callable[[int, int], None]
Handler = Callable[["Database", Storage, Settings, uuid.UUID, Progress], None]


class _Heartbeat:
    """While a job runs, its ``updated_at`` is touched every third of the lease, so the
    dispatcher can tell a slow job from one whose worker died."""

    def __init__(self, database: Database, job_id: uuid.UUID, lease_s: float) -> None:
        self.database, self.job_id, self.period = database, job_id, lease_s / 3.0
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self._beat, name="job-heartbeat", daemon=True)

    def _beat(self) -> None:
        while not self.stopped.wait(self.period):
            try:
                with self.database.session_scope() as session:
                    repo.heartbeat(session, self.job_id)
            except Exception:  # a missed beat is retried; the lease is three beats long
                log.warning("job %s: heartbeat failed", self.job_id, exc_info=True)

    def __enter__(self) -> _Heartbeat:
        self.thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stopped.set()
        self.thread.join()


def run_job(job_id: str, settings_values: dict[str, Any] | None = None) -> str:
    """Run one job to its end; returns its final state. Safe to call again for the same job:
    a job that another worker holds (its heartbeat is fresh) or that is finished is left alone."""
    settings = Settings(**(settings_values or {}))
    database = Database(settings.database_url)
    storage = open_storage(settings)
    identifier = uuid.UUID(job_id)
    try:
        with database.session_scope() as session:
            claimed = repo.claim_job(
                session, identifier, lease_s=settings.job_lease_s,
                max_attempts=settings.job_max_attempts,
            )  # fmt: skip
            job = repo.job(session, identifier)
            if job is None:
                return "missing"
            kind, target, attempts = job.kind, job.target_id, job.attempts
            if not claimed:
                return job.state
        handler = HANDLERS.get(kind)
        log.info("job %s: %s of %s, attempt %d", identifier, kind, target, attempts)

        def progress(done: int, total: int) -> None:
            if done % 10 == 0 or done == total:
                with database.session_scope() as s:
                    repo.set_progress(s, identifier, done, total)

        try:
            with _Heartbeat(database, identifier, settings.job_lease_s):
                if handler is None:
                    raise ValueError(f"unknown job kind {kind!r}")
                handler(database, storage, settings, target, progress)
        except StorageUnavailable as error:
            # A dependency that is down for a while is no fault of the job: it waits and is
            # handed over again, until its attempts are spent.
            if attempts < settings.job_max_attempts:
                delay = settings.job_retry_backoff_s * 2 ** (attempts - 1)
                log.warning("job %s: %s; handed over again in %.0f s", identifier, error, delay)
                requeue_job(database, identifier, delay, settings, f"waiting: {error}")
                return JobState.QUEUED
            message = (
                f"{error} during each of its {attempts} attempts; retry with "
                f"POST /v1/jobs/{identifier}/retry"
            )
            log.error("job %s failed: %s", identifier, message, exc_info=True)
            fail_job(database, identifier, message, traceback.format_exc())
            return JobState.FAILED
        except Exception as error:
            message = error.message if isinstance(error, CoachError) else repr(error)
            if _deleted(database, identifier):
                # Its trial or reference was deleted while it ran, and the job with it (the
                # files it read went too): nothing failed and nothing is left to mark.
                log.info("job %s: stopped, what it worked on was deleted (%s)", identifier, message)
                return "missing"
            log.error("job %s failed: %s", identifier, message, exc_info=True)
            fail_job(database, identifier, message, traceback.format_exc())
            return JobState.FAILED
        with database.session_scope() as session:
            job = repo.job(session, identifier)
            if job is not None and job.state == JobState.RUNNING:  # not given up on meanwhile
                job.state = JobState.DONE
                job.error = None
                if job.progress_total == 0:
                    job.progress_total = job.progress_done = 1
        log.info("job %s: done", identifier)
        return JobState.DONE
    finally:
        database.engine.dispose()


def _deleted(database: Database, job_id: uuid.UUID) -> bool:
    """Whether the job is gone from the database (deleted with its trial or reference); not
    when the database cannot say (the failure is then recorded as usual, when it can be)."""
    try:
        with database.session_scope() as session:
            return repo.job(session, job_id) is None
    except Exception:
        log.warning("job %s: could not tell whether it was deleted", job_id, exc_info=True)
        return False


def requeue_job(
    database: Database, job_id: uuid.UUID, delay_s: float, settings: Settings, note: str
) -> None:
    """The running job back in the queue, to be handed over again by the sweep in ``delay_s``
    (its trial back to queued); ``note`` says why, on the job, meanwhile."""
    with database.session_scope() as session:
        job = repo.job(session, job_id)
        if job is None or job.state != JobState.RUNNING:
            return
        job.state = JobState.QUEUED
        job.error = note
        # Due once it was handed over redeliver_after_s ago (see repository.due_jobs): the
        # time of its hand-over is put where that falls ``delay_s`` from now.
        job.dispatched_at = now() + timedelta(seconds=delay_s - settings.job_redeliver_after_s)
        if job.kind == JobKind.ANALYSE_TRIAL:
            trial = repo.trial(session, job.target_id)
            if trial is not None and trial.status == TrialStatus.PROCESSING:
                trial.status = TrialStatus.QUEUED


def fail_job(
    database: Database, job_id: uuid.UUID, message: str, trace: str | None = None, *,
    stale_before: datetime | None = None,
) -> None:  # fmt: skip
    """The job and its trial or reference end in ``failed`` with ``message``; the traceback,
    when there is one, is kept on the job for whoever looks into it. With ``stale_before``,
    only a job still running with no heartbeat since then (a worker may have come back)."""
    with database.session_scope() as session:
        if stale_before is not None and not repo.give_up(session, job_id, stale_before):
            return
        job = repo.job(session, job_id)
        if job is None:
            return
        job.state = JobState.FAILED
        job.error = message
        job.traceback = trace
        if job.kind == JobKind.ANALYSE_TRIAL:
            trial = repo.trial(session, job.target_id)
            # Results already stored stand.
            if trial is not None and trial.status != TrialStatus.DONE:
                trial.status, trial.error = TrialStatus.FAILED, message
        else:
            reference = repo.reference(session, job.target_id)
            if reference is not None:
                reference.status, reference.error = ReferenceStatus.FAILED, message


class Gone(Exception):
    """What a job works on was deleted while it was queued or running."""


T = TypeVar("T")


def _present(row: T | None, what: str, row_id: object) -> T:
    if row is None:
        raise Gone(f"the {what} {row_id} was deleted")
    return row


def _background(storage: Storage, key: str | None) -> np.ndarray | None:
    if key is None:
        return None
    return cv2.imread(str(storage.path(key)), cv2.IMREAD_COLOR)


def _propose(
    database: Database, storage: Storage, settings: Settings, reference_id: uuid.UUID,
    _progress: Progress,
) -> None:  # fmt: skip
    with database.session_scope() as session:
        row = _present(repo.reference(session, reference_id), "reference", reference_id)
        video, background_key, folder = row.video_key, row.background_key, row.folder_key
        budget = row.keyframe_budget
    if folder is None:
        raise Gone(f"reference {reference_id} has no model folder")
    model = build_reference_video(
        storage.path(video), background=_background(storage, background_key),
        max_side=settings.working_max_side, keyframe_options=KeyFrameOptions(budget=budget),
    )  # fmt: skip
    target = storage.path(folder)
    save_reference(model, target)
    wanted = {int(k) for k in model.keyframes.indices}
    keys = sorted(wanted)
    for i, frame in zip(keys, iter_frames(storage.path(video), only=keys), strict=False):
        write_thumbnail(target, i, frame)
    storage.publish(folder)
    with database.session_scope() as session:
        row = _present(repo.reference(session, reference_id), "reference", reference_id)
        row.keyframes = sorted(wanted)
        row.status = ReferenceStatus.LABELLING


def _track_reference(
    database: Database, storage: Storage, settings: Settings, reference_id: uuid.UUID,
    progress: Progress,
) -> None:  # fmt: skip
    with database.session_scope() as session:
        row = _present(repo.reference(session, reference_id), "reference", reference_id)
        video, folder, labels = row.video_key, row.folder_key, row.labels
        background_key, events = row.background_key, row.events
    if folder is None:
        raise Gone(f"reference {reference_id} has no model folder")
    model = load_reference(storage.path(folder), labels=labels)
    tracked = track_trial(
        storage.path(video), model, background=_background(storage, background_key),
        max_side=settings.working_max_side, progress=progress, events=events or {},
    )  # fmt: skip
    result = tracked.result
    joints_key = f"{folder}/joints.json"
    storage.write_stream(joints_key, [json.dumps(tracked.document).encode()])
    features = _features(result.joints, result.fps, events)
    with database.session_scope() as session:
        row = _present(repo.reference(session, reference_id), "reference", reference_id)
        row.joints_key = joints_key
        row.top_features, row.motion_features = features
        row.status = ReferenceStatus.READY
        row.error = None


def _analyse(
    database: Database, storage: Storage, settings: Settings, trial_id: uuid.UUID,
    progress: Progress,
) -> None:  # fmt: skip
    with database.session_scope() as session:
        trial = _present(repo.trial(session, trial_id), "trial", trial_id)
        trial.status = TrialStatus.PROCESSING
        reference = _present(
            repo.reference(session, trial.reference_id), "reference", trial.reference_id
        )
        video, folder, labels = trial.video_key, reference.folder_key, reference.labels
        reference_video = reference.video_key
        motion_kind = reference.motion
        coach_id, primary = trial.coach_id, str(reference.id)
    if folder is None:
        raise Gone(f"reference {reference.id} has no model folder")
    model = load_reference(storage.path(folder), labels=labels)
    # Decoding and silhouettes in a process of their own: results come sooner where a core is
    # free (the default pool leaves one to the API, which is mostly idle).
    tracked = track_trial(
        storage.path(video), model, max_side=settings.working_max_side, progress=progress,
        pipeline="process",
    )  # fmt: skip
    result = tracked.result
    with database.session_scope() as session:
        chosen = _nearest_references(
            session, coach_id, motion_kind, primary, result.joints, result.fps,
            settings.compare_limit,
        )  # fmt: skip
        others = {
            str(r.id): (r.joints_key, r.name)
            for r in repo.references_by_id(session, chosen)
            if r.joints_key is not None
        }
    joints_key = f"{video.rsplit('/', 1)[0]}/joints.json"
    storage.write_stream(joints_key, [json.dumps(tracked.document).encode()])
    references = {ref_id: read_motion(storage.path(key)) for ref_id, (key, _name) in others.items()}
    trial_motion = tracked.motion()
    names = {k: name for k, (_, name) in others.items()}
    assessed = assess_trial(
        trial_motion, references, motion="golf" if motion_kind == "golf" else "other",
        primary=primary,
    )  # fmt: skip
    assessment = None if assessed.assessment is None else assessed.assessment.document()
    warnings = list(result.warnings) + assessed.warnings
    results = {
        "tracking": {
            "frames": int(result.joints.shape[0]),
            "fps": result.fps,
            "measured_share": round(1.0 - float(result.undecidable.mean()), 4),
        },
        "assessment": assessment,
        "assessment_error": assessed.error,
        # What the video's decoding worked around, then what the analysis noticed (several
        # swings, frames that could not be tracked).
        "warnings": warnings,
        "reference_names": {k: n for k, (_, n) in others.items()},
        "plots": [],
        "videos": [],
    }
    # Results first: what the coach reads is stored (and the trial done) before the plots and
    # videos are drawn (and encoded), which follow and are listed once written.
    with database.session_scope() as session:
        trial = _present(repo.trial(session, trial_id), "trial", trial_id)
        trial.joints_key = joints_key
        trial.results = results
        trial.status = TrialStatus.DONE
        trial.error = None
        session_id, coach_id = trial.session_id, trial.coach_id
    pictures: list[str] = []
    try:
        if assessed.assessment is not None:
            plotted = plot_trial(
                assessed.assessment, trial_motion, references,
                storage.path(video.rsplit("/", 1)[0]), names,
            )  # fmt: skip
            pictures = [path.stem for path in plotted]
        primary_motion = references.get(primary)
        videos = write_videos(
            storage.path(video), result, storage.path(video.rsplit("/", 1)[0]),
            reference_video=storage.path(reference_video), assessment=assessed.assessment,
            reference_joints=None if primary_motion is None else primary_motion.joints,
        )  # fmt: skip
        if assessed.assessment is not None and write_stills(
            storage.path(video), result, assessed.assessment.events.frames,
            storage.path(f"{video.rsplit('/', 1)[0]}/stills.png"),
            reference_video=storage.path(reference_video),
            reference_joints=None if primary_motion is None else primary_motion.joints,
            reference_events=_marks(primary_motion),
        ):  # fmt: skip
            pictures.append("stills")
        extra: list[str] = []
    except Exception as error:  # the results stand; the videos are a view of them
        log.error("trial %s: plots or videos not written", trial_id, exc_info=True)
        videos, extra = [], [f"the plots or videos could not be drawn ({type(error).__name__})"]
    storage.publish(video.rsplit("/", 1)[0])
    with database.session_scope() as session:
        trial = _present(repo.trial(session, trial_id), "trial", trial_id)
        trial.results = {
            **results,
            "videos": videos,
            "plots": pictures,
            "warnings": warnings + extra,
        }
    if session_id is not None:
        _write_session_report(database, storage, coach_id, session_id)


#: The job kinds and what runs them.
HANDLERS: dict[str, Handler] = {
    JobKind.PROPOSE_KEYFRAMES: _propose,
    JobKind.TRACK_REFERENCE: _track_reference,
    JobKind.ANALYSE_TRIAL: _analyse,
}

#: Stored reference features, per worker process, reloaded when a coach's set changes.
_FEATURES = FeatureIndex()


def _nearest_references(
    session: Any, coach_id: uuid.UUID, motion: str, primary: str, joints: np.ndarray,
    fps: float, limit: int,
) -> list[uuid.UUID]:  # fmt: skip
    """The trial's own reference and the ``limit - 1`` nearest others by stored features.

    Aligning and explaining a trial against every stored reference would cost a DTW each; the
    stored phase-normalised motion vectors rank them all with one matrix product (eq. 6.1 in
    complex form). References without stored features, or a trial whose swing events cannot be
    found, fall back to the most recently updated references.
    """
    ranked: list[uuid.UUID] = []
    bank = _FEATURES.bank(session, coach_id, motion)
    if bank.ids:
        try:
            _, query = similarity_features(joints, detect_golf_events(joints, fps))
        except CoachError:
            query = None
        if query is not None and bank.motion.shape[1] == query.size:
            distances = vector_dissimilarities(query, bank.motion)
            ranked = [uuid.UUID(bank.ids[i]) for i in np.argsort(distances, kind="stable")]
    chosen = [uuid.UUID(primary)]
    for candidate in ranked + list(repo.recent_reference_ids(session, coach_id, motion, limit)):
        if len(chosen) >= limit:
            break
        if candidate not in chosen:
            chosen.append(candidate)
    return chosen


def _marks(reference: Motion | None) -> dict[str, float] | None:
    """A reference's events: the coach's marks, else found on its tracked joints."""
    if reference is None:
        return None
    if reference.events:
        return dict(reference.events)
    try:
        return dict(detect_golf_events(reference.joints, reference.fps).frames)
    except CoachError:
        return None


def _features(
    joints: np.ndarray, fps: float, marks: dict[str, float] | None
) -> tuple[bytes | None, bytes | None]:
    """Stored shape vectors of a reference (None when its events cannot be found)."""
    try:
        if marks and all(k in marks for k in ("address", "top", "impact", "finish")):
            events = SwingEvents(
                {k: float(marks[k]) for k in ("address", "top", "impact", "finish")}, fps
            )
        else:
            events = detect_golf_events(joints, fps)
        top, motion = similarity_features(joints, events)
    except CoachError:
        return None, None
    return top.astype(np.complex64).tobytes(), motion.astype(np.complex64).tobytes()


def _write_session_report(
    database: Database, storage: Storage, coach_id: uuid.UUID, session_id: uuid.UUID
) -> None:
    """Once a session's last pending trial is analysed, its report is written to storage
    (sessions/<id>/report.json and report.pdf), which the API serves while it is current."""
    from .models import Coach
    from .reports import public, render_pdf, session_report

    with database.session_scope() as session:
        trials = repo.session_trials(session, coach_id, session_id)
        if any(t.status in PENDING for t in trials):
            return
        coach = _present(session.get(Coach, coach_id), "coach", coach_id)
        try:
            report = session_report(session, storage, coach, session_id)
        except Exception:  # a report is a convenience; the trial's own results stand
            return
    folder = owned_folder(coach_id, "sessions", session_id)
    # The PDF first: a report.json beside it says both are written.
    storage.write_stream(f"{folder}/report.pdf", [render_pdf(report)])
    storage.write_stream(f"{folder}/report.json", [json.dumps(public(report)).encode()])


class Dispatcher:
    """Hands committed jobs to workers."""

    def enqueue(self, job_id: uuid.UUID) -> None:
        raise NotImplementedError

    def check(self) -> str | None:
        """None when jobs can be handed over and run, else what is wrong."""
        return None

    def close(self) -> None:
        pass


def prepare_worker(nice: int) -> None:
    """A job process's start: below the API's priority (:func:`lower_priority`), with the
    process that cuts trials' silhouettes ready (:func:`coach_core.producer.warm_up`)."""
    lower_priority(nice)
    warm_up()


def lower_priority(nice: int) -> None:
    """Run this process's jobs ``nice`` steps below the API (where the system allows it).

    Under Linux's autogroup scheduling (processes in the root CPU cgroup), niceness ranks a
    process only against the processes of its own session, and sessions share the cores
    evenly. A worker that leads a session of its own (started with ``setsid``, as
    ``start_new_session`` or a service manager does) would take its share whatever its
    niceness, so its session's group is lowered by as much too. A worker in the API's session
    (the embedded pool, or both started from one shell) leaves the group alone: it is the
    API's as well. A worker that leads a session the API was then started in would lower the
    API with it: start them apart. In a cgroup of its own (a container, a systemd unit with the
    CPU controller) the group is not used; the cgroup's CPU weight ranks it instead.
    """
    if nice <= 0 or not hasattr(os, "nice"):
        return
    try:
        os.nice(nice)
    except OSError:  # not allowed here: jobs run at the API's priority
        log.warning("could not lower the worker's priority by %d", nice)
        return
    if os.getsid(0) == os.getpid():
        _lower_session_group(nice)


#: Where Linux shows and takes the niceness of a process's session group (autogroup).
AUTOGROUP = Path("/proc/self/autogroup")


def _lower_session_group(nice: int, attempts: int = 5) -> None:
    """Lower this session's scheduling group by ``nice`` steps. The kernel takes one such
    change every 100 ms from unprivileged processes (workers started together wait their
    turn)."""
    try:
        current = int(AUTOGROUP.read_text().split("nice")[-1])
    except FileNotFoundError:  # no autogroup scheduling here: niceness alone ranks it
        return
    except (OSError, ValueError):
        log.warning("could not read this worker's session group", exc_info=True)
        return
    refused: OSError | None = None
    for attempt in range(attempts):
        try:
            AUTOGROUP.write_text(str(min(current + nice, 19)))
            return
        except BlockingIOError as error:  # another group changed less than 100 ms ago
            refused = error
            time.sleep(0.11 * (attempt + 1))
        except OSError as error:
            refused = error
            break
    log.warning("could not lower this worker's session group by %d: %s", nice, refused)


class InProcessDispatcher(Dispatcher):
    """The embedded mode: a pool of worker processes beside the API (never its event loop).

    A pool whose process died (killed, out of memory) is broken for good in
    :mod:`concurrent.futures`; it is replaced by a new one, and the jobs it lost are handed to
    the new pool (the one that was running comes back through its lease)."""

    def __init__(self, settings: Settings, executor: Executor | None = None) -> None:
        self.settings_values = settings.values()
        self.workers = settings.worker_processes
        self.lock = threading.Lock()
        self.closed = False
        self.executor = executor or self._new_pool()

    def _new_pool(self) -> Executor:
        # Spawned, not forked: a forked worker would inherit the API's listening socket (and
        # hold its port after the API is gone) and its signal handlers (and ignore SIGTERM).
        return ProcessPoolExecutor(
            max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=prepare_worker, initargs=(self.settings_values["worker_nice"],),
        )  # fmt: skip

    def _replace(self, broken: Executor) -> Executor:
        with self.lock:
            if self.closed:
                raise RuntimeError("the dispatcher is closed")
            if self.executor is broken:
                log.warning("the embedded worker pool died; starting a new one")
                broken.shutdown(wait=False, cancel_futures=True)
                self.executor = self._new_pool()
            return self.executor

    def enqueue(self, job_id: uuid.UUID) -> None:
        executor = self.executor
        try:
            future = executor.submit(run_job, str(job_id), self.settings_values)
        except BrokenProcessPool:
            executor = self._replace(executor)
            future = executor.submit(run_job, str(job_id), self.settings_values)

        def lost(done: Future[str]) -> None:
            if done.cancelled() or not isinstance(done.exception(), BrokenProcessPool):
                return
            try:  # on the new pool, with its own safety net (the claim bounds the attempts)
                self._replace(executor)
                self.enqueue(job_id)
            except RuntimeError:  # closed: the next start hands it over
                pass

        future.add_done_callback(lost)

    def check(self) -> str | None:
        if getattr(self.executor, "_broken", False):
            try:  # a pool found broken is replaced here too, not only at the next upload
                self._replace(self.executor)
            except RuntimeError:
                return "the embedded worker pool is closed"
            return None
        return None

    def close(self) -> None:
        # The pool's processes would finish their job as orphans; a job cut short here is
        # handed over again after the next start (its lease runs out).
        with self.lock:
            self.closed = True
        processes = list((getattr(self.executor, "_processes", None) or {}).values())
        self.executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=5)
            if process.is_alive():
                process.kill()
                process.join()
        # With its processes gone, the pool's manager thread ends and closes its queues; waited
        # for, their semaphores are released rather than reported leaked at exit (5 of them,
        # where a stop signal sent to the whole process group had also ended the pool's
        # processes, and a new pool was started before this close).
        self.executor.shutdown(wait=True)


class CeleryDispatcher(Dispatcher):
    """Production: jobs go to Celery workers through the broker (by task name, so the API
    process never imports the worker's configuration)."""

    def __init__(self, settings: Settings) -> None:
        from celery import Celery

        self.queue = settings.queue
        self.client = Celery("virtual_coach", broker=settings.broker_url)
        self.client.conf.broker_transport_options = {
            "visibility_timeout": settings.visibility_timeout_s
        }
        # A broker that is down fails the hand-off in about a second (the job is kept and
        # handed over by the sweep), instead of holding the request.
        self.retry_policy = {"max_retries": 1, "interval_start": 0.2, "interval_step": 0.5}

    def enqueue(self, job_id: uuid.UUID) -> None:
        self.client.send_task(
            "virtual_coach.run_job", args=[str(job_id)], queue=self.queue,
            retry=True, retry_policy=self.retry_policy,
        )  # fmt: skip

    def check(self) -> str | None:
        try:
            with self.client.connection_for_write() as connection:
                connection.ensure_connection(max_retries=1, interval_start=0.2)
        except Exception as error:
            return f"the broker does not answer: {error}"
        return None


def hand_over(database: Database, dispatcher: Dispatcher, job_id: uuid.UUID) -> bool:
    """Give a committed job to the workers. A failure is not the client's: the job stays
    queued, marked as not handed over, and :func:`sweep` tries again."""
    try:
        dispatcher.enqueue(job_id)
        return True
    except Exception:
        log.warning("job %s: hand-off failed; it will be retried", job_id, exc_info=True)
        try:
            with database.session_scope() as session:
                repo.mark_dispatched(session, job_id, None)
        except Exception:  # the database too: the job is found again by its age
            log.warning("job %s: could not mark it undelivered", job_id, exc_info=True)
        return False


def sweep(database: Database, dispatcher: Dispatcher, settings: Settings) -> int:
    """Hand over again every job that is due (see :func:`repository.due_jobs`); a job whose
    worker stopped on each of its attempts fails with that reason. Returns the jobs handed."""
    handed = 0
    with database.session_scope() as session:
        due = repo.due_jobs(
            session, lease_s=settings.job_lease_s,
            redeliver_after_s=settings.job_redeliver_after_s,
        )  # fmt: skip
        spent = [j.id for j in due if j.attempts >= settings.job_max_attempts]
        chosen = [
            j.id
            for j in due
            if j.attempts < settings.job_max_attempts and repo.take_for_dispatch(session, j)
        ]
    stale = now() - timedelta(seconds=settings.job_lease_s)
    for job_id in spent:
        fail_job(
            database, job_id,
            f"the worker stopped during each of its {settings.job_max_attempts} attempts "
            f"(out of memory, killed or timed out); retry with POST /v1/jobs/{job_id}/retry",
            stale_before=stale,
        )  # fmt: skip
    for job_id in chosen:
        handed += hand_over(database, dispatcher, job_id)
    return handed


class Sweeper:
    """Runs :func:`sweep` every ``dispatch_interval_s`` in a thread of the API process."""

    def __init__(self, database: Database, dispatcher: Dispatcher, settings: Settings) -> None:
        self.database, self.dispatcher, self.settings = database, dispatcher, settings
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self._run, name="job-sweeper", daemon=True)

    def _run(self) -> None:
        last_orphan_sweep = 0.0
        while not self.stopped.wait(self.settings.dispatch_interval_s):
            try:
                sweep(self.database, self.dispatcher, self.settings)
                if time.monotonic() - last_orphan_sweep > self.settings.orphan_sweep_s:
                    last_orphan_sweep = time.monotonic()
                    sweep_orphans(
                        self.database, open_storage(self.settings),
                        self.settings.orphan_sweep_s, self.settings.upload_expiry_s,
                    )  # fmt: skip
            except Exception:  # the database may be down for a while; try at the next tick
                log.warning("job sweep failed", exc_info=True)

    def start(self) -> None:
        if self.settings.dispatch_interval_s > 0:
            self.thread.start()

    def stop(self) -> None:
        self.stopped.set()
        if self.thread.is_alive():
            self.thread.join(timeout=10)
