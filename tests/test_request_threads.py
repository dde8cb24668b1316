"""Reads never wait for a request thread: a leaderboard read is answered while uploads (or
anything else) hold every thread of the request pool, and uploads are accepted on their own
small pool, so they never fill it. (With 50 uploads each holding a request thread for the whole
intake, ``bench/load.py`` showed leaderboard reads stalled behind them: docs/reliability.md.)"""

from __future__ import annotations

import threading

import anyio.to_thread
import pytest
from conftest import data_path
from server_helpers import embedded_env, submit, wait_status, zip_folder

from server.settings import Settings

BOARD = "/api/v1/challenges/c/leaderboard?task=pose-tracking&split=test"


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    basic = data_path("poseval", "basic")
    gts = [("c", "pose-tracking", "test", basic / "gt", "posetrack")]
    with embedded_env(tmp_path_factory.mktemp("threads"), gts) as environment:
        yield environment


def _in_thread(call, timeout: float = 20.0):
    """``call()`` in a thread; its result, or an AssertionError when it is still waiting."""
    outcome = {}
    thread = threading.Thread(target=lambda: outcome.setdefault("value", call()), daemon=True)
    thread.start()
    thread.join(timeout)
    assert not thread.is_alive(), f"still waiting after {timeout} s"
    return outcome["value"]


def test_a_leaderboard_read_needs_no_request_thread(env):
    portal = env.client.portal
    limiter = portal.call(anyio.to_thread.current_default_thread_limiter)
    holders = [object() for _ in range(int(limiter.total_tokens))]
    for holder in holders:  # every request thread taken, as by uploads waiting on the intake
        portal.call(limiter.acquire_on_behalf_of, holder)
    try:
        assert portal.call(lambda: limiter.available_tokens) == 0
        # sort=... is a body never rendered before: a cache miss, so the route itself runs
        response = _in_thread(lambda: env.client.get(BOARD + "&sort=mota:asc"))
        assert response.status_code == 200 and response.json()["task"] == "pose-tracking"
    finally:
        for holder in holders:
            portal.call(limiter.release_on_behalf_of, holder)


def test_uploads_are_accepted_on_the_upload_pool_not_in_request_threads(env, monkeypatch):
    from server.services import submissions

    threads = []
    accept_upload = submissions.accept_upload

    def recording(*args, **kwargs):
        threads.append(threading.current_thread().name)
        return accept_upload(*args, **kwargs)

    monkeypatch.setattr(submissions, "accept_upload", recording)
    payload = zip_folder(data_path("poseval", "basic", "pred"))
    response = submit(env.client, "", env.user_token, "c", "pose-tracking", "test", payload)
    assert response.status_code == 202, response.text
    assert wait_status(env.client, "", response.json()["id"], token=env.user_token)["status"] == "finished"
    assert len(threads) == 1 and threads[0].startswith("upload"), threads


def test_the_request_pool_has_the_configured_number_of_threads(tmp_path):
    # AnyIO's default is 40; each thread it starts during a burst of uploads stalls the loop
    basic = data_path("poseval", "basic")
    with embedded_env(tmp_path, [("c", "pose-tracking", "test", basic / "gt", "posetrack")],
                      request_threads=3) as environment:
        limiter = environment.client.portal.call(anyio.to_thread.current_default_thread_limiter)
        assert limiter.total_tokens == 3
    assert Settings().request_threads == 6

