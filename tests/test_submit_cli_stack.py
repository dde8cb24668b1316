"""``posetrack-submit`` against a server that goes down or restarts, and against the production
shape (PostgreSQL + Redis + a real Celery worker): exit 3 with retry advice, ``wait`` riding out a
restart, the whole flow to the leaderboard (the embedded flow is in test_submit_cli.py)."""

from __future__ import annotations

import json
import re
import stat
import subprocess
import sys
import time

import httpx
import pytest
from conftest import data_path
from server_helpers import (
    REPO_ROOT,
    Process,
    api_server,
    celery_worker,
    free_port,
    fresh_board,
    fresh_postgres_database,
    fresh_redis_db,
    offline_results,
    run_cli_here,
    server_env,
)
from submit_cli_helpers import Participant, ok, setup_server


def _submission_id(stderr: str) -> int:
    return int(re.search(r"submission (\d+) accepted", stderr).group(1))


@pytest.fixture(scope="module")
def basic():
    return data_path("poseval", "basic")


def test_server_down_exits_3_with_retry_advice(tmp_path, basic):
    down = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    person = Participant(tmp_path / "home")
    for args in (["challenges"], ["leaderboard", "conf", "--task", "pose-tracking"],
                 ["validate", str(basic / "pred"), "--task", "pose-tracking", "--challenge", "conf"]):
        done = person.run("--url", down, *args)
        assert done.returncode == 3, done.stderr
        assert f"cannot reach {down}" in done.stderr and "retry" in done.stderr
    upload = person.run("--url", down, "submit", str(basic / "pred"), "--challenge", "conf", "--task",
                        "pose-tracking", "--split", "test", "--method", "m", env={"POSETRACK_TOKEN": "pt_x"})
    assert upload.returncode == 3 and f"cannot reach {down}" in upload.stderr


def test_wait_rides_out_a_server_restart(tmp_path, basic):
    """``wait`` started while the server is down finishes once it is back (same port), and gives
    up with exit 3 when the trouble outlasts --patience."""
    data_dir = tmp_path / "data"
    env = server_env(data_dir, embedded="true", write_rate_per_minute=0)
    token = setup_server(env, basic)
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    person = Participant(tmp_path / "home", base)

    def serve(log: str) -> Process:
        server = Process([sys.executable, "-m", "server.cli", "serve", "--embedded", "--port", str(port)], env,
                         tmp_path / log)
        server.wait_for_log("posetrack-server on", timeout=60)
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{base}/health", timeout=1).status_code == 200:
                    return server
            except httpx.TransportError:
                pass
            assert time.monotonic() < deadline, server.log()
            time.sleep(0.1)

    server = serve("first.log")
    try:
        ok(person.run("login", base, "--token-stdin", stdin=token + "\n"))
        submission_id = int(ok(person.run("submit", str(basic / "pred"), "--challenge", "conf", "--task",
                                           "pose-tracking", "--split", "test", "--method", "m", "--no-wait")).stdout)
    finally:
        server.stop()
    gave_up = person.run("wait", str(submission_id), "--patience", "1")
    assert gave_up.returncode == 3 and f"submission {submission_id} is safe on the server" in gave_up.stderr
    waiting = subprocess.Popen([sys.executable, "-m", "server.client.cli", "wait", str(submission_id)], cwd=REPO_ROOT,
                               env=person.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(3)  # the wait meets a closed port first
        server = serve("second.log")
        try:
            out, err = waiting.communicate(timeout=120)
        finally:
            server.stop()
    finally:
        if waiting.poll() is None:
            waiting.kill()
    assert waiting.returncode == 0, err
    assert "server unreachable or failing" in err and f"submission {submission_id}: finished" in err
    assert "Pose tracking (poseval protocol)" in out


# --- PostgreSQL + Redis + Celery worker -----------------------------------------------------------

@pytest.mark.services
def test_celery_stack_submit_to_leaderboard(tmp_path_factory, basic, tmp_path):
    data_dir = tmp_path_factory.mktemp("submit-celery")
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(data_dir, database_url, broker, write_rate_per_minute=0)
        assert run_cli_here(["migrate"], env).returncode == 0
        token = setup_server(env, basic)
        with celery_worker(env, data_dir / "worker.log"), api_server(env, data_dir / "api.log", embedded=False) as base:
            person = Participant(tmp_path / "home")
            ok(person.run("login", base, "--token-stdin", stdin=token + "\n"))
            assert stat.S_IMODE(person.credentials.stat().st_mode) == 0o600
            ok(person.run("validate", str(basic / "pred"), "--task", "pose-tracking", "--challenge", "conf"))
            done = ok(person.run("submit", str(basic / "pred"), "--challenge", "conf", "--task", "pose-tracking",
                                  "--split", "test", "--method", "celery cli"))
            submission_id = _submission_id(done.stderr)
            assert f"submission {submission_id}: finished" in done.stderr
            results = json.loads(ok(person.run("results", str(submission_id), "--json")).stdout)
            assert results == offline_results(basic / "gt", basic / "pred", "poseval", "pose-tracking",
                                              tmp_path / "r.json")
            # served from before the worker's commit for up to the staleness bound
            board = fresh_board(lambda: json.loads(ok(person.run("leaderboard", "conf", "--task", "pose-tracking",
                                                                  "--json")).stdout),
                                lambda found: any(r["submission_id"] == submission_id for r in found["rows"]))
            row = next(r for r in board["rows"] if r["submission_id"] == submission_id)
            assert (row["method_name"], row["team"], row["rank"]) == ("celery cli", "team-a", 1)
            assert row["metrics"]["mota"] == pytest.approx(results["pose_tracking"]["mota"]["total"])
