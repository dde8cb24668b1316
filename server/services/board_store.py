"""Rendered leaderboard bodies shared by every process of a deployment, in Redis.

A body is stored with the ``leaderboard_version`` of its split that it was rendered at; a
process whose database says the split is at version ``v`` takes the stored body only when it
was rendered at ``v`` (the database stays the only source of truth: a missing, older or
unreachable entry means "render it here"). The worker that finishes an evaluation renders the
split's default boards right after its commit (``precompute``), so the API processes fetch one
small value instead of each running the queries and the serialisation under their GIL.

Keys carry a hash of the database URL (several deployments or test databases may share one
Redis) and expire after ``EXPIRE_SECONDS`` (a database recreated under the same URL cannot meet
an old body for long). Writes never replace a newer version (a Lua compare-and-set). Redis
errors are logged and make the store step aside for ``BACKOFF_SECONDS``: reads then render
locally, as a process without a store does.
"""

from __future__ import annotations

import hashlib
import logging
import time

log = logging.getLogger(__name__)

EXPIRE_SECONDS = 600
BACKOFF_SECONDS = 5.0
TIMEOUT_SECONDS = 0.5

# KEYS[1] the board; ARGV version, body, expiry. Stores unless a version >= ARGV[1] is there.
_PUT = """
local current = redis.call('HGET', KEYS[1], 'v')
if current and tonumber(current) >= tonumber(ARGV[1]) then return 0 end
redis.call('HSET', KEYS[1], 'v', ARGV[1], 'b', ARGV[2])
redis.call('EXPIRE', KEYS[1], tonumber(ARGV[3]))
return 1
"""


class SharedBoards:
    """Bodies keyed by (split id, sort key, format), each with the version it shows."""

    def __init__(self, url: str, database_url: str):
        import redis

        self._client = redis.Redis.from_url(url, socket_timeout=TIMEOUT_SECONDS,
                                            socket_connect_timeout=TIMEOUT_SECONDS)
        self._put = self._client.register_script(_PUT)
        self._prefix = "posetrack:board:" + hashlib.sha256(database_url.encode()).hexdigest()[:12]
        self._down_until = 0.0

    def _name(self, key: tuple) -> str:
        split_id, sort, fmt = key
        return f"{self._prefix}:{split_id}:{sort.metric}:{'desc' if sort.descending else 'asc'}:{fmt}"

    def _available(self) -> bool:
        return time.monotonic() >= self._down_until

    def _failed(self, what: str, exc: Exception) -> None:
        self._down_until = time.monotonic() + BACKOFF_SECONDS
        log.warning("shared leaderboard store: %s failed (%s: %s); rendering locally for %g s",
                    what, type(exc).__name__, exc, BACKOFF_SECONDS)

    def get(self, key: tuple, version: int) -> bytes | None:
        """The stored body of ``key`` if it was rendered at ``version``, else None."""
        if not self._available():
            return None
        try:
            stored, body = self._client.hmget(self._name(key), ["v", "b"])
        except Exception as exc:  # noqa: BLE001 - any Redis trouble: render locally
            self._failed("a read", exc)
            return None
        if stored is None or body is None or int(stored) != version:
            return None
        return bytes(body)

    def put(self, key: tuple, version: int, body: bytes) -> bool:
        """Store ``body`` as the board at ``version`` unless a newer one is stored already."""
        if not self._available():
            return False
        try:
            return bool(self._put(keys=[self._name(key)], args=[version, body, EXPIRE_SECONDS]))
        except Exception as exc:  # noqa: BLE001
            self._failed("a write", exc)
            return False


def from_settings(settings) -> SharedBoards | None:
    url = settings.resolved_board_cache_url
    return SharedBoards(url, settings.resolved_database_url) if url else None


def precompute(cache, db, submission_id: int) -> None:
    """Render the default boards (JSON and CSV in the default order) of a submission's split
    with ``cache`` (whose store receives them): called by the worker right after it recorded the
    submission's results, so that API processes find the new body waiting."""
    from sqlalchemy import select

    from ..models import Submission
    from .catalog import split_ref

    with db.read_session() as session:
        split_id = session.scalar(select(Submission.split_id).where(Submission.id == submission_id))
        if split_id is None:
            return
        ref = split_ref(session, split_id)
    for fmt in ("json", "csv"):
        cache.render(db, ref.challenge, ref.task, ref.split, None, fmt)
