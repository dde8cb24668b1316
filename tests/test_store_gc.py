"""``posetrack-server store-gc``: what the file store holds and no row names (an upload published
before a commit that never came, a GT load cut short) is removed once older than the grace
period; whatever a submission or GT version names stays, however old, and the server keeps
evaluating. The local data directory and an S3 bucket (moto's HTTP server) alike."""

from __future__ import annotations

import os
import time

import pytest
from conftest import data_path
from server_helpers import embedded_env, run_cli_here, submit, wait_status, zip_folder
from store_helpers import moto_s3

from server import filestore
from server.services import store_gc

DAY = 86_400.0


def accepted(env) -> int:
    response = submit(env.client, "", env.user_token, "c", "pose-tracking", "test",
                      zip_folder(data_path("poseval", "basic", "pred")))
    assert response.status_code == 202, response.text
    assert wait_status(env.client, "", response.json()["id"], token=env.user_token)["status"] == "finished"
    return response.json()["id"]


def leave(data_dir, key: str, age: float) -> None:
    """An unnamed folder (or a file, for ``uploads/``) written ``age`` seconds ago."""
    path = data_dir / key
    if key.startswith("uploads/"):
        path.write_bytes(b"PK\x05\x06" + bytes(18))
        files = [path]
    else:
        path.mkdir(parents=True)
        files = [path / "000001.json", path / "000002.json"]
        for file in files:
            file.write_text("{}")
    for file in [*files, path]:
        os.utime(file, (time.time() - age, time.time() - age))


def age_everything(data_dir, age: float) -> None:
    for root, folders, files in os.walk(data_dir):
        for name in [*folders, *files]:
            os.utime(os.path.join(root, name), (time.time() - age, time.time() - age))


@pytest.fixture()
def env(tmp_path):
    basic = data_path("poseval", "basic")
    with embedded_env(tmp_path / "data", [("c", "pose-tracking", "test", basic / "gt", "posetrack")]) as environment:
        yield environment


def test_old_unnamed_keys_go_named_and_recent_ones_stay(env):
    data = env.settings.data_dir
    first = accepted(env)
    age_everything(data, 3 * DAY)  # what rows name is old too: naming, not age, keeps it
    old = ["submissions/0f0f-cut-short", "uploads/0f0f-cut-short.zip", "gt/feed-posetrack",
           "uploads/incoming-0f0f.part"]
    for key in old:
        leave(data, key, 2 * DAY)
    leave(data, "submissions/just-published", 60)  # an upload between publish and commit
    orphans = store_gc.find_orphans(env.db, env.settings, DAY)
    assert sorted(o.key for o in orphans) == sorted(old)
    assert all(o.age_seconds >= 2 * DAY - 5 for o in orphans)
    store_gc.remove(env.settings, orphans)
    assert not any((data / key).exists() for key in old)
    assert (data / "submissions" / "just-published").is_dir()
    assert store_gc.find_orphans(env.db, env.settings, DAY) == []
    # the named submission's results are still served, and the GT still evaluates
    assert wait_status(env.client, "", first, token=env.user_token)["status"] == "finished"
    accepted(env)


def test_the_command_lists_with_dry_run_and_removes_without(env):
    data = env.settings.data_dir
    accepted(env)
    leave(data, "submissions/cut-short", 2 * DAY)
    leave(data, "uploads/cut-short.zip", 2 * DAY)
    cli_env = {"POSETRACK_EMBEDDED": "1", "POSETRACK_DATA_DIR": str(data)}
    dry = run_cli_here(["store-gc", "--dry-run"], cli_env)
    assert dry.returncode == 0, dry.stderr
    assert "submissions/cut-short" in dry.stdout and "uploads/cut-short.zip" in dry.stdout
    assert "2 unnamed keys older than 24 h" in dry.stdout and "would remove" in dry.stdout
    assert (data / "submissions" / "cut-short").is_dir()
    done = run_cli_here(["store-gc"], cli_env)
    assert done.returncode == 0, done.stderr
    assert "removed 2" in done.stdout and not (data / "submissions" / "cut-short").exists()
    again = run_cli_here(["store-gc", "--older-than-hours", "0"], cli_env)
    assert again.returncode == 0 and "0 unnamed keys" in again.stdout


def test_a_negative_grace_period_is_refused(env):
    result = run_cli_here(["store-gc", "--older-than-hours", "-1"],
                          {"POSETRACK_EMBEDDED": "1", "POSETRACK_DATA_DIR": str(env.settings.data_dir)})
    assert result.returncode == 2 and "--older-than-hours" in result.stderr


def test_an_s3_bucket_loses_its_unnamed_folders_and_keeps_the_named(tmp_path, monkeypatch):
    basic = data_path("poseval", "basic")
    with moto_s3(monkeypatch) as s3, \
            embedded_env(tmp_path / "data", [("c", "pose-tracking", "test", basic / "gt", "posetrack")],
                         store=s3.url(), s3_endpoint_url=s3.endpoint_url) as env:
        accepted(env)
        named = s3.keys()
        store = filestore.store_for(env.settings)
        leave(env.settings.data_dir, "submissions/cut-short", 0)
        leave(env.settings.data_dir, "uploads/cut-short.zip", 0)
        store.publish_folder("submissions/cut-short")
        store.publish_file("uploads/cut-short.zip")
        assert store_gc.find_orphans(env.db, env.settings, 3600) == []  # just written: within the grace
        orphans = store_gc.find_orphans(env.db, env.settings, 0)
        assert sorted(o.key for o in orphans) == ["submissions/cut-short", "uploads/cut-short.zip"]
        store_gc.remove(env.settings, orphans)
        assert s3.keys() == named
        assert not (env.settings.data_dir / "submissions" / "cut-short").exists()  # nor this machine's copy
        accepted(env)
