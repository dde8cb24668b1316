"""Own, killable service instances for the fault tests: a ``redis-server`` and a PostgreSQL
cluster started on free loopback ports in a temporary directory. The machine's Redis and
PostgreSQL are never touched; only these processes (by pid / data directory) are stopped."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
from server_helpers import free_port


class OwnRedis:
    """redis-server without persistence: a kill loses every queued message, like a crash."""

    def __init__(self, directory: Path):
        self.binary = shutil.which("redis-server")
        if self.binary is None:
            pytest.skip("redis-server is not installed (apt-get install -y redis-server; scripts/test then starts "
                        "the machine's Redis via scripts/services, and these tests start their own)")
        self.directory, self.port, self.popen = directory, free_port(), None
        self.url = f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        self.popen = subprocess.Popen([self.binary, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
                                       "--appendonly", "no", "--dir", str(self.directory)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        import redis

        deadline = time.monotonic() + 10
        while True:
            try:
                redis.Redis(host="127.0.0.1", port=self.port, socket_timeout=0.5).ping()
                return
            except redis.ConnectionError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def kill(self) -> None:
        if self.popen is not None and self.popen.poll() is None:
            self.popen.send_signal(signal.SIGKILL)
            self.popen.wait(10)

    def queued(self, queue: str = "posetrack") -> int:
        import redis

        return redis.Redis(host="127.0.0.1", port=self.port).llen(queue)

    def unacked(self) -> int:
        """Messages a worker took and has not acknowledged (kombu's Redis transport keeps them in
        the ``unacked`` hash until the ack)."""
        import redis

        return redis.Redis(host="127.0.0.1", port=self.port).hlen("unacked")


class OwnPostgres:
    """A throw-away PostgreSQL cluster (initdb + pg_ctl) run as the ``postgres`` system user when
    the tests run as root (PostgreSQL refuses to run as root)."""

    def __init__(self):
        bins = sorted(Path("/usr/lib/postgresql").glob("*/bin/pg_ctl"))
        if not bins:
            pytest.skip("PostgreSQL server binaries (/usr/lib/postgresql/*/bin) are not installed (apt-get install -y "
                        "postgresql; scripts/test then starts the cluster via scripts/services)")
        self.bin = bins[-1].parent
        self.prefix: list[str] = []
        if os.geteuid() == 0:
            if shutil.which("runuser") is None:
                pytest.skip("running as root without runuser (util-linux): cannot start PostgreSQL as a non-root user")
            self.prefix = ["runuser", "-u", "postgres", "--"]
        # Directly under /tmp: pytest's tmp folders are private to root, which postgres cannot enter.
        self.root = Path(tempfile.mkdtemp(prefix="posetrack-pg-"))
        self.data = self.root / "pgdata"
        self.port = free_port()
        self.url = f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/postgres"
        if self.prefix:
            shutil.chown(self.root, "postgres", "postgres")
        self._run("initdb", "-D", str(self.data), "-A", "trust", "-U", "postgres", "--no-sync")

    def _run(self, tool: str, *args: str) -> None:
        done = subprocess.run([*self.prefix, str(self.bin / tool), *args], capture_output=True, text=True, timeout=60)
        if done.returncode != 0:
            pytest.fail(f"{tool} {' '.join(args)} failed: {done.stderr[-500:]}")

    def start(self) -> None:
        options = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off"
        self._run("pg_ctl", "-D", str(self.data), "-o", options, "-l", str(self.root / "postgres.log"), "-w", "start")

    def stop(self) -> None:
        """Immediate shutdown: connections are cut as in a crash."""
        subprocess.run([*self.prefix, str(self.bin / "pg_ctl"), "-D", str(self.data), "-m", "immediate", "stop"],
                       capture_output=True, timeout=60)

    def remove(self) -> None:
        self.stop()
        shutil.rmtree(self.root, ignore_errors=True)
