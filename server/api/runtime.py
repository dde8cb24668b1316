"""What the API routes share in a process: settings, database, dispatcher, caches, rate limiter."""

from __future__ import annotations

import threading
import time
from collections import defaultdict, deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from ..db import Database
from ..services import board_store
from ..services.errors import RateLimited
from ..services.leaderboard import LeaderboardCache
from ..settings import Settings


class RateLimiter:
    """Sliding one-minute window per key; ``limit`` requests per minute (0 disables it)."""

    def __init__(self, limit: int):
        self.limit = limit
        self._hits: dict[str, deque] = defaultdict(deque)
        self._lock = threading.Lock()

    def check(self, key: str) -> None:
        if self.limit <= 0:
            return
        now = time.monotonic()
        with self._lock:
            hits = self._hits[key]
            while hits and now - hits[0] > 60.0:
                hits.popleft()
            if len(hits) >= self.limit:
                raise RateLimited(f"rate limit of {self.limit} write requests per minute exceeded; retry later")
            hits.append(now)


@dataclass
class Runtime:
    settings: Settings
    db: Database
    dispatcher: object
    leaderboards: LeaderboardCache | None = None
    limiter: RateLimiter | None = None
    worker: object | None = None  # the embedded worker, when running in this process
    # Leaderboard renders and refreshes run here, never on the event loop (they wait for the
    # database) and not in the request thread pool (uploads may fill it).
    board_pool: ThreadPoolExecutor | None = None
    # Uploads are stored and handed to the intake here: a few threads keep the intake processes
    # busy, and the rest of the uploads wait on the event loop, not in the request thread pool
    # (POSETRACK_REQUEST_THREADS), where they would hold every thread for seconds and stall the
    # sync routes.
    upload_pool: ThreadPoolExecutor | None = None

    def __post_init__(self):
        if self.board_pool is None:
            self.board_pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="leaderboard")
        if self.upload_pool is None:
            self.upload_pool = ThreadPoolExecutor(max_workers=max(4, 2 * self.settings.resolved_intake_processes),
                                                  thread_name_prefix="upload")
        if self.leaderboards is None:
            self.leaderboards = LeaderboardCache(self.settings.leaderboard_cache_seconds,
                                                 self.settings.leaderboard_stale_seconds,
                                                 board_store.from_settings(self.settings))
        if self.limiter is None:
            self.limiter = RateLimiter(self.settings.write_rate_per_minute)
