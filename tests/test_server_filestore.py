"""The file store (server.filestore): the local directory of one machine, and S3-compatible object
storage tested against moto's real S3 HTTP server (tests/store_helpers.py). A folder is complete
or absent for every reader; an upload is in the store before its row commits, and gone when the
upload is refused."""

from __future__ import annotations

import threading

import pytest
from conftest import data_path
from server_helpers import embedded_env, offline_results, submit, wait_status, zip_folder
from sqlalchemy import func, select
from store_helpers import moto_s3

from server import filestore
from server.models import Submission
from server.settings import SettingsError, get_settings


@pytest.fixture()
def s3(monkeypatch):
    with moto_s3(monkeypatch) as endpoint:
        yield endpoint


def folder_with(root, names=("a.json", "b.json")):
    root.mkdir(parents=True)
    for i, name in enumerate(names):
        (root / name).write_bytes(b'{"n": %d}' % i * (i + 1))
    return root


def s3_store(endpoint, data_dir, **kwargs):
    return filestore.S3Store(endpoint.url(), data_dir, endpoint_url=endpoint.endpoint_url, **kwargs)


def test_local_store_is_the_data_directory(tmp_path):
    folder = folder_with(tmp_path / "submissions" / "abc")
    store = filestore.LocalStore(tmp_path)
    store.publish_folder("submissions/abc")
    assert store.local_folder("submissions/abc") == folder
    store.discard("submissions/abc")
    assert not folder.exists()


@pytest.mark.parametrize("key", ["", "/etc", "gt/../../x", "a\\b"])
def test_keys_outside_the_store_are_refused(tmp_path, key):
    with pytest.raises(ValueError, match="invalid store key"):
        filestore.LocalStore(tmp_path).local_folder(key)


def test_store_setting_must_be_empty_or_an_s3_url(tmp_path):
    assert get_settings(data_dir=tmp_path).store == ""
    with pytest.raises(SettingsError, match="POSETRACK_STORE"):
        get_settings(data_dir=tmp_path, store="/mnt/shared")


def test_a_published_folder_is_fetched_byte_for_byte_on_another_machine(s3, tmp_path):
    source = folder_with(tmp_path / "api" / "gt" / "h-posetrack")
    s3_store(s3, tmp_path / "api").publish_folder("gt/h-posetrack")
    assert s3.keys() == ["posetrack/gt/h-posetrack/.manifest.json", "posetrack/gt/h-posetrack/a.json",
                         "posetrack/gt/h-posetrack/b.json"]
    fetched = s3_store(s3, tmp_path / "worker").local_folder("gt/h-posetrack")
    assert fetched == tmp_path / "worker" / "gt" / "h-posetrack"
    assert {p.name: p.read_bytes() for p in fetched.iterdir()} == {p.name: p.read_bytes() for p in source.iterdir()}
    assert [p.name for p in fetched.parent.iterdir()] == ["h-posetrack"]  # no staging directory left


def test_a_folder_without_its_manifest_is_absent(s3, tmp_path):
    # A publish cut short (the API died between the files and the manifest): nothing is visible.
    folder_with(tmp_path / "api" / "submissions" / "k")
    s3.client().upload_file(str(tmp_path / "api" / "submissions" / "k" / "a.json"), s3.bucket, "posetrack/submissions/k/a.json")
    with pytest.raises(filestore.FolderMissing, match="no complete folder"):
        s3_store(s3, tmp_path / "worker").local_folder("submissions/k")
    assert not (tmp_path / "worker" / "submissions" / "k").exists()


def test_bytes_that_differ_from_the_manifest_are_never_used(s3, tmp_path):
    folder_with(tmp_path / "api" / "submissions" / "k")
    s3_store(s3, tmp_path / "api").publish_folder("submissions/k")
    s3.client().put_object(Bucket=s3.bucket, Key="posetrack/submissions/k/b.json", Body=b'{"n": 9}')
    with pytest.raises(filestore.StoreError, match="differ from the manifest"):
        s3_store(s3, tmp_path / "worker").local_folder("submissions/k")
    assert list((tmp_path / "worker" / "submissions").iterdir()) == []


def test_concurrent_fetches_of_one_folder_agree(s3, tmp_path):
    folder_with(tmp_path / "api" / "gt" / "h", names=[f"{i:03d}.json" for i in range(40)])
    s3_store(s3, tmp_path / "api").publish_folder("gt/h")
    results, errors = [], []

    def fetch():
        try:
            results.append(s3_store(s3, tmp_path / "worker").local_folder("gt/h"))
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=fetch) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == [] and len(set(results)) == 1
    assert sorted(p.name for p in results[0].iterdir()) == [f"{i:03d}.json" for i in range(40)]
    assert [p.name for p in (tmp_path / "worker" / "gt").iterdir()] == ["h"]


def test_discard_removes_a_folder_also_when_its_publish_was_cut_short(s3, tmp_path):
    folder_with(tmp_path / "api" / "submissions" / "done")
    store = s3_store(s3, tmp_path / "api")
    store.publish_folder("submissions/done")
    s3.client().put_object(Bucket=s3.bucket, Key="posetrack/submissions/half/a.json", Body=b"{}")
    store.discard("submissions/done")
    store.discard("submissions/half")
    assert s3.keys() == []


def test_an_unreachable_store_raises_store_error(tmp_path):
    import boto3
    from botocore.config import Config
    from server_helpers import free_port

    endpoint = f"http://127.0.0.1:{free_port()}"
    client = boto3.client("s3", endpoint_url=endpoint, aws_access_key_id="x", aws_secret_access_key="x",
                          region_name="us-east-1", config=Config(retries={"max_attempts": 1}, connect_timeout=1))
    store = filestore.S3Store("s3://bucket/p", tmp_path, endpoint_url=endpoint, client=client)
    with pytest.raises(filestore.StoreError):
        store.local_folder("gt/h")


# --- the server with an S3 store (embedded: one process, the store's bookkeeping observable) --------


@pytest.fixture()
def s3_env(s3, tmp_path):
    basic = data_path("poseval", "basic")
    with embedded_env(tmp_path / "data", [("conf", "pose-tracking", "test", basic / "gt", "poseval")],
                      store=s3.url(), s3_endpoint_url=s3.endpoint_url) as env:
        yield env


def test_gt_and_an_accepted_upload_are_in_the_store(s3, s3_env, tmp_path):
    basic = data_path("poseval", "basic")
    response = submit(s3_env.client, "", s3_env.user_token, "conf", "pose-tracking", "test", zip_folder(basic / "pred"))
    assert response.status_code == 202, response.text
    body = wait_status(s3_env.client, "", response.json()["id"], token=s3_env.user_token)
    assert body["results"] == offline_results(basic / "gt", basic / "pred", "poseval", "pose-tracking", tmp_path / "r.json")
    names = sorted(p.name for p in (basic / "pred").glob("*.json"))
    keys = s3.keys()
    submission = [k for k in keys if k.startswith("posetrack/submissions/")]
    assert sorted(k.rsplit("/", 1)[1] for k in submission) == sorted([".manifest.json", *names])
    assert len([k for k in keys if k.startswith("posetrack/uploads/") and k.endswith(".zip")]) == 1
    assert len([k for k in keys if k.startswith("posetrack/gt/") and k.endswith("/.manifest.json")]) == 1


def test_a_refused_upload_leaves_nothing_in_the_store(s3, s3_env):
    before = s3.keys()
    broken = zip_folder(data_path("poseval", "basic", "pred"))[:-40]
    response = submit(s3_env.client, "", s3_env.user_token, "conf", "pose-tracking", "test", broken)
    assert response.status_code == 422
    assert s3.keys() == before


def test_an_upload_the_store_cannot_take_is_503_and_not_committed(s3, s3_env, monkeypatch):
    store = filestore.store_for(s3_env.settings)

    def unreachable(key):
        raise filestore.StoreError("connection refused")

    monkeypatch.setattr(store, "publish_file", unreachable)
    before = s3.keys()
    response = submit(s3_env.client, "", s3_env.user_token, "conf", "pose-tracking", "test",
                      zip_folder(data_path("poseval", "basic", "pred")))
    assert response.status_code == 503 and "file store" in response.json()["detail"]
    assert s3.keys() == before  # the folder published before the failing file is removed again
    with s3_env.db.read_session() as session:
        assert session.scalar(select(func.count()).select_from(Submission)) == 0
    assert list((s3_env.settings.data_dir / "submissions").iterdir()) == []


def test_a_chord_step_on_another_machine_fetches_its_folders_by_key(s3, tmp_path, monkeypatch):
    from server.worker import celery_app

    for key in ("gt/h", "submissions/p"):
        folder_with(tmp_path / "claimer" / key)
        s3_store(s3, tmp_path / "claimer").publish_folder(key)
    worker = get_settings(data_dir=tmp_path / "chunk-worker", store=s3.url(), s3_endpoint_url=s3.endpoint_url)
    monkeypatch.setattr(celery_app, "settings", worker)
    args = {"evaluation_id": 1, "submission_id": 1, "delivery_id": "d", "protocol": "posetrack",
            "task": "pose-tracking", "num_sequences": 2, "gt_key": "gt/h", "pred_key": "submissions/p",
            "gt_dir": str(tmp_path / "claimer" / "gt" / "h"), "pred_dir": str(tmp_path / "claimer" / "submissions" / "p")}
    plan = celery_app._plan(args)
    assert (plan.gt_dir, plan.pred_dir) == (tmp_path / "chunk-worker" / "gt" / "h", tmp_path / "chunk-worker" / "submissions" / "p")
    assert sorted(p.name for p in plan.pred_dir.iterdir()) == ["a.json", "b.json"]
    merge = celery_app._plan({**args, "gt_key": "gt/other"}, fetch=False)  # the merge step reads no files
    assert merge.gt_dir == tmp_path / "claimer" / "gt" / "h"
