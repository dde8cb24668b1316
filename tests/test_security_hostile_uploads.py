"""Every malformed or hostile submission of the generated corpus (tests/hostile/corpus.py) gets
a 4xx whose body names the problem -- never a 5xx -- and leaves nothing behind: no submission,
no outbox message, no stored or unpacked file."""

from __future__ import annotations

import pytest
from conftest import data_path
from hostile.corpus import build_corpus
from server_helpers import embedded_env, submit
from sqlalchemy import func, select

from server.models import OutboxMessage, Submission

BASIC = "basic"
_CORPUS: list = []


def corpus():
    # Built once per session (the 10^6-people case takes a few seconds to write).
    if not _CORPUS:
        _CORPUS.extend(build_corpus(data_path("poseval", BASIC, "pred")))
    return _CORPUS


def pytest_generate_tests(metafunc):
    if "hostile" in metafunc.fixturenames:
        cases = corpus()
        metafunc.parametrize("hostile", cases, ids=[c.name for c in cases])


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    gt = data_path("poseval", BASIC, "gt")
    # Small limits so that size attacks are cheap to build; the queue is never drained, so any
    # accepted upload would stay visible as a queued submission.
    with embedded_env(tmp_path_factory.mktemp("hostile"), [("h", "pose-tracking", "test", gt, "posetrack")],
                      start_worker=False, max_upload_bytes=4 * 1024 * 1024, max_zip_members=50,
                      max_uncompressed_bytes=16 * 1024 * 1024, daily_quota=1000, total_quota=1000) as env:
        yield env


def test_corpus_has_at_least_fifty_cases():
    assert len(corpus()) >= 50


def test_hostile_upload_is_rejected_with_a_message_naming_the_problem(env, hostile):
    before = _stored(env)
    response = env.client.post("/api/v1/challenges/h/tasks/pose-tracking/splits/test/submissions",
                               headers={"Authorization": f"Bearer {env.user_token}"},
                               data={"method_name": "hostile", **hostile.form},
                               files={"file": (hostile.filename, hostile.payload, "application/octet-stream")})
    assert response.status_code < 500, response.text[:2000]  # never, not even for a known gap
    text = response.text.lower()
    failures = []
    if response.status_code != hostile.status:
        failures.append(f"status {response.status_code}, expected {hostile.status}: {response.text[:2000]}")
    elif hostile.status >= 400 and not response.json()["detail"]:
        failures.append("empty detail")
    failures += [f"{word!r} not in {response.text[:2000]}" for word in hostile.mentions if word.lower() not in text]
    if hostile.status >= 400 and _stored(env) != before:
        failures.append("the rejected upload left a submission, outbox message or file behind")
    if hostile.gap:
        if not failures:
            pytest.fail(f"known gap fixed ({hostile.gap}): clear the case's gap field")
        pytest.xfail(hostile.gap)
    assert failures == []


def _stored(env) -> tuple[int, int, list]:
    """(submissions, outbox messages, files under uploads/ and submissions/)."""
    with env.db.read_session() as session:
        counts = (session.scalar(select(func.count()).select_from(Submission)),
                  session.scalar(select(func.count()).select_from(OutboxMessage)))
    files = sorted(str(p) for sub in ("uploads", "submissions") for p in (env.settings.data_dir / sub).iterdir())
    return (*counts, files)


def test_a_valid_upload_is_accepted_by_the_same_setup(env):
    """Control: the corpus' base submission itself passes, so each rejection is due to its one change."""
    from server_helpers import zip_folder

    response = submit(env.client, "", env.user_token, "h", "pose-tracking", "test",
                      zip_folder(data_path("poseval", BASIC, "pred")))
    assert response.status_code == 202, response.text
