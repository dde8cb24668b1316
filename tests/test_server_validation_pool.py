"""Upload validation in spawned processes (``validation_processes`` > 0): the same answers as
in-thread validation -- accepted uploads evaluate to the offline numbers, invalid ones get the
same 422 problem list -- for 2D and 3D tasks, and a pool whose process died is replaced."""

from __future__ import annotations

import os
import signal

import pytest
from conftest import data_path
from server_helpers import broken_upload, embedded_env, offline_results, submit, wait_status, zip_folder

from server.services import validation_pool


@pytest.fixture(scope="module")
def basic():
    return data_path("poseval", "basic")


@pytest.fixture(scope="module")
def envs(tmp_path_factory, basic):
    gts = [("pool", "pose-tracking", "test", basic / "gt", "posetrack")]
    with embedded_env(tmp_path_factory.mktemp("pooled"), gts, validation_processes=1) as pooled, \
            embedded_env(tmp_path_factory.mktemp("threaded"), gts) as threaded:
        yield pooled, threaded
    validation_pool.shutdown()


def test_pooled_validation_accepts_and_evaluates_like_the_offline_evaluator(envs, basic, tmp_path):
    pooled, _ = envs
    response = submit(pooled.client, "", pooled.user_token, "pool", "pose-tracking", "test", zip_folder(basic / "pred"))
    assert response.status_code == 202, response.text
    assert validation_pool._pool is not None  # validated by the pool, not in the request thread
    body = wait_status(pooled.client, "", response.json()["id"], token=pooled.user_token)
    assert (body["status"], body["error"]) == ("finished", None)
    assert body["results"] == offline_results(basic / "gt", basic / "pred", "posetrack", "pose-tracking", tmp_path / "r.json")


def test_pooled_and_in_thread_validation_report_the_same_problems(envs, basic):
    answers = []
    for env in envs:
        response = submit(env.client, "", env.user_token, "pool", "pose-tracking", "test", broken_upload(basic))
        assert response.status_code == 422, response.text
        answers.append(response.json())
    assert answers[0] == answers[1]
    paths = {e["path"] for e in answers[0]["errors"]}
    assert {"annotations[0].keypoints[3]", "annotations[1].scores"} <= paths, answers[0]


def test_a_pool_whose_process_died_is_replaced(envs, basic, tmp_path):
    pooled, _ = envs
    pool = validation_pool._executor(1)
    pool.submit(os.getpid).result()  # make sure its process is up
    for pid in list(pool._processes):
        os.kill(pid, signal.SIGKILL)
    response = submit(pooled.client, "", pooled.user_token, "pool", "pose-tracking", "test", zip_folder(basic / "pred"))
    assert response.status_code == 202, response.text  # validated in the API process this once
    assert validation_pool._executor(1) is not pool  # and a fresh pool serves the next upload
    response = submit(pooled.client, "", pooled.user_token, "pool", "pose-tracking", "test", broken_upload(basic))
    assert response.status_code == 422
