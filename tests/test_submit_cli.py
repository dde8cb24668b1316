"""``posetrack-submit`` end to end: the CLI as a subprocess against a live ``posetrack-server
serve`` (embedded SQLite mode, and PostgreSQL + Redis + a real Celery worker), through login ->
validate -> submit -> wait -> results -> leaderboard; invalid submissions (exit 2, every problem
as the server sends it), a server that is down (exit 3), refusals (exit 4), the token file."""

from __future__ import annotations

import csv
import io
import json
import re
import shutil
import stat
import zipfile
from pathlib import Path

import httpx
import pytest
from click.testing import CliRunner
from conftest import data_path
from server_helpers import (
    api_server,
    normalised,
    offline_results,
    run_cli_here,
    server_env,
    shifted_3d,
    submit,
    synth3d_split,
    zip_folder,
)
from submit_cli_helpers import Participant, ok, setup_server

from evaluator.errors import Problem
from server.client.cli import cli as submit_cli


def _invalid_predictions(basic: Path, target: Path) -> Path:
    """Two of the three sequences, one with a wrong keypoints type and a wrong track id, plus a
    README that is not part of a submission."""
    target.mkdir()
    names = sorted(p.name for p in (basic / "pred").glob("*.json"))
    for name in names[:2]:
        shutil.copyfile(basic / "pred" / name, target / name)
    doc = json.loads((target / names[1]).read_text())
    doc["annotations"][0]["keypoints"] = "oops"
    doc["annotations"][1]["track_id"] = "x"
    (target / names[1]).write_text(json.dumps(doc))
    (target / "README.txt").write_text("not a prediction")
    return target


def _problem_lines(stderr: str) -> list[str]:
    return sorted(line.strip() for line in stderr.splitlines() if line.startswith("  error: "))


def _as_lines(errors: list[dict]) -> list[str]:
    return sorted(str(Problem(e["file"], e["path"], e["found"], e["expected"])) for e in errors)


def _submission_id(stderr: str) -> int:
    return int(re.search(r"submission (\d+) accepted", stderr).group(1))


@pytest.fixture(scope="module")
def basic():
    return data_path("poseval", "basic")


# --- embedded server (SQLite + in-process worker) -----------------------------------------------

@pytest.fixture(scope="module")
def embedded(tmp_path_factory, basic):
    data_dir = tmp_path_factory.mktemp("submit-embedded")
    env = server_env(data_dir, embedded="true", write_rate_per_minute=0, daily_quota=20)
    token = setup_server(env, basic)
    admin = run_cli_here(["create-user", "host", "--team", "hosts", "--admin"], env)
    assert admin.returncode == 0, admin.stderr
    body = synth3d_split("body-3d", data_dir / "body3d", seed=2, sequences=2, frames=10)
    for args in (["--challenge", "tight", "--task", "pose-tracking", "--split", "test", str(basic / "gt")],
                 ["--challenge", "three", "--task", "body-3d", "--split", "val", str(body / "gt")]):
        loaded = run_cli_here(["load-gt", *args], env)
        assert loaded.returncode == 0, loaded.stderr
    with api_server(env, data_dir / "api.log", embedded=True) as base:
        yield {"base": base, "token": token, "admin_token": admin.stdout.strip().splitlines()[-1],
               "body_gt": body / "gt"}


@pytest.fixture()
def participant(tmp_path, embedded):
    person = Participant(tmp_path / "home", embedded["base"])
    ok(person.run("login", embedded["base"], "--token-stdin", stdin=embedded["token"] + "\n"))
    return person


def test_login_stores_the_token_in_a_0600_file_and_checks_it(tmp_path, embedded):
    person = Participant(tmp_path / "home")
    person.credentials.parent.mkdir(parents=True)
    person.credentials.write_text("{}")
    person.credentials.chmod(0o644)  # an older, too open file is replaced by a private one
    done = ok(person.run("login", embedded["base"], "--token-stdin", stdin=embedded["token"] + "\n"))
    assert "as alice (team team-a)" in done.stdout
    assert stat.S_IMODE(person.credentials.stat().st_mode) == 0o600
    stored = json.loads(person.credentials.read_text())
    assert stored == {"tokens": {embedded["base"]: embedded["token"]}, "default_url": embedded["base"]}
    assert "alice (team team-a)" in ok(person.run("whoami")).stdout

    wrong = person.run("login", embedded["base"], "--token-stdin", stdin="pt_not-a-token\n")
    assert wrong.returncode == 4 and "HTTP 401" in wrong.stderr and "invalid or revoked token" in wrong.stderr
    assert json.loads(person.credentials.read_text())["tokens"][embedded["base"]] == embedded["token"]  # kept

    # Without XDG_CONFIG_HOME (or with a relative one, which the XDG spec says to ignore): ~/.config.
    for value in ("", "relative/dir"):
        fallback = person.run("login", embedded["base"], "--token-stdin", stdin=embedded["token"] + "\n",
                              env={"XDG_CONFIG_HOME": value})
        ok(fallback)
        home_file = person.home / ".config" / "posetrack-bench" / "credentials.json"
        assert str(home_file) in fallback.stdout and stat.S_IMODE(home_file.stat().st_mode) == 0o600
        assert stat.S_IMODE(home_file.parent.stat().st_mode) == 0o700

    ok(person.run("logout"))
    assert json.loads(person.credentials.read_text()) == {"tokens": {}}
    assert person.run("quota").returncode == 4


def test_env_token_and_url_need_no_config_file(tmp_path, embedded):
    person = Participant(tmp_path / "home")
    done = ok(person.run("quota", env={"POSETRACK_URL": embedded["base"], "POSETRACK_TOKEN": embedded["token"]}))
    assert "conf" in done.stdout and "pose-tracking" in done.stdout
    assert not person.credentials.exists()
    refused = person.run("quota", env={"POSETRACK_URL": embedded["base"], "POSETRACK_TOKEN": "pt_revoked"})
    assert refused.returncode == 4 and "invalid or revoked token" in refused.stderr


def test_login_validate_submit_wait_results_leaderboard(participant, basic, tmp_path):
    listing = ok(participant.run("challenges")).stdout
    assert re.search(r"conf\s+pose-tracking\s+test, val", listing)

    valid = ok(participant.run("validate", str(basic / "pred"), "--task", "pose-tracking", "--challenge", "conf"))
    assert "valid: 3 sequence(s) of pose-tracking" in valid.stdout and "protocol poseval" in valid.stdout
    cached = list((participant.home / "cache" / "posetrack-bench" / "gt").iterdir())
    assert len(cached) == 1 and sorted(p.name for p in cached[0].iterdir()) == \
        sorted(p.name for p in (basic / "gt").glob("*.json"))

    before = json.loads(ok(participant.run("quota", "--challenge", "conf", "--task", "pose-tracking",
                                            "--split", "test", "--json")).stdout)[0]["used_total"]
    done = ok(participant.run("submit", str(basic / "pred"), "--challenge", "conf", "--task", "pose-tracking",
                               "--split", "test", "--method", "cli method", "--progress"))
    submission_id = _submission_id(done.stderr)
    assert re.search(r"upload pred\.zip: 100%", done.stderr), done.stderr  # the progress bar reached the end
    assert f"submission {submission_id}: finished" in done.stderr  # the live status line
    assert "Pose tracking (poseval protocol)" in done.stdout and "MOTA" in done.stdout and "HOTA" in done.stdout
    assert "/challenges/conf?task=pose-tracking&split=test" in done.stdout

    results = json.loads(ok(participant.run("results", str(submission_id), "--json")).stdout)
    assert results == offline_results(basic / "gt", basic / "pred", "poseval", "pose-tracking", tmp_path / "r.json")
    tables = ok(participant.run("results", str(submission_id))).stdout
    assert tables.strip() in done.stdout  # the same tables as at the end of submit
    assert "finished" in ok(participant.run("status", str(submission_id))).stdout

    board = ok(participant.run("leaderboard", "conf", "--task", "pose-tracking", "--split", "test")).stdout
    row = next(line for line in board.splitlines() if line.rstrip().endswith(f" {submission_id}"))
    mota = results["pose_tracking"]["mota"]["total"]
    assert "cli method" in row and "team-a" in row and "*" in row and f"{mota:.1f}" in row
    exported = list(csv.DictReader(io.StringIO(ok(participant.run(
        "leaderboard", "conf", "--task", "pose-tracking", "--split", "test", "--csv")).stdout)))
    mine = next(r for r in exported if r["submission_id"] == str(submission_id))
    assert mine["method_name"] == "cli method" and float(mine["mota"]) == pytest.approx(mota)

    after = json.loads(ok(participant.run("quota", "--json")).stdout)
    test_quota = next(q for q in after if (q["challenge"], q["task"], q["split"]) == ("conf", "pose-tracking", "test"))
    assert test_quota["used_total"] == before + 1
    own = json.loads(ok(participant.run("submissions", "--json")).stdout)
    assert own[0]["id"] == submission_id and own[0]["status"] == "finished"


def test_no_wait_prints_the_id_and_wait_picks_it_up(participant, basic):
    queued = ok(participant.run("submit", str(basic / "pred"), "--challenge", "conf", "--task", "pose-tracking",
                                 "--split", "val", "--method", "later", "--private", "--no-wait"))
    submission_id = int(queued.stdout.strip())
    waited = ok(participant.run("wait", str(submission_id)))
    assert "Pose tracking (poseval protocol)" in waited.stdout
    assert "leaderboard:" not in waited.stdout  # private: not on the board
    board = json.loads(ok(participant.run("leaderboard", "conf", "--task", "pose-tracking", "--split", "val",
                                           "--json")).stdout)
    assert submission_id not in [r["submission_id"] for r in board["rows"]]


def test_invalid_submission_exits_2_with_every_problem_as_the_server_sends_it(participant, embedded, basic, tmp_path):
    bad = _invalid_predictions(basic, tmp_path / "bad")
    quota_before = ok(participant.run("quota", "--json")).stdout

    offline = participant.run("validate", str(bad), "--task", "pose-tracking", "--challenge", "conf")
    uploaded = participant.run("submit", str(bad), "--challenge", "conf", "--task", "pose-tracking",
                               "--split", "test", "--method", "bad")
    server = submit(httpx.Client(timeout=60), embedded["base"], embedded["token"], "conf", "pose-tracking", "test",
                    zip_folder(bad))
    assert server.status_code == 422
    expected = _as_lines(server.json()["errors"])
    assert len(expected) == 3  # two field errors and the missing third sequence
    for done in (offline, uploaded):
        assert done.returncode == 2, done.stderr
        assert _problem_lines(done.stderr) == expected
        assert "note: left out 1 file(s) that are not .json: README.txt" in done.stderr
    assert "HTTP 422: 3 validation error(s) in the submission" in uploaded.stderr
    assert ok(participant.run("quota", "--json")).stdout == quota_before  # an invalid upload uses no quota


def test_archive_rules_are_the_servers(participant, embedded, basic, tmp_path):
    """A hand-made zip with a non-JSON member: the same archive problem offline and online."""
    archive = tmp_path / "mine.zip"
    with zipfile.ZipFile(archive, "w") as bundle:
        for path in sorted((basic / "pred").glob("*.json")):
            bundle.write(path, path.name)
        bundle.writestr("notes.txt", "x")
    offline = participant.run("validate", str(archive), "--task", "pose-tracking", "--challenge", "conf")
    uploaded = participant.run("submit", str(archive), "--challenge", "conf", "--task", "pose-tracking",
                               "--split", "test", "--method", "zip")
    expected = ["error: mine.zip!notes.txt: found file type '.txt'; expected a .json file"]
    for done in (offline, uploaded):
        assert done.returncode == 2 and _problem_lines(done.stderr) == expected, done.stderr


def test_used_up_quota_is_refused_before_uploading(participant, embedded, basic):
    with httpx.Client(timeout=60) as client:
        override = client.put(f"{embedded['base']}/api/v1/admin/teams/team-a/quota",
                              headers={"Authorization": f"Bearer {embedded['admin_token']}"},
                              json={"challenge": "tight", "task": "pose-tracking", "split": "test", "daily": 0,
                                    "total": 10})
        assert override.status_code == 200, override.text
        server = submit(client, embedded["base"], embedded["token"], "tight", "pose-tracking", "test",
                        zip_folder(basic / "pred"))
    assert server.status_code == 429
    done = participant.run("submit", str(basic / "pred"), "--challenge", "tight", "--task", "pose-tracking",
                           "--split", "test", "--method", "m")
    assert done.returncode == 4
    assert f"error: tight/pose-tracking/test: {server.json()['detail']}; nothing was uploaded" in done.stderr
    assert "uploading" not in done.stderr
    shown = ok(participant.run("quota", "--challenge", "tight")).stdout
    assert re.search(r"tight\s+pose-tracking\s+test\s+0/0\s+0/10\s+0", shown), shown


def test_body_3d_validate_submit_results(participant, embedded, tmp_path):
    """The 3D path: the evaluator's 3D validators offline and online, the 3D tables."""
    from evaluator.pose3d.evaluate import evaluate_body3d

    gt = embedded["body_gt"]
    pred = shifted_3d("body-3d", gt, tmp_path / "pred", 10.0)
    ok(participant.run("validate", str(pred), "--task", "body-3d", "--challenge", "three"))
    broken = tmp_path / "broken"
    shutil.copytree(pred, broken)
    first, second = sorted(broken.glob("*.json"))
    second.unlink()
    doc = json.loads(first.read_text())
    doc["frames"][0]["people"] = []
    first.write_text(json.dumps(doc))
    offline = participant.run("validate", str(broken), "--task", "body-3d", "--challenge", "three")
    with httpx.Client(timeout=60) as client:
        server = submit(client, embedded["base"], embedded["token"], "three", "body-3d", "val", zip_folder(broken))
    assert server.status_code == 422
    assert offline.returncode == 2 and _problem_lines(offline.stderr) == _as_lines(server.json()["errors"])
    assert len(_problem_lines(offline.stderr)) >= 2  # the missing person and the missing sequence

    done = ok(participant.run("submit", str(pred), "--challenge", "three", "--task", "body-3d", "--split", "val",
                               "--method", "shifted"))
    assert "body-3d, skeleton h36m17" in done.stdout and "MPJPE mm" in done.stdout
    submission_id = _submission_id(done.stderr)
    results = json.loads(ok(participant.run("results", str(submission_id), "--json")).stdout)
    assert results == normalised(evaluate_body3d(gt, pred, per_sequence=True))
    board = ok(participant.run("leaderboard", "three", "--task", "body-3d", "--split", "val")).stdout
    assert "sorted by mpjpe:asc" in board and f"{results['mpjpe']['total']:.1f}" in board


def test_validate_against_a_local_gt_folder(participant, basic, tmp_path):
    """No server needed: the GT folder and protocol given on the command line."""
    offline = Participant(tmp_path / "offline")
    valid = ok(offline.run("validate", str(basic / "pred"), "--task", "pose-tracking", "--gt", str(basic / "gt"),
                            "--protocol", "poseval"))
    assert "valid: 3 sequence(s)" in valid.stdout
    bad = offline.run("validate", str(_invalid_predictions(basic, tmp_path / "bad")), "--task", "pose-tracking",
                      "--gt", str(basic / "gt"))
    assert bad.returncode == 2 and len(_problem_lines(bad.stderr)) == 3
    neither = offline.run("validate", str(basic / "pred"), "--task", "pose-tracking")
    assert neither.returncode == 2 and "--gt DIR" in neither.stderr


def test_withheld_gt_unknown_split_and_unknown_submission_are_refused(participant, basic):
    withheld = participant.run("validate", str(basic / "pred"), "--task", "pose-tracking", "--challenge", "conf",
                               "--split", "test")
    assert withheld.returncode == 4 and "withheld" in withheld.stderr
    unknown = participant.run("submit", str(basic / "pred"), "--challenge", "nope", "--task", "pose-tracking",
                              "--split", "test", "--method", "x")
    assert unknown.returncode == 4 and "HTTP 404: no split nope/pose-tracking/test" in unknown.stderr
    missing = participant.run("results", "999999")
    assert missing.returncode == 4 and "no submission 999999" in missing.stderr
    bad_sort = participant.run("leaderboard", "conf", "--task", "pose-tracking", "--sort", "nonsense")
    assert bad_sort.returncode == 2 and "error: query: sort: found 'nonsense'" in bad_sort.stderr


def test_every_command_has_help():
    runner = CliRunner()
    assert runner.invoke(submit_cli, ["--help"]).exit_code == 0
    for name in submit_cli.commands:
        result = runner.invoke(submit_cli, [name, "--help"])
        assert result.exit_code == 0 and "Usage:" in result.output, (name, result.output)
        assert submit_cli.commands[name].help, name
