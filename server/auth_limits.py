"""Failed token checks are rate-limited per client address (2,000 wrong tokens at 230/s all got
401 before). After ``failed_logins_per_minute`` failures in a sliding minute, every token check
from that address is answered 429 with ``Retry-After`` (the seconds until the oldest failure
leaves the window) -- a right token too, so guessing cannot go on meanwhile. Successful checks
and requests without a token are never counted.

The address is the TCP peer as the ASGI server reports it. Behind a reverse proxy run uvicorn
with ``--proxy-headers --forwarded-allow-ips=<proxy>`` so that it is the real client's.

:class:`ClientAddress` (ASGI middleware) puts the request's address and the app's limiter in a
context variable; :func:`authenticate` (used by the API's and the pages' token checks) reads it.
"""

from __future__ import annotations

import math
import threading
import time
from collections import defaultdict, deque
from contextvars import ContextVar

from sqlalchemy.orm import Session

from .services import accounts
from .services.accounts import Principal
from .services.errors import RateLimited, Unauthorized

WINDOW = 60.0


class FailedLogins:
    """Failures per address in a sliding ``WINDOW``; ``limit`` 0 disables the limit."""

    def __init__(self, limit: int):
        self.limit = limit
        self._failures: dict[str, deque] = defaultdict(deque)
        self._lock = threading.Lock()
        self._calls = 0

    def check(self, address: str) -> None:
        if self.limit <= 0:
            return
        now = time.monotonic()
        with self._lock:
            failures = self._failures.get(address)
            if failures is None:
                return
            while failures and now - failures[0] > WINDOW:
                failures.popleft()
            if len(failures) >= self.limit:
                wait = max(1, math.ceil(WINDOW - (now - failures[0])))
                raise RateLimited(f"too many failed token checks from {address} ({len(failures)} in the last "
                                  f"{WINDOW:.0f} s, at most {self.limit}); retry in {wait} s", retry_after=wait)

    def failed(self, address: str) -> None:
        if self.limit <= 0:
            return
        now = time.monotonic()
        with self._lock:
            self._failures[address].append(now)
            self._calls += 1
            if self._calls % 1000 == 0:  # forget addresses whose failures all left the window
                for key in [k for k, v in self._failures.items() if not v or now - v[-1] > WINDOW]:
                    del self._failures[key]


CLIENT: ContextVar[tuple[str, FailedLogins] | None] = ContextVar("posetrack_client", default=None)


class ClientAddress:
    def __init__(self, app, limit: int):
        self.app, self.limiter = app, FailedLogins(limit)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        client = scope.get("client")
        token = CLIENT.set((client[0] if client else "unknown", self.limiter))
        try:
            await self.app(scope, receive, send)
        finally:
            CLIENT.reset(token)


def authenticate(session: Session, authorization: str | None) -> Principal:
    """``accounts.authenticate`` behind the failed-login limit of the current request's address."""
    current = CLIENT.get()
    if current is None or not authorization:
        return accounts.authenticate(session, authorization)
    address, limiter = current
    limiter.check(address)
    try:
        return accounts.authenticate(session, authorization)
    except Unauthorized:
        limiter.failed(address)
        raise
