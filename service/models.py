"""ORM models (SQLAlchemy 2 typed declarative). UUID keys, timezone-aware timestamps."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import Mapped, mapped_column, relationship
from sqlalchemy.types import TypeDecorator

from .db import Base
from .states import JobState, ReferenceStatus, TrialStatus


def now() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """A moment stored in UTC and read back timezone-aware on every database (SQLite keeps no
    zone: what it returns is taken as the UTC it was written in)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, _dialect: Dialect) -> datetime | None:
        if value is not None and value.tzinfo is not None:
            value = value.astimezone(UTC)
        return value

    def process_result_value(self, value: datetime | None, _dialect: Dialect) -> datetime | None:
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=UTC)
        return value


def new_id() -> uuid.UUID:
    return uuid.uuid4()


class Timestamped:
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=now)


class Coach(Timestamped, Base):
    __tablename__ = "coach"
    id: Mapped[uuid.UUID] = mapped_column(primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(String(200))
    keys: Mapped[list[ApiKey]] = relationship(back_populates="coach", lazy="raise")


class ApiKey(Timestamped, Base):
    __tablename__ = "api_key"
    id: Mapped[uuid.UUID] = mapped_column(primary_key=True, default=new_id)
    coach_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("coach.id", ondelete="CASCADE"), index=True
    )
    prefix: Mapped[str] = mapped_column(String(16), index=True)
    digest: Mapped[str] = mapped_column(String(64), unique=True)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    coach: Mapped[Coach] = relationship(back_populates="keys", lazy="raise")


class Athlete(Timestamped, Base):
    __tablename__ = "athlete"
    id: Mapped[uuid.UUID] = mapped_column(primary_key=True, default=new_id)
    coach_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("coach.id", ondelete="CASCADE"), index=True
    )
    name: Mapped[str] = mapped_column(String(200))
    handed: Mapped[str | None] = mapped_column(String(8))


class PracticeSession(Timestamped, Base):
    __tablename__ = "practice_session"
    id: Mapped[uuid.UUID] = mapped_column(primary_key=True, default=new_id)
    coach_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("coach.id", ondelete="CASCADE"), index=True
    )
    athlete_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("athlete.id", ondelete="CASCADE"), index=True
    )
    name: Mapped[str] = mapped_column(String(200))


class Reference(Timestamped, Base):
    __tablename__ = "reference"
    #: What a similarity query checks first, whether the coach's set of stored features has
    #: changed (count and latest update of the ready references of a motion), read from the
    #: index alone: a scan of the whole table at 100,000 references before.
    __table_args__ = (
        Index("ix_reference_features_version", "coach_id", "motion", "status", "updated_at"),
    )
    id: Mapped[uuid.UUID] = mapped_column(primary_key=True, default=new_id)
    coach_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("coach.id", ondelete="CASCADE"), index=True
    )
    name: Mapped[str] = mapped_column(String(200))
    motion: Mapped[str] = mapped_column(String(40), default="golf")
    #: processing -> labelling -> tracking -> ready, or failed
    status: Mapped[str] = mapped_column(String(16), default=ReferenceStatus.PROCESSING)
    video_key: Mapped[str] = mapped_column(String(300))
    background_key: Mapped[str | None] = mapped_column(String(300))
    folder_key: Mapped[str | None] = mapped_column(String(300))
    fps: Mapped[float | None] = mapped_column(Float)
    width: Mapped[int | None] = mapped_column(Integer)
    height: Mapped[int | None] = mapped_column(Integer)
    n_frames: Mapped[int | None] = mapped_column(Integer)
    #: Key frames to propose by covering the poses; None: the thesis's threshold rule.
    keyframe_budget: Mapped[int | None] = mapped_column(Integer)
    keyframes: Mapped[list[int] | None] = mapped_column(JSON)
    labels: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    events: Mapped[dict[str, float] | None] = mapped_column(JSON)
    joints_key: Mapped[str | None] = mapped_column(String(300))
    #: Shape vectors for similarity queries (complex64 bytes): the backswing-top pose and the
    #: phase-normalised motion (coach_core.similarity.shape_vector).
    top_features: Mapped[bytes | None] = mapped_column(LargeBinary)
    motion_features: Mapped[bytes | None] = mapped_column(LargeBinary)
    error: Mapped[str | None] = mapped_column(Text)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=now, onupdate=now)


class Trial(Timestamped, Base):
    __tablename__ = "trial"
    __table_args__ = (UniqueConstraint("coach_id", "idempotency_key"),)
    id: Mapped[uuid.UUID] = mapped_column(primary_key=True, default=new_id)
    coach_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("coach.id", ondelete="CASCADE"), index=True
    )
    athlete_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("athlete.id", ondelete="CASCADE"), index=True
    )
    session_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("practice_session.id", ondelete="SET NULL"), index=True
    )
    reference_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("reference.id", ondelete="RESTRICT"), index=True
    )
    idempotency_key: Mapped[str | None] = mapped_column(String(200))
    #: SHA-256 of what the upload asked for (athlete, reference, session, video bytes): a
    #: repeated idempotency key must come with the same request.
    request_digest: Mapped[str | None] = mapped_column(String(64))
    #: queued -> processing -> done, or failed
    status: Mapped[str] = mapped_column(String(16), default=TrialStatus.QUEUED)
    video_key: Mapped[str] = mapped_column(String(300))
    joints_key: Mapped[str | None] = mapped_column(String(300))
    results: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[str | None] = mapped_column(Text)


class Job(Timestamped, Base):
    __tablename__ = "job"
    id: Mapped[uuid.UUID] = mapped_column(primary_key=True, default=new_id)
    coach_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("coach.id", ondelete="CASCADE"), index=True
    )
    #: propose_keyframes, track_reference, analyse_trial
    kind: Mapped[str] = mapped_column(String(32))
    target_id: Mapped[uuid.UUID] = mapped_column(index=True)
    #: queued -> running -> done, or failed
    state: Mapped[str] = mapped_column(String(16), default=JobState.QUEUED, index=True)
    progress_done: Mapped[int] = mapped_column(Integer, default=0)
    progress_total: Mapped[int] = mapped_column(Integer, default=0)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    error: Mapped[str | None] = mapped_column(Text)
    #: When the job was last handed to the workers; None while that has not succeeded (the
    #: dispatcher hands it over again). A running job's ``updated_at`` is its heartbeat.
    dispatched_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: The traceback of a failure, for whoever looks into it (not part of the API).
    traceback: Mapped[str | None] = mapped_column(Text)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=now, onupdate=now)
