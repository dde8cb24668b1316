"""Failed token checks are limited per client address: after N failures in a minute every token
check from that address is 429 with Retry-After (a right token too), other addresses are not
affected, requests without a token are never counted; the pages' token form is covered too."""

from __future__ import annotations

from conftest import data_path
from fastapi.testclient import TestClient
from server_helpers import embedded_env

BASIC = data_path("poseval", "basic")
QUOTA = "/api/v1/challenges/l/tasks/pose-tracking/splits/test/quota"


def test_failed_logins_are_rate_limited_per_client_address(tmp_path):
    with embedded_env(tmp_path, [("l", "pose-tracking", "test", BASIC / "gt", "posetrack")], start_worker=False,
                      failed_logins_per_minute=5) as env:
        wrong = {"Authorization": "Bearer pt_" + "x" * 43}
        right = {"Authorization": f"Bearer {env.user_token}"}
        for _ in range(3):  # no token at all: a 401 that is not a failed login
            assert env.client.get(QUOTA).status_code == 401
        assert [env.client.get(QUOTA, headers=wrong).status_code for _ in range(5)] == [401] * 5
        blocked = env.client.get(QUOTA, headers=wrong)
        assert blocked.status_code == 429, blocked.text
        assert 1 <= int(blocked.headers["retry-after"]) <= 60
        assert "too many failed token checks" in blocked.json()["detail"]
        assert env.client.get(QUOTA, headers=right).status_code == 429  # guessing cannot go on meanwhile
        # The pages' token form shares the limit.
        assert env.client.post("/token", data={"token": "pt_guess"}, follow_redirects=False).status_code == 429
        # Another address is unaffected.
        with TestClient(env.client.app, client=("192.0.2.7", 40000)) as other:
            assert other.get(QUOTA, headers=right).status_code == 200
            assert other.get(QUOTA, headers=wrong).status_code == 401


def test_the_limit_can_be_switched_off(tmp_path):
    with embedded_env(tmp_path, [("l", "pose-tracking", "test", BASIC / "gt", "posetrack")], start_worker=False,
                      failed_logins_per_minute=0) as env:
        wrong = {"Authorization": "Bearer pt_wrong"}
        assert {env.client.get(QUOTA, headers=wrong).status_code for _ in range(30)} == {401}
