"""Access control with the real app: tokens hashed at rest and revocable (through the CLI, in a
separate process), other teams' private results unreadable (also by guessing ids), admin routes
refusing participants, and a walk over EVERY route of the app (API and pages, every method, as
anonymous, participant, other team, admin and cookie) proving that no response ever carries the
test split's GT, that nothing answers 5xx, that pages carry the security headers and that no
cross-origin access is granted."""

from __future__ import annotations

import io
import re
import zipfile

import orjson
import pytest
from conftest import data_path
from server_helpers import embedded_env, run_cli, server_env, submit, synth3d_split, wait_status, zip_folder
from sqlalchemy import inspect, select, text

from server.models import ApiToken

TEST_GT, VAL_GT, PRED = "basic", "id_switches", "basic"
PAGE_HEADERS = {"content-security-policy": "frame-ancestors 'none'", "x-content-type-options": "nosniff",
                "x-frame-options": "DENY"}


def app_routes(app) -> list[tuple[str, set[str]]]:
    """(path, methods) of every route, routers included (FastAPI >= 0.16x includes lazily)."""
    try:
        from fastapi.routing import iter_route_contexts

        contexts = list(iter_route_contexts(app.routes))
    except ImportError:
        contexts = app.routes
    return [(c.path, set(c.methods)) for c in contexts if getattr(c, "methods", None)]


def auth(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


NUMBER = re.compile(rb"\d+\.\d{6,}")


def _numbers(blob: bytes) -> set[bytes]:
    return {m[:9] for m in NUMBER.findall(blob)}


def coordinate_fingerprints(gt_dir, exclude_dirs=()) -> set[bytes]:
    """Distinctive GT numbers as text (first 9 characters of each number with >= 6 decimals):
    any response that serves GT -- raw, re-encoded or zipped -- contains many of them. Numbers that
    also occur in the exclusion folders (the submitted predictions, the other GT) are dropped."""
    def numbers(folder) -> set[bytes]:
        return set().union(*(_numbers(path.read_bytes()) for path in sorted(folder.glob("*.json"))))

    prints = numbers(gt_dir)
    for folder in exclude_dirs:
        prints -= numbers(folder)
    return prints


def leaked(body: bytes, prints: set[bytes]) -> int:
    """How many fingerprints appear in a body (zip bodies are opened and read member by member)."""
    found = _numbers(body)
    if body[:2] == b"PK":
        with zipfile.ZipFile(io.BytesIO(body)) as bundle:
            for name in bundle.namelist():
                found |= _numbers(bundle.read(name))
    return len(found & prints)


TASKS_3D = ("body-3d", "hand-3d")


def predictions_3d(task: str, gt_dir, out):
    """Valid 3D predictions sharing no number with the GT: every coordinate moved, the fields the
    evaluator does not need left out."""
    fields = {"body-3d": ("people", {"joints_3d": 3}), "hand-3d": ("hands", {"keypoints_2d": 2, "keypoints_3d": 3})}
    entries, keep = fields[task]
    out.mkdir(parents=True)
    for path in sorted(gt_dir.glob("*.json")):
        doc = orjson.loads(path.read_bytes())
        for frame in doc["frames"]:
            frame[entries] = [{**{k: v for k, v in e.items() if k not in ("joints_2d", "keypoints_25d", *keep)},
                               **{k: [[c + 1.37 * (i + 1) for i, c in enumerate(point)] for point in e[k]] for k in keep}}
                              for e in frame[entries]]
        (out / path.name).write_bytes(orjson.dumps(doc))
    return out


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    test_gt = data_path("poseval", TEST_GT, "gt")
    val_gt = data_path("poseval", VAL_GT, "gt")
    gts = [("s", "pose-tracking", "test", test_gt, "posetrack"), ("s", "pose-tracking", "val", val_gt, "posetrack"),
           ("s", "pose-estimation", "test", test_gt, "posetrack")]
    root = tmp_path_factory.mktemp("access-3d")
    splits = {}
    for task in TASKS_3D:  # the 3D test GT is withheld the same way
        for split, seed in (("test", 1), ("val", 2)):
            splits[(task, split)] = synth3d_split(task, root / task / split, seed=seed) / "gt"
            gts.append(("s", task, split, splits[(task, split)], "posetrack"))
        splits[(task, "pred")] = predictions_3d(task, splits[(task, "test")], root / task / "pred")
    with embedded_env(tmp_path_factory.mktemp("access"), gts) as env:
        env.splits_3d = splits
        yield env


@pytest.fixture(scope="module")
def submissions(env):
    """Alice's public and private, Bob's private submission on the test split, all finished; and
    Alice's public submission on each 3D test split."""
    pred = data_path("poseval", PRED, "pred")
    ids = {}
    for key, token, public in (("alice_public", env.user_token, "true"), ("alice_private", env.user_token, "false"),
                               ("bob_private", env.other_token, "false")):
        response = submit(env.client, "", token, "s", "pose-tracking", "test", zip_folder(pred), public=public)
        assert response.status_code == 202, response.text
        ids[key] = response.json()["id"]
    for task in TASKS_3D:
        response = submit(env.client, "", env.user_token, "s", task, "test", zip_folder(env.splits_3d[(task, "pred")]))
        assert response.status_code == 202, response.text
        ids[f"alice_{task}"] = response.json()["id"]
    for submission_id in ids.values():
        assert wait_status(env.client, "", submission_id, token=env.admin_token)["status"] == "finished"
    return ids


# --- tokens -----------------------------------------------------------------------------------

def test_tokens_are_stored_only_as_sha256(env):
    import hashlib

    with env.db.read_session() as session:
        hashes = set(session.scalars(select(ApiToken.token_hash)).all())
        dump = []
        for table in inspect(env.db.engine).get_table_names():
            for row in session.execute(text(f'SELECT * FROM "{table}"')).all():
                dump.append(repr(tuple(row)))
    blob = "\n".join(dump)
    for token in (env.admin_token, env.user_token, env.other_token):
        assert hashlib.sha256(token.encode()).hexdigest() in hashes
        assert token not in blob and token[10:] not in blob  # neither whole nor beyond the shown prefix


def test_revoked_token_is_refused_at_once_and_other_tokens_keep_working(env, tmp_path):
    from server.services import accounts

    with env.db.session() as session:
        user, first = accounts.create_user(session, "carol", "team-c")
        second = accounts.issue_token(session, user)
    assert env.client.get("/api/v1/challenges/s/tasks/pose-tracking/splits/test/quota", headers=auth(first)).status_code == 200
    # Revoked by another process (the CLI) against the same database file.
    done = run_cli(["revoke-tokens", "carol", "--prefix", first, "--embedded"],
                   server_env(env.settings.data_dir))
    assert done.returncode == 0, done.stderr
    assert "revoked 1 token(s)" in done.stdout
    response = env.client.get("/api/v1/challenges/s/tasks/pose-tracking/splits/test/quota", headers=auth(first))
    assert (response.status_code, response.json()["detail"]) == (401, "invalid or revoked token")
    assert env.client.get("/api/v1/challenges/s/tasks/pose-tracking/splits/test/quota", headers=auth(second)).status_code == 200


def test_revoked_token_cookie_reads_as_signed_out_on_pages(env):
    from server.services import accounts

    with env.db.session() as session:
        _, token = accounts.create_user(session, "dave", "team-d")
        accounts.revoke_tokens(session, "dave")
    env.client.cookies.set("pt_token", token)
    try:
        page = env.client.get("/")
    finally:
        env.client.cookies.clear()
    assert page.status_code == 200 and "dave" not in page.text


# --- other teams' results -----------------------------------------------------------------------

def test_private_result_of_another_team_is_a_404_like_a_missing_id(env, submissions):
    bob = submissions["bob_private"]
    response = env.client.get(f"/api/v1/submissions/{bob}", headers=auth(env.user_token))
    missing = env.client.get("/api/v1/submissions/999999", headers=auth(env.user_token))
    assert response.status_code == missing.status_code == 404
    # Same message shape: the answer does not reveal that the id exists.
    assert response.json()["detail"].replace(str(bob), "N") == missing.json()["detail"].replace("999999", "N")
    assert env.client.get(f"/api/v1/submissions/{bob}", headers=auth(env.other_token)).json()["results"] is not None


def test_guessing_ids_reveals_no_private_result_of_another_team(env, submissions):
    visible = {}
    for submission_id in [-1, 0, *range(1, max(submissions.values()) + 20), 2**31 - 1, 2**31, 2**63 - 1, 2**63, 2**64]:
        for headers in ({}, auth(env.other_token)):
            response = env.client.get(f"/api/v1/submissions/{submission_id}", headers=headers)
            assert response.status_code in (200, 404, 422), (submission_id, response.text)
            if response.status_code == 200:
                visible.setdefault(submission_id, []).append(response.json()["team"])
            page = env.client.get(f"/submissions/{submission_id}", headers=headers)
            assert page.status_code < 500
            if submission_id == submissions["alice_private"]:
                assert page.status_code == 404
    assert submissions["alice_private"] not in visible
    assert submissions["alice_public"] in visible


def test_other_team_cannot_cancel_or_see_status_of_a_private_submission(env, submissions):
    alice = submissions["alice_private"]
    assert env.client.delete(f"/api/v1/submissions/{alice}", headers=auth(env.other_token)).status_code == 404
    assert env.client.get(f"/submissions/{alice}/status", headers=auth(env.other_token)).status_code == 404


def test_private_submission_is_on_no_leaderboard_export(env, submissions):
    for fmt in ("json", "csv"):
        body = env.client.get(f"/api/v1/challenges/s/leaderboard?task=pose-tracking&split=test&format={fmt}").text
        assert str(submissions["alice_public"]) in body
    board = env.client.get("/api/v1/challenges/s/leaderboard?task=pose-tracking&split=test").json()
    assert [row["submission_id"] for row in board["rows"]] == [submissions["alice_public"]]


# --- admin routes ---------------------------------------------------------------------------------

def admin_calls(env, submission_id: int):
    body = {"challenge": "s", "task": "pose-tracking", "split": "test", "daily": 99, "total": 99}
    calls = []
    for route_path, methods in app_routes(env.client.app):
        if not route_path.startswith("/api/v1/admin"):
            continue
        path = route_path.replace("{submission_id}", str(submission_id)).replace("{team}", "team-a")
        for method in methods:
            calls.append((method, path, body if method in ("PUT", "POST") else None))
    return calls


def test_admin_routes_refuse_participants_and_anonymous_callers(env, submissions):
    calls = admin_calls(env, submissions["bob_private"])
    assert len(calls) >= 4
    for method, path, body in calls:
        for headers, status in (({}, 401), (auth(env.user_token), 403), (auth("pt_forged"), 401)):
            response = env.client.request(method, path, headers=headers, json=body)
            assert response.status_code == status, (method, path, response.text)
    with env.db.read_session() as session:
        from server.models import QuotaOverride

        assert session.scalars(select(QuotaOverride)).all() == []  # no refused call took effect


# --- every route --------------------------------------------------------------------------------------

PATH_VALUES = {"challenge": ["s", "nope"], "task": ["pose-tracking", "pose-estimation", *TASKS_3D], "split": ["test", "val"],
               "name": ["style.css", "..%2f..%2fsettings.py"], "team": ["team-a"]}


def every_request(env, submissions):
    """(method, url) for every route of the app with each combination of known path values."""
    import itertools

    ids = [str(i) for i in (*submissions.values(), 999999)]
    seen = []
    for path, methods in app_routes(env.client.app):
        names = re.findall(r"{(\w+)(?::\w+)?}", path)
        choices = [ids if n == "submission_id" else PATH_VALUES.get(n, ["x"]) for n in names]
        for values in itertools.product(*choices):
            url = path
            for name, value in zip(names, values):
                url = re.sub(rf"{{{name}(?::\w+)?}}", value, url)
            for method in sorted(methods):
                if method == "HEAD":
                    continue
                for query in ("", "?task=pose-tracking&split=test&format=csv", "?split=test&format=json&force=true",
                              "?task=body-3d&split=test", "?task=hand-3d&split=test&format=csv"):
                    seen.append((method, url + query))
    return seen


@pytest.fixture(scope="module")
def walk(env, submissions):
    """Every request as every kind of caller; the responses."""
    callers = {"anonymous": {}, "participant": auth(env.user_token), "other": auth(env.other_token),
               "admin": auth(env.admin_token)}
    responses = []
    for method, url in every_request(env, submissions):
        for caller, headers in callers.items():
            response = env.client.request(method, url, headers={**headers, "Origin": "https://evil.example"},
                                          follow_redirects=False)
            responses.append((caller, method, url, response))
    env.client.cookies.set("pt_token", env.admin_token)
    try:
        for method, url in every_request(env, submissions):
            if method == "GET":
                responses.append(("admin-cookie", method, url, env.client.get(url, follow_redirects=False)))
    finally:
        env.client.cookies.clear()
    return responses


def test_the_walk_covers_every_route(env, walk):
    walked = {re.sub(r"\?.*", "", url) for _, _, url, _ in walk}
    paths = [path for path, _ in app_routes(env.client.app)]
    assert len(paths) >= 20
    for path in paths:
        pattern = re.sub(r"{\w+(?::\w+)?}", "[^/]+", path)
        assert any(re.fullmatch(pattern, url) for url in walked), path


def test_no_route_serves_test_split_gt_to_anyone(env, walk):
    test_gt = data_path("poseval", TEST_GT, "gt")
    prints = coordinate_fingerprints(test_gt, [data_path("poseval", PRED, "pred"),
                                               data_path("poseval", VAL_GT, "gt")])
    assert_no_leaks(walk, prints)


def assert_no_leaks(walk, prints) -> None:
    """No response of the walk carries more than 2 of the withheld GT's coordinate prints."""
    assert len(prints) > 500
    leaks = [(caller, method, url, leaked(r.content, prints)) for caller, method, url, r in walk]
    assert [leak for leak in leaks if leak[3] > 2] == []


@pytest.mark.parametrize("task", TASKS_3D)
def test_no_route_serves_the_3d_test_gt_to_anyone(env, walk, task):
    others = [env.splits_3d[key] for key in env.splits_3d if key != (task, "test")]
    assert_no_leaks(walk, coordinate_fingerprints(env.splits_3d[(task, "test")], others))


@pytest.mark.parametrize("task", TASKS_3D)
def test_the_leak_detector_sees_the_3d_val_gt_where_it_is_served(env, walk, task):
    others = [env.splits_3d[key] for key in env.splits_3d if key != (task, "val")]
    prints = coordinate_fingerprints(env.splits_3d[(task, "val")], others)
    hits = {url for _, method, url, r in walk if leaked(r.content, prints) > len(prints) // 2}
    assert hits and all(f"/tasks/{task}/splits/val/gt" in url for url in hits)


def test_the_leak_detector_sees_the_val_gt_where_it_is_served(env, walk):
    """Control: the same detector finds val GT in the val download (so it would find test GT)."""
    prints = coordinate_fingerprints(data_path("poseval", VAL_GT, "gt"),
                                     [data_path("poseval", PRED, "pred"),
                                      data_path("poseval", TEST_GT, "gt")])
    hits = {url for _, method, url, r in walk if leaked(r.content, prints) > len(prints) // 2}
    assert hits and all("/splits/val/gt" in url for url in hits)


def test_no_route_answers_5xx(walk):
    assert [(c, m, u, r.status_code) for c, m, u, r in walk if r.status_code >= 500] == []


def test_every_page_carries_the_security_headers(walk):
    pages = [(u, r) for _, _, u, r in walk if r.headers.get("content-type", "").startswith("text/html")]
    assert len(pages) > 20
    for url, response in pages:
        for name, value in PAGE_HEADERS.items():
            assert value in response.headers.get(name, ""), (url, name, dict(response.headers))
        # the app's own pages and the self-hosted API docs alike: nothing but their own scripts
        assert "default-src 'none'; script-src 'self';" in response.headers["content-security-policy"], url


def test_api_responses_are_not_sniffable_or_frameable(walk):
    api = [(u, r) for _, _, u, r in walk if u.startswith("/api/")]
    assert api and all(r.headers.get("x-content-type-options") == "nosniff" and
                       r.headers.get("x-frame-options") == "DENY" for _, r in api)


def test_no_cross_origin_access_is_granted(env, walk):
    assert [u for _, _, u, r in walk if "access-control-allow-origin" in r.headers] == []
    preflight = env.client.options("/api/v1/challenges/s/tasks/pose-tracking/splits/test/submissions",
                                   headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "POST",
                                            "Access-Control-Request-Headers": "authorization"})
    assert "access-control-allow-origin" not in preflight.headers
    assert preflight.status_code in (404, 405)


def test_token_cookie_is_httponly_and_same_site(env):
    response = env.client.post("/token", data={"token": env.user_token}, follow_redirects=False)
    cookie = response.headers.get("set-cookie", "")
    assert "pt_token=" in cookie and "httponly" in cookie.lower() and "samesite" in cookie.lower()
    env.client.cookies.clear()
