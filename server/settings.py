"""Server configuration: one pydantic-settings model read from ``POSETRACK_*`` env vars and ``.env``.

``embedded=True`` (or ``--embedded`` on any command) means: SQLite file in ``data_dir`` and an
in-process worker thread instead of Redis + Celery; no external service is needed.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="POSETRACK_", env_file=".env", extra="ignore")

    database_url: str | None = None  # default: sqlite file in data_dir
    broker_url: str = "redis://127.0.0.1:6379/0"
    result_backend_url: str | None = None  # chord bookkeeping; default: broker_url
    data_dir: Path = Path("data")
    embedded: bool = False
    # Where uploads and GT live for every machine (server.filestore): "" = data_dir itself (one
    # machine or a shared volume); "s3://bucket/prefix" = an S3-compatible object store, data_dir
    # then being this machine's local copy. Endpoint of a non-AWS server (MinIO, Ceph, moto):
    store: str = ""
    s3_endpoint_url: str | None = None

    # Upload limits (413 / 422).
    max_upload_bytes: int = 200 * 1024 * 1024
    max_zip_members: int = 5000
    max_uncompressed_bytes: int = 2 * 1024 * 1024 * 1024
    max_compression_ratio: float = 200.0  # per member, uncompressed / compressed

    # Default quotas of a new split, per team (admins override per team).
    daily_quota: int = 5
    total_quota: int = 100

    # Worker limits, checked at start-up: soft < hard < visibility timeout. Celery's hard limit
    # only fires when it is the later one (with soft >= hard a task that ignores the soft limit
    # runs on), and the broker visibility timeout must exceed the hard limit, or Redis would
    # redeliver a message that is still being worked on. A soft limit of 0 means none.
    task_soft_time_limit: float = 1800
    task_hard_time_limit: float = 1900
    broker_visibility_timeout: int = 3600
    # Bounded waits on Redis (broker and result backend), seconds: connecting, and each socket
    # read or write. A frozen Redis then costs a publish at most a few of these (with retries),
    # never a request: uploads publish from the outbox in a background thread.
    broker_connect_timeout: float = 2.0
    broker_socket_timeout: float = 5.0
    # How often a worker looks for messages of dead workers whose visibility timeout expired.
    broker_restore_interval_seconds: int = 60
    # Submissions with more sequences than this are evaluated as a chord over chunks. A chord
    # pays off only with more worker cores than the reduce and transfer overhead costs: on the
    # 2-core reference machine a 170-sequence submission ran 1.2x the offline time as one task
    # and 1.85x as a chord of 6 chunks (bench/server_e2e.py), hence PoseTrack-val size stays whole.
    chord_min_sequences: int = 256
    chord_chunk_sequences: int = 64
    # Outbox rows unpublished for this long are re-sent; running work older than the lease is
    # re-queued by the sweeper.
    outbox_retry_seconds: float = 10.0
    sweep_interval_seconds: float = 15.0
    running_lease_seconds: int = 2000
    # Queued work whose message was published this long ago without being claimed is published
    # again (new delivery id): the broker lost it (e.g. Redis restarted without persistence).
    # Duplicates are harmless (claims are idempotent); keep it above the usual queue wait.
    queued_republish_seconds: float = 3600.0

    # Uploads are stored, unpacked, validated and committed in this many spawned processes per
    # API process (server/api/intake.py): the serving process only receives them, so its reads
    # never wait behind an upload's GIL-holding work. 0: in the request's thread. The embedded
    # deployment always takes them in-thread (its in-process worker reuses the request's parse).
    intake_processes: int = Field(default=1, ge=0)
    # CPU priority of the intake processes below the serving one (os.nice increment; 0 = same).
    intake_nice: int = Field(default=10, ge=0, le=19)
    # CPU priority of Celery worker processes (os.nice increment at worker start; 0 = unchanged):
    # on a machine shared with the API, evaluations then yield the cores to reads.
    worker_nice: int = Field(default=0, ge=0, le=19)
    # With in-thread intake only: validation in this many spawned processes per API process
    # (0: in the request's thread, which holds the GIL while it parses).
    validation_processes: int = Field(default=0, ge=0)

    # Threads of an API process's request pool (sync routes and dependencies; AnyIO's default is
    # 40). Its work holds the GIL, so more threads add no throughput but each one started during
    # a burst stalls the event loop; requests beyond it wait on the loop for a thread.
    request_threads: int = Field(default=6, ge=1)

    # A cached leaderboard is served without a look at the database for this many seconds; then
    # its version is re-checked in the background, and the previous body is served meanwhile
    # (readers do not wait for the re-check) -- but never a body whose version was read
    # more than leaderboard_stale_seconds ago: a change committed by any process (a worker
    # finishing, another API process) shows on every API process's board within that bound.
    leaderboard_cache_seconds: float = Field(default=0.5, ge=0)
    leaderboard_stale_seconds: float = 2.0
    # Rendered boards shared by the processes of a deployment (Redis): the worker that finishes
    # an evaluation renders the board once and every API process fetches the body instead of
    # rendering it. Unset: the broker's Redis (Celery deployment), none embedded; "off": none.
    board_cache_url: str | None = None

    # Simple per-token request rate limit on write routes (requests per minute; 0 = off).
    write_rate_per_minute: int = 60
    # Failed token checks per client address and minute before 429 with Retry-After (0 = off).
    failed_logins_per_minute: int = 20

    demo_host: str = "127.0.0.1"
    demo_port: int = 8000

    token_bytes: int = Field(default=32, ge=16)  # API token entropy

    @model_validator(mode="after")
    def _time_limits_in_order(self) -> Settings:
        soft, hard, visible = self.task_soft_time_limit, self.task_hard_time_limit, self.broker_visibility_timeout
        problems = []
        if hard <= 0:
            problems.append(f"POSETRACK_TASK_HARD_TIME_LIMIT is {hard:g}; expected a positive number of seconds")
        if soft < 0:
            problems.append(f"POSETRACK_TASK_SOFT_TIME_LIMIT is {soft:g}; expected 0 (none) or a positive number")
        elif soft and soft >= hard:
            problems.append(f"POSETRACK_TASK_SOFT_TIME_LIMIT ({soft:g} s) is not below POSETRACK_TASK_HARD_TIME_LIMIT "
                            f"({hard:g} s); expected soft < hard (Celery ignores a hard limit that is not the later one)")
        if hard >= visible:
            problems.append(f"POSETRACK_TASK_HARD_TIME_LIMIT ({hard:g} s) is not below POSETRACK_BROKER_VISIBILITY_TIMEOUT "
                            f"({visible} s); expected hard < visibility timeout (Redis would hand a running task "
                            "to a second worker)")
        if self.leaderboard_stale_seconds < self.leaderboard_cache_seconds:
            problems.append(f"POSETRACK_LEADERBOARD_STALE_SECONDS ({self.leaderboard_stale_seconds:g} s) is below "
                            f"POSETRACK_LEADERBOARD_CACHE_SECONDS ({self.leaderboard_cache_seconds:g} s); expected "
                            "cache <= stale (the bound includes the time a body is served unchecked)")
        if self.broker_connect_timeout <= 0 or self.broker_socket_timeout <= 0:
            problems.append("POSETRACK_BROKER_CONNECT_TIMEOUT and POSETRACK_BROKER_SOCKET_TIMEOUT must be positive")
        if self.store and not (self.store.startswith("s3://") and self.store[5:].strip("/")):
            problems.append(f"POSETRACK_STORE is {self.store!r}; expected empty (the data directory) or s3://bucket[/prefix]")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    @property
    def resolved_database_url(self) -> str:
        if self.database_url and not self.embedded:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'posetrack.sqlite3').resolve()}"

    @property
    def resolved_intake_processes(self) -> int:
        return 0 if self.embedded else self.intake_processes

    @property
    def resolved_board_cache_url(self) -> str | None:
        """The Redis URL of the shared board bodies, or None (each process renders its own)."""
        if self.embedded or self.board_cache_url == "off":
            return None
        url = self.board_cache_url or self.broker_url
        return url if url.startswith(("redis://", "rediss://", "unix://")) else None

    @property
    def resolved_result_backend(self) -> str:
        return self.result_backend_url or self.broker_url

    def ensure_dirs(self) -> None:
        for sub in ("uploads", "submissions", "gt"):
            (self.data_dir / sub).mkdir(parents=True, exist_ok=True)


class SettingsError(ValueError):
    """Invalid configuration, with every problem in one readable message (no pydantic dump)."""


def get_settings(**overrides) -> Settings:
    """Fresh settings from the environment, with command-line overrides applied."""
    from pydantic import ValidationError

    try:
        return Settings(**{k: v for k, v in overrides.items() if v is not None})
    except ValidationError as exc:
        lines = []
        for error in exc.errors():
            where = ".".join(str(part) for part in error.get("loc", ()))
            message = error.get("msg", "").removeprefix("Value error, ")
            lines.append(f"POSETRACK_{where.upper()}: {message}" if where else message)
        raise SettingsError("invalid settings: " + "; ".join(lines)) from None
