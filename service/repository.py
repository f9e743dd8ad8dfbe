"""Every SQL statement of the service. Functions flush; the caller commits."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from typing import Any, TypeVar

from sqlalchemy import and_, delete, func, or_, select, update
from sqlalchemy.orm import Session

from .models import ApiKey, Athlete, Coach, Job, PracticeSession, Reference, Trial, now
from .states import UNFINISHED, JobState, ReferenceStatus, TrialStatus

RowT = TypeVar("RowT")
# The rows a coach owns, each with its ``id`` and ``coach_id``.
OwnedT = TypeVar("OwnedT", Athlete, PracticeSession, Reference, Trial, Job)


def add(session: Session, row: RowT) -> RowT:
    session.add(row)
    session.flush()
    return row


def coach_by_key_digest(session: Session, digest: str) -> Coach | None:
    statement = (
        select(Coach)
        .join(ApiKey, ApiKey.coach_id == Coach.id)
        .where(ApiKey.digest == digest, ApiKey.revoked_at.is_(None))
    )
    return session.scalars(statement).first()


def owned(
    session: Session, model: type[OwnedT], coach_id: uuid.UUID, row_id: uuid.UUID
) -> OwnedT | None:
    """The row of ``model`` with ``row_id`` if it belongs to ``coach_id``, else None."""
    statement = select(model).where(model.id == row_id, model.coach_id == coach_id)
    return session.scalars(statement).first()


def _utc(moment: datetime | None) -> datetime | None:
    """``moment`` in UTC (naive ones taken as UTC), as the rows store it."""
    if moment is None:
        return None
    return moment.replace(tzinfo=UTC) if moment.tzinfo is None else moment.astimezone(UTC)


def list_owned(
    session: Session, model: type[Any], coach_id: uuid.UUID, *, limit: int | None = None,
    offset: int = 0, **filters: Any,
) -> tuple[Sequence[Any], int]:  # fmt: skip
    """A page of the coach's rows of ``model``, oldest first, and how many match in all.
    ``filters``: column equal to a value (None skips it), ``since``/``until`` bound
    ``created_at``."""
    conditions = [model.coach_id == coach_id]
    since, until = (_utc(filters.pop(k, None)) for k in ("since", "until"))
    if since is not None:
        conditions.append(model.created_at >= since)
    if until is not None:
        conditions.append(model.created_at < until)
    conditions += [getattr(model, k) == v for k, v in filters.items() if v is not None]
    total = int(session.scalar(select(func.count()).select_from(model).where(*conditions)) or 0)
    statement = select(model).where(*conditions).order_by(model.created_at, model.id)
    if limit is not None:
        statement = statement.limit(limit).offset(offset)
    return session.scalars(statement).all(), total


def latest_results(
    session: Session, coach_id: uuid.UUID, athlete_id: uuid.UUID, limit: int
) -> list[dict[str, Any]]:
    """Results of the athlete's latest ``limit`` analysed trials, newest first."""
    statement = (
        select(Trial.results)
        .where(
            Trial.coach_id == coach_id,
            Trial.athlete_id == athlete_id,
            Trial.status == TrialStatus.DONE,
        )
        .order_by(Trial.created_at.desc(), Trial.id)
        .limit(limit)
    )
    return [row for row in session.scalars(statement).all() if row]


def trial_by_idempotency_key(session: Session, coach_id: uuid.UUID, key: str) -> Trial | None:
    statement = select(Trial).where(Trial.coach_id == coach_id, Trial.idempotency_key == key)
    return session.scalars(statement).first()


def active_job(session: Session, target_id: uuid.UUID) -> Job | None:
    """A queued or running job on ``target_id``, if any."""
    statement = select(Job).where(Job.target_id == target_id, Job.state.in_(UNFINISHED))
    return session.scalars(statement.limit(1)).first()


def first_job(session: Session, target_id: uuid.UUID) -> Job | None:
    statement = select(Job).where(Job.target_id == target_id).order_by(Job.created_at).limit(1)
    return session.scalars(statement).first()


def delete_jobs_of(session: Session, target_ids: Sequence[uuid.UUID]) -> None:
    if target_ids:
        session.execute(delete(Job).where(Job.target_id.in_(target_ids)))


def detach_trials(session: Session, session_id: uuid.UUID) -> None:
    """The trials of a practice session, left without one."""
    session.execute(update(Trial).where(Trial.session_id == session_id).values(session_id=None))


def athlete_rows(
    session: Session, athlete_id: uuid.UUID
) -> tuple[Sequence[uuid.UUID], Sequence[uuid.UUID]]:
    """The ids of an athlete's trials and practice sessions."""
    trials = session.scalars(select(Trial.id).where(Trial.athlete_id == athlete_id)).all()
    sessions = session.scalars(
        select(PracticeSession.id).where(PracticeSession.athlete_id == athlete_id)
    ).all()
    return trials, sessions


def delete_athlete_rows(session: Session, athlete_id: uuid.UUID) -> None:
    session.execute(delete(Trial).where(Trial.athlete_id == athlete_id))
    session.execute(delete(PracticeSession).where(PracticeSession.athlete_id == athlete_id))
    session.execute(delete(Athlete).where(Athlete.id == athlete_id))


def trials_using(session: Session, reference_id: uuid.UUID) -> int:
    statement = select(func.count(Trial.id)).where(Trial.reference_id == reference_id)
    return int(session.scalar(statement) or 0)


def references_by_id(session: Session, ids: Sequence[uuid.UUID]) -> Sequence[Reference]:
    """The references of ``ids`` that are ready, in the order of ``ids``."""
    if not ids:
        return []
    statement = select(Reference).where(
        Reference.id.in_(ids), Reference.status == ReferenceStatus.READY
    )
    found = {r.id: r for r in session.scalars(statement)}
    return [found[i] for i in ids if i in found]


def recent_reference_ids(
    session: Session, coach_id: uuid.UUID, motion: str, limit: int
) -> Sequence[uuid.UUID]:
    statement = (
        select(Reference.id)
        .where(
            Reference.coach_id == coach_id,
            Reference.motion == motion,
            Reference.status == ReferenceStatus.READY,
        )
        .order_by(Reference.updated_at.desc())
        .limit(limit)
    )
    return session.scalars(statement).all()


def session_trials(session: Session, coach_id: uuid.UUID, session_id: uuid.UUID) -> Sequence[Trial]:
    statement = (
        select(Trial)
        .where(Trial.coach_id == coach_id, Trial.session_id == session_id)
        .order_by(Trial.created_at)
    )
    return session.scalars(statement).all()


def job(session: Session, job_id: uuid.UUID) -> Job | None:
    return session.get(Job, job_id)


def claim_job(session: Session, job_id: uuid.UUID, *, lease_s: float, max_attempts: int) -> bool:
    """Move a queued job, or a running one whose heartbeat stopped ``lease_s`` ago (its worker
    died), to running; False if another worker holds it, it is finished, or its attempts are
    spent."""
    stale = now() - timedelta(seconds=lease_s)
    statement = (
        update(Job)
        .where(
            Job.id == job_id,
            Job.attempts < max_attempts,
            or_(
                Job.state == JobState.QUEUED,
                and_(Job.state == JobState.RUNNING, Job.updated_at < stale),
            ),
        )
        .values(state=JobState.RUNNING, attempts=Job.attempts + 1, updated_at=now())
    )
    result = session.execute(statement)
    return bool(getattr(result, "rowcount", 0))


def give_up(session: Session, job_id: uuid.UUID, stale_before: datetime) -> bool:
    """Mark a job failed if it is still running with no heartbeat since ``stale_before``."""
    statement = (
        update(Job)
        .where(Job.id == job_id, Job.state == JobState.RUNNING, Job.updated_at < stale_before)
        .values(state=JobState.FAILED)
    )
    return bool(getattr(session.execute(statement), "rowcount", 0))


def heartbeat(session: Session, job_id: uuid.UUID) -> None:
    session.execute(
        update(Job).where(Job.id == job_id, Job.state == JobState.RUNNING).values(updated_at=now())
    )


def set_progress(session: Session, job_id: uuid.UUID, done: int, total: int) -> None:
    session.execute(
        update(Job)
        .where(Job.id == job_id)
        .values(progress_done=done, progress_total=total, updated_at=now())
    )


def unfinished_jobs(session: Session) -> Sequence[Job]:
    return session.scalars(select(Job).where(Job.state.in_(UNFINISHED))).all()


def mark_dispatched(session: Session, job_id: uuid.UUID, when: datetime | None) -> None:
    # ``updated_at`` is a running job's heartbeat: kept as it is (it has an onupdate).
    statement = update(Job).where(Job.id == job_id)
    session.execute(statement.values(dispatched_at=when, updated_at=Job.updated_at))


def due_jobs(session: Session, *, lease_s: float, redeliver_after_s: float) -> Sequence[Job]:
    """Jobs to hand to the workers again: queued ones never handed over (the hand-off failed)
    or handed over ``redeliver_after_s`` ago and still not claimed (the broker lost them), and
    running ones whose heartbeat stopped ``lease_s`` ago (their worker died)."""
    moment = now()
    statement = select(Job).where(
        or_(
            and_(
                Job.state == JobState.QUEUED,
                or_(
                    Job.dispatched_at.is_(None),
                    Job.dispatched_at < moment - timedelta(seconds=redeliver_after_s),
                ),
            ),
            and_(
                Job.state == JobState.RUNNING,
                Job.updated_at < moment - timedelta(seconds=lease_s),
                # once per lease: a job handed over again waits that long for a worker
                or_(
                    Job.dispatched_at.is_(None),
                    Job.dispatched_at < moment - timedelta(seconds=lease_s),
                ),
            ),
        )
    )
    return session.scalars(statement.order_by(Job.created_at)).all()


def take_for_dispatch(session: Session, job: Job) -> bool:
    """Claim the right to hand ``job`` over (several API processes may sweep at once): True for
    the one whose update found the job as it was read."""
    statement = update(Job).where(Job.id == job.id, Job.state == job.state)
    if job.dispatched_at is None:
        statement = statement.where(Job.dispatched_at.is_(None))
    else:
        statement = statement.where(Job.dispatched_at == job.dispatched_at)
    result = session.execute(statement.values(dispatched_at=now(), updated_at=Job.updated_at))
    return bool(getattr(result, "rowcount", 0))


def trial(session: Session, trial_id: uuid.UUID) -> Trial | None:
    return session.get(Trial, trial_id)


def hold_reference(session: Session, reference: Reference) -> None:
    """Hold ``reference``'s row until this transaction ends (another that asks for it waits),
    and read it afresh: a read, merge and write of it then starts from every write committed
    before, where two at once would each write over the other's. A write to the row takes
    the hold on every database (PostgreSQL's row lock, SQLite's write lock)."""
    session.execute(update(Reference).where(Reference.id == reference.id).values(updated_at=now()))
    session.refresh(reference)


def reference(session: Session, reference_id: uuid.UUID) -> Reference | None:
    return session.get(Reference, reference_id)


def api_key_rows(session: Session, coach_id: uuid.UUID) -> Sequence[ApiKey]:
    return session.scalars(select(ApiKey).where(ApiKey.coach_id == coach_id)).all()


__all__ = [
    "Athlete",
    "PracticeSession",
    "active_job",
    "add",
    "api_key_rows",
    "athlete_rows",
    "claim_job",
    "coach_by_key_digest",
    "delete_athlete_rows",
    "delete_jobs_of",
    "detach_trials",
    "due_jobs",
    "first_job",
    "give_up",
    "heartbeat",
    "job",
    "list_owned",
    "mark_dispatched",
    "owned",
    "recent_reference_ids",
    "reference",
    "references_by_id",
    "session_trials",
    "set_progress",
    "take_for_dispatch",
    "trial",
    "trial_by_idempotency_key",
    "trials_using",
    "unfinished_jobs",
]


def reference_features_version(
    session: Session, coach_id: uuid.UUID, motion: str
) -> tuple[int, Any]:
    """(count, latest update) of a coach's ready references of one motion: changes whenever the
    set of stored features does."""
    from sqlalchemy import func

    statement = select(func.count(), func.max(Reference.updated_at)).where(
        Reference.coach_id == coach_id,
        Reference.motion == motion,
        Reference.status == ReferenceStatus.READY,
    )
    count, latest = session.execute(statement).one()
    return int(count), latest


def reference_features(session: Session, coach_id: uuid.UUID, motion: str) -> Sequence[Any]:
    statement = select(
        Reference.id, Reference.name, Reference.top_features, Reference.motion_features
    ).where(
        Reference.coach_id == coach_id,
        Reference.motion == motion,
        Reference.status == ReferenceStatus.READY,
        Reference.top_features.is_not(None),
    )
    return session.execute(statement).all()


def labelled_references(
    session: Session, coach_id: uuid.UUID, motion: str, size: tuple[int, int]
) -> Sequence[Reference]:
    """The coach's references of ``motion`` at frame ``size``, newest first."""
    return session.scalars(
        select(Reference)
        .where(
            Reference.coach_id == coach_id,
            Reference.motion == motion,
            Reference.width == size[0],
            Reference.height == size[1],
            Reference.folder_key.is_not(None),
        )
        .order_by(Reference.created_at.desc())
        .limit(8)
    ).all()
