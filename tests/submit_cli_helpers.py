"""What the ``posetrack-submit`` tests share: a participant with its own config and cache
folders, and a server set up with the conformance GT."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from server_helpers import REPO_ROOT, run_cli_here


class Participant:
    """Runs ``posetrack-submit`` with its own config and cache folders (no POSETRACK_* from the
    test environment leaks in)."""

    def __init__(self, home: Path, url: str | None = None):
        self.home = home
        self.url = url
        self.env = {k: v for k, v in os.environ.items() if not k.startswith(("POSETRACK_", "XDG_"))}
        self.env.update(XDG_CONFIG_HOME=str(home / "config"), XDG_CACHE_HOME=str(home / "cache"),
                        HOME=str(home), PYTHONUNBUFFERED="1")

    @property
    def credentials(self) -> Path:
        return self.home / "config" / "posetrack-bench" / "credentials.json"

    def run(self, *args: str, stdin: str | None = None, env: dict | None = None,
            timeout: float = 180) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "server.client.cli", *args], cwd=REPO_ROOT,
                              env={**self.env, **(env or {})}, input=stdin, capture_output=True, text=True,
                              timeout=timeout)


def ok(done: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert done.returncode == 0, f"exit {done.returncode}\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    return done


def setup_server(env: dict, basic: Path) -> str:
    """A user and the conformance GT as val (downloadable) and test of challenge ``conf``,
    protocol poseval (so ``validate`` has to learn the protocol from the server). The token."""
    created = run_cli_here(["create-user", "alice", "--team", "team-a"], env)
    assert created.returncode == 0, created.stderr
    for split in ("val", "test"):
        loaded = run_cli_here(["load-gt", "--challenge", "conf", "--task", "pose-tracking", "--split", split,
                          "--protocol", "poseval", str(basic / "gt")], env)
        assert loaded.returncode == 0, loaded.stderr
    return created.stdout.strip().splitlines()[-1]
