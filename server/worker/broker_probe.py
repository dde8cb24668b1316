"""The broker's reachability for ``/health``, measured in the background.

``/health`` must answer fast whatever Redis does (frozen by SIGSTOP it accepts connections and
never replies): a daemon thread pings every ``interval`` seconds with bounded timeouts and the
request reads the last outcome. The thread stops when nobody asked for a minute.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

FIRST_WAIT = 1.0  # the first /health of a process waits this long for the first ping
IDLE_STOP = 60.0


class BrokerUnavailable(Exception):
    pass


class BrokerProbe:
    def __init__(self, check: Callable[[], None], interval: float = 2.0, timeout: float = 1.0):
        self.check, self.interval, self.timeout = check, interval, timeout
        self._lock = threading.Lock()
        self._answered = threading.Event()
        self._thread: threading.Thread | None = None
        self._asked = 0.0
        self._last: tuple[float, str | None] | None = None  # (monotonic time of the outcome, error or None)

    def status(self) -> str:
        """"ok", or raises :class:`BrokerUnavailable` naming the last error (or the silence)."""
        now = time.monotonic()
        with self._lock:
            self._asked = now
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="broker-probe", daemon=True)
                self._thread.start()
        self._answered.wait(FIRST_WAIT)
        last = self._last
        if last is None:
            raise BrokerUnavailable(f"no answer from the broker within {FIRST_WAIT:g} s")
        at, error = last
        silent = time.monotonic() - at
        if silent > self.interval + 2 * self.timeout + 1:  # the probe itself is stuck
            raise BrokerUnavailable(f"no answer from the broker for {silent:.0f} s")
        if error is not None:
            raise BrokerUnavailable(error)
        return "ok"

    def _run(self) -> None:
        while time.monotonic() - self._asked < IDLE_STOP:
            try:
                self.check()
                error = None
            except Exception as exc:  # noqa: BLE001 - reported by status()
                error = f"{type(exc).__name__}: {exc}"
            self._last = (time.monotonic(), error)
            self._answered.set()
            time.sleep(self.interval)
        with self._lock:
            self._thread = None
