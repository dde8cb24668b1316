"""Leaderboards are sent gzip-compressed to clients that accept it (browsers, httpx, curl
--compressed), compressed once per body off the event loop, from the cache and from the route
alike; the same bytes decoded as sent uncompressed to everyone else."""

from __future__ import annotations

import gzip

import pytest
from conftest import data_path
from server_helpers import embedded_env, submit, wait_status, zip_folder

from server.headers import accepts_gzip

BOARD = "/api/v1/challenges/c/leaderboard"


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    basic = data_path("poseval", "basic")
    with embedded_env(tmp_path_factory.mktemp("encoding"), [("c", "pose-tracking", "test", basic / "gt",
                                                              "posetrack")]) as environment:
        response = submit(environment.client, "", environment.user_token, "c", "pose-tracking", "test",
                          zip_folder(basic / "pred"))
        assert wait_status(environment.client, "", response.json()["id"],
                           token=environment.user_token)["status"] == "finished"
        yield environment


@pytest.mark.parametrize("value,expected", [
    ("gzip", True), ("gzip, deflate, br", True), ("deflate, gzip;q=0.5", True), ("*", True), ("x-gzip", True),
    ("GZIP", True), (None, False), ("", False), ("identity", False), ("br", False), ("gzip;q=0", False),
    ("*, gzip;q=0", False), ("gzip;q=0.0, *;q=1", False), ("gzip;q=bad", False), ("*;q=0", False),
])
def test_accept_encoding(value, expected):
    assert accepts_gzip(value) is expected


@pytest.mark.parametrize("params", [{"task": "pose-tracking", "split": "test"},  # ServingApp's cache hit
                                    {"task": "pose-tracking", "split": "test", "format": "csv"},
                                    {"split": "test", "sort": "motp:asc"}])  # no task: always the route
def test_gzip_when_accepted_identity_otherwise_same_content(env, params):
    plain = env.client.get(BOARD, params=params, headers={"Accept-Encoding": "identity"})
    plain_again = env.client.get(BOARD, params=params, headers={"Accept-Encoding": "identity"})
    packed = env.client.get(BOARD, params=params, headers={"Accept-Encoding": "gzip"})
    packed_again = env.client.get(BOARD, params=params, headers={"Accept-Encoding": "gzip, deflate"})
    for response in (plain, plain_again, packed, packed_again):
        assert response.status_code == 200, response.text
        assert response.headers["vary"] == "Accept-Encoding"
        assert response.headers["x-content-type-options"] == "nosniff"
    assert "content-encoding" not in plain.headers and "content-encoding" not in plain_again.headers
    assert packed.headers["content-encoding"] == "gzip" == packed_again.headers["content-encoding"]
    # httpx decodes gzip: the content is what the uncompressed response carries, byte for byte
    assert packed.content == plain.content == plain_again.content == packed_again.content
    assert int(packed.headers["content-length"]) < len(plain.content) == int(plain.headers["content-length"])
    if params.get("format") == "csv":
        assert plain.headers["content-type"] == packed.headers["content-type"] == "text/csv; charset=utf-8"
        assert plain.content.startswith(b"rank,")
    else:
        assert plain.json()["rows"], "the board lists the finished submission"


def test_the_compressed_body_is_gzip_of_the_body(env):
    params = {"task": "pose-tracking", "split": "test"}
    plain = env.client.get(BOARD, params=params, headers={"Accept-Encoding": "identity"}).content
    with env.client.stream("GET", BOARD, params=params, headers={"Accept-Encoding": "gzip"}) as response:
        raw = b"".join(response.iter_raw())
    assert raw[:2] == b"\x1f\x8b" and gzip.decompress(raw) == plain


def test_a_board_rendered_for_the_request_is_sent_compressed_too(env):
    params = {"task": "pose-tracking", "split": "test", "sort": "idf1:asc"}  # never rendered before
    packed = env.client.get(BOARD, params=params, headers={"Accept-Encoding": "gzip"})
    assert packed.status_code == 200 and packed.headers["content-encoding"] == "gzip"
    assert packed.content == env.client.get(BOARD, params=params, headers={"Accept-Encoding": "identity"}).content
