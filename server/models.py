"""SQLAlchemy 2 models. The schema is created and changed only by the Alembic migrations in
``migrations/``; ``Base.metadata`` is their autogenerate target, never ``create_all``.

Timestamps are stored in UTC (naive on SQLite, so read them through :func:`as_utc`).
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy import false as sa_false
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from .tasks import TASK_NAMES

# Deterministic constraint names, so migrations can drop and batch-alter them on every backend.
NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

TASK_KINDS = TASK_NAMES  # server/tasks.py defines what each task is
SPLIT_NAMES = ("val", "test")
PROTOCOLS = ("posetrack", "poseval")
STATUSES = ("queued", "running", "finished", "failed", "cancelled")
# An evaluation (never a submission) may also be "pending": a rescore waiting for idle capacity.
ACTIVE_STATUSES = ("queued", "running")
TERMINAL_STATUSES = ("finished", "failed", "cancelled")


def utcnow() -> datetime:
    return datetime.now(UTC)


def as_utc(moment: datetime | None) -> datetime | None:
    if moment is None or moment.tzinfo is not None:
        return moment
    return moment.replace(tzinfo=UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class Team(Base):
    __tablename__ = "teams"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class User(Base):
    __tablename__ = "users"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    team_id: Mapped[int] = mapped_column(ForeignKey("teams.id"))
    is_admin: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    team: Mapped[Team] = relationship()


class ApiToken(Base):
    """Only the SHA-256 of a token is stored; the token itself is shown once, at creation."""

    __tablename__ = "api_tokens"
    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    prefix: Mapped[str] = mapped_column(String(12))  # first characters, to recognise a token
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    user: Mapped[User] = relationship()


class Challenge(Base):
    __tablename__ = "challenges"
    id: Mapped[int] = mapped_column(primary_key=True)
    slug: Mapped[str] = mapped_column(String(100), unique=True)
    title: Mapped[str] = mapped_column(String(200))
    description: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    tasks: Mapped[list[Task]] = relationship(back_populates="challenge", order_by="Task.kind")


class Task(Base):
    __tablename__ = "tasks"
    __table_args__ = (UniqueConstraint("challenge_id", "kind"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    challenge_id: Mapped[int] = mapped_column(ForeignKey("challenges.id"))
    kind: Mapped[str] = mapped_column(String(40))  # one of TASK_KINDS
    challenge: Mapped[Challenge] = relationship(back_populates="tasks")
    splits: Mapped[list[Split]] = relationship(back_populates="task", order_by="Split.name")


class Split(Base):
    __tablename__ = "splits"
    __table_args__ = (UniqueConstraint("task_id", "name"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    task_id: Mapped[int] = mapped_column(ForeignKey("tasks.id"))
    name: Mapped[str] = mapped_column(String(20))  # "val" (GT downloadable) or "test" (withheld)
    gt_public: Mapped[bool] = mapped_column(Boolean, default=False)
    daily_quota: Mapped[int] = mapped_column(Integer)
    total_quota: Mapped[int] = mapped_column(Integer)
    # Bumped whenever a leaderboard row may change; lets every process cache leaderboards.
    leaderboard_version: Mapped[int] = mapped_column(Integer, default=0)
    task: Mapped[Task] = relationship(back_populates="splits")


class GtVersion(Base):
    __tablename__ = "gt_versions"
    __table_args__ = (UniqueConstraint("split_id", "content_hash", "protocol"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    split_id: Mapped[int] = mapped_column(ForeignKey("splits.id"), index=True)
    content_hash: Mapped[str] = mapped_column(String(64))  # sha256 over sorted file bytes
    protocol: Mapped[str] = mapped_column(String(20))  # "posetrack" or "poseval"
    storage_dir: Mapped[str] = mapped_column(String(500))  # relative to data_dir
    num_sequences: Mapped[int] = mapped_column(Integer)
    is_current: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Submission(Base):
    __tablename__ = "submissions"
    __table_args__ = (Index("ix_submissions_team_split_created", "team_id", "split_id", "created_at"),
                      Index("ix_submissions_team_idempotency_key", "team_id", "idempotency_key", unique=True))
    id: Mapped[int] = mapped_column(primary_key=True)
    split_id: Mapped[int] = mapped_column(ForeignKey("splits.id"), index=True)
    team_id: Mapped[int] = mapped_column(ForeignKey("teams.id"))
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"))
    # Method card.
    method_name: Mapped[str] = mapped_column(String(200))
    description: Mapped[str] = mapped_column(Text, default="")
    paper_url: Mapped[str] = mapped_column(String(500), default="")
    code_url: Mapped[str] = mapped_column(String(500), default="")
    extra_data: Mapped[str] = mapped_column(Text, default="")  # extra training data used
    is_baseline: Mapped[bool] = mapped_column(Boolean, default=False)
    is_public: Mapped[bool] = mapped_column(Boolean, default=True)
    hidden: Mapped[bool] = mapped_column(Boolean, default=False)  # set by admins
    # Lifecycle (STATUSES); "uploaded" and "validated" happen inside the upload request.
    status: Mapped[str] = mapped_column(String(20), default="queued")
    error: Mapped[str | None] = mapped_column(Text)
    upload_dir: Mapped[str] = mapped_column(String(500))  # relative to data_dir
    upload_sha256: Mapped[str] = mapped_column(String(64))
    num_sequences: Mapped[int] = mapped_column(Integer)
    # The upload's Idempotency-Key header: a retry with the same key gets this submission back
    # (unique per team; NULL for uploads without one).
    idempotency_key: Mapped[str | None] = mapped_column(String(200))
    # The evaluation shown on leaderboards; no FK constraint, which would make the two tables
    # a cycle that SQLite migrations cannot create.
    current_evaluation_id: Mapped[int | None] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    split: Mapped[Split] = relationship()
    team: Mapped[Team] = relationship()


class Evaluation(Base):
    """One evaluation of a submission against one GT version with one evaluator version."""

    __tablename__ = "evaluations"
    __table_args__ = (
        UniqueConstraint("submission_id", "gt_version_id", "evaluator_version"),
        # The sweeper looks for running work whose lease has expired.
        Index("ix_evaluations_status_lease", "status", "lease_expires_at"),
    )
    id: Mapped[int] = mapped_column(primary_key=True)
    submission_id: Mapped[int] = mapped_column(ForeignKey("submissions.id"), index=True)
    gt_version_id: Mapped[int] = mapped_column(ForeignKey("gt_versions.id"))
    evaluator_version: Mapped[str] = mapped_column(String(40))
    status: Mapped[str] = mapped_column(String(20), default="queued")
    error: Mapped[str | None] = mapped_column(Text)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    claimed_by: Mapped[str | None] = mapped_column(String(100))  # queue delivery id
    lease_expires_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    results_json: Mapped[str | None] = mapped_column(Text)  # the evaluator's JSON, NaN as null
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # Liveness of a running claim (services/evaluation/liveness.py): the worker's last heartbeat;
    # for a chord, its chunk count, the chunks finished and the broker's run id at launch.
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    chunks_total: Mapped[int | None] = mapped_column(Integer)
    chunks_done: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    broker_run_id: Mapped[str | None] = mapped_column(String(64))
    # Made by an automatic rescore (services/evaluation/rescore.py), not by an upload.
    is_rescore: Mapped[bool] = mapped_column(Boolean, default=False, server_default=sa_false())


class RescoreControl(Base):
    """One row (id 1): whether automatic rescoring is paused, by whom and since when."""

    __tablename__ = "rescore_control"
    id: Mapped[int] = mapped_column(primary_key=True)
    paused: Mapped[bool] = mapped_column(Boolean, default=False)
    changed_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    changed_by: Mapped[str | None] = mapped_column(String(100))


class ResultRow(Base):
    """One number of an evaluation: ``metric`` (e.g. "pose_estimation.ap"), ``joint`` ("total")."""

    __tablename__ = "results"
    __table_args__ = (UniqueConstraint("evaluation_id", "metric", "joint"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    evaluation_id: Mapped[int] = mapped_column(ForeignKey("evaluations.id"))
    metric: Mapped[str] = mapped_column(String(100))
    joint: Mapped[str] = mapped_column(String(40))
    value: Mapped[float | None] = mapped_column(Float)  # NULL is NaN


class QuotaOverride(Base):
    __tablename__ = "quota_overrides"
    __table_args__ = (UniqueConstraint("team_id", "split_id"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    team_id: Mapped[int] = mapped_column(ForeignKey("teams.id"))
    split_id: Mapped[int] = mapped_column(ForeignKey("splits.id"))
    daily_quota: Mapped[int] = mapped_column(Integer)
    total_quota: Mapped[int] = mapped_column(Integer)


class OutboxMessage(Base):
    """A queue message written in the same transaction as the state it announces (outbox)."""

    __tablename__ = "outbox"
    id: Mapped[int] = mapped_column(primary_key=True)
    evaluation_id: Mapped[int] = mapped_column(ForeignKey("evaluations.id"), index=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    published_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), index=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    last_error: Mapped[str | None] = mapped_column(Text)


class AuditEntry(Base):
    __tablename__ = "audit_log"
    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    actor_user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    action: Mapped[str] = mapped_column(String(60))
    target: Mapped[str] = mapped_column(String(200))
    detail: Mapped[str] = mapped_column(Text, default="{}")  # JSON
