"""``posetrack-server`` commands: migrate, create-user, load-gt, and ``serve --embedded`` over real
HTTP (uvicorn subprocess, SQLite, in-process worker), which applies migrations on start."""

from __future__ import annotations

import sys

import httpx
import pytest
from conftest import data_path
from server_helpers import api_server, offline_results, run_cli, server_env, submit, wait_status, zip_folder


@pytest.fixture
def env(tmp_path):
    environment = server_env(tmp_path / "data")
    environment["POSETRACK_EMBEDDED"] = "true"
    return environment


def test_migrate_reports_the_head_revision(env):
    done = run_cli(["migrate"], env)
    assert (done.returncode, done.stdout.strip()) == (0, "database at revision 0004")


def test_migrate_downgrade_to_base(env):
    run_cli(["migrate"], env)
    done = run_cli(["migrate", "--downgrade", "base"], env)
    assert (done.returncode, done.stdout.strip()) == (0, "database at revision base")


def test_create_user_prints_the_token_alone_on_the_last_line(env, tmp_path):
    done = run_cli(["create-user", "dora", "--team", "team-d", "--admin"], env)
    assert done.returncode == 0, done.stderr
    token = done.stdout.rstrip("\n").splitlines()[-1]
    assert token.startswith("pt_") and len(token) == 46 and " " not in token
    from server.db import Database
    from server.services import accounts

    db = Database(f"sqlite:///{tmp_path / 'data' / 'posetrack.sqlite3'}")
    with db.read_session() as session:
        principal = accounts.authenticate(session, f"Bearer {token}")
    assert (principal.user_name, principal.team_name, principal.is_admin) == ("dora", "team-d", True)
    db.dispose()


def test_create_user_twice_fails_with_a_message(env):
    run_cli(["create-user", "eve", "--team", "t"], env)
    done = run_cli(["create-user", "eve", "--team", "t"], env)
    assert done.returncode == 1
    assert done.stderr.strip() == "error: user 'eve' already exists"


def test_load_gt_with_broken_files_exits_2_and_names_each_problem(env, tmp_path):
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "a.json").write_text("{not json")
    (folder / "b.json").write_text("[]")
    done = run_cli(["load-gt", "--challenge", "c", "--task", "pose-tracking", "--split", "test", str(folder)], env)
    assert done.returncode == 2
    problem_lines = [line for line in done.stderr.splitlines() if line.startswith("  error: ")]
    assert len(problem_lines) == 2
    assert "a.json" in problem_lines[0] and "b.json" in problem_lines[1]


def test_load_gt_creates_the_split_and_is_idempotent_on_identical_files(env):
    gt = data_path("poseval", "basic", "gt")
    args = ["load-gt", "--challenge", "c1", "--task", "pose-tracking", "--split", "val", "--protocol", "poseval", str(gt)]
    first = run_cli(args, env)
    second = run_cli(args, env)
    assert first.returncode == second.returncode == 0
    assert first.stdout == second.stdout
    assert first.stdout.startswith("c1/pose-tracking/val: GT ") and "(3 sequences, protocol poseval)" in first.stdout


def test_serve_embedded_migrates_on_start_and_evaluates_uploads(env, tmp_path):
    basic = data_path("poseval", "basic")
    with api_server(env, tmp_path / "api.log", embedded=True) as base:
        # The schema exists now: created by serve itself.
        token = run_cli(["create-user", "fay", "--team", "t"], env).stdout.strip().splitlines()[-1]
        assert run_cli(["load-gt", "--challenge", "c", "--task", "pose-estimation", "--split", "test",
                        str(basic / "gt")], env).returncode == 0
        with httpx.Client(timeout=30) as client:
            assert client.get(f"{base}/health").json() == {"status": "ok", "database": "ok", "broker": "embedded"}
            response = submit(client, base, token, "c", "pose-estimation", "test", zip_folder(basic / "pred"))
            body = wait_status(client, base, response.json()["id"], token=token)
    expected = offline_results(basic / "gt", basic / "pred", "posetrack", "pose-estimation", tmp_path / "r.json")
    assert body["results"] == expected


def test_serve_refuses_an_unmigrated_database_outside_embedded_mode(tmp_path):
    env = server_env(tmp_path / "data", database_url=f"sqlite:///{tmp_path / 'plain.sqlite3'}")
    done = run_cli(["serve", "--port", "1"], env, timeout=60)
    assert done.returncode == 1
    assert "database schema is not at the latest revision; run `posetrack-server migrate`" in done.stderr


def test_standalone_embedded_worker_picks_up_queued_submissions(tmp_path):
    from fastapi.testclient import TestClient
    from server_helpers import Process, make_settings, prepare_database

    from server.api.app import create_app

    basic = data_path("poseval", "basic")
    settings = make_settings(tmp_path / "data")
    db, _, user_token, _ = prepare_database(settings, [("w", "pose-estimation", "test", basic / "gt", "posetrack")])
    with TestClient(create_app(settings, start_worker=False)) as client:
        response = submit(client, "", user_token, "w", "pose-estimation", "test", zip_folder(basic / "pred"))
        env = server_env(tmp_path / "data")
        env["POSETRACK_EMBEDDED"] = "true"
        worker = Process([sys.executable, "-m", "server.cli", "worker"], env, tmp_path / "worker.log")
        try:
            body = wait_status(client, "", response.json()["id"], token=user_token, timeout=60)
        finally:
            worker.stop()
    assert (body["status"], body["error"]) == ("finished", None)
    db.dispose()
