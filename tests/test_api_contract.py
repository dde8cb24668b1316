"""The API contract (server/api/schemas.py): /openapi.json declares every response of every
operation -- a schema for each success body, the shared error body for each error status, the
bearer scheme on every route that reads a token -- and the server keeps it: one call per
operation and status below (real data: finished 2D and 3D submissions, audit entries, a rescore)
returns a status, content type and body the document declares. The examples in the document
are real bodies of this server. The Swagger UI's 3.0 restatement is valid OpenAPI 3.0.3."""

from __future__ import annotations

import re

import pytest
from conftest import data_path
from jsonschema import Draft202012Validator
from openapi_spec_validator import validate
from server_helpers import embedded_env, shifted_3d, submit, synth3d_split, wait_status, zip_folder

from server.api import openapi30

SPLIT = "/api/v1/challenges/s/tasks/{task}/splits/{split}"


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    gt = data_path("poseval", "basic", "gt")
    root = tmp_path_factory.mktemp("contract-3d")
    body_gt = synth3d_split("body-3d", root / "body", seed=1) / "gt"
    gts = [("s", "pose-tracking", "test", gt, "posetrack"), ("s", "pose-tracking", "val", gt, "posetrack"),
           ("s", "pose-estimation", "test", gt, "posetrack"), ("s", "body-3d", "test", body_gt, "posetrack")]
    with embedded_env(tmp_path_factory.mktemp("contract"), gts) as env:
        pred = zip_folder(data_path("poseval", "basic", "pred"))
        ids = {}
        for task in ("pose-tracking", "pose-estimation"):
            response = submit(env.client, "", env.user_token, "s", task, "test", pred, method_name=f"m-{task}")
            assert response.status_code == 202, response.text
            ids[task] = response.json()["id"]
        response = submit(env.client, "", env.user_token, "s", "body-3d", "test",
                          zip_folder(shifted_3d("body-3d", body_gt, root / "pred", 10.0)))
        assert response.status_code == 202, response.text
        ids["body-3d"] = response.json()["id"]
        for submission_id in ids.values():
            assert wait_status(env.client, "", submission_id, token=env.admin_token)["status"] == "finished"
        env.ids = ids
        yield env


@pytest.fixture(scope="module")
def doc(env):
    return env.client.get("/openapi.json").json()


def operations(doc):
    return [(method.upper(), path, op) for path, item in doc["paths"].items() for method, op in item.items()]


def resolve(doc, schema: dict) -> dict:
    while "$ref" in schema:
        schema = doc["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
    return schema


def validator(doc, schema: dict) -> Draft202012Validator:
    return Draft202012Validator({**schema, "components": doc["components"]})


def test_both_documents_are_valid_openapi(env, doc):
    validate(doc)
    assert doc["openapi"].startswith("3.1")
    downgraded = env.client.get("/docs/openapi-3.0.json").json()
    validate(downgraded)
    assert downgraded["openapi"] == "3.0.3" and downgraded["paths"].keys() == doc["paths"].keys()


def test_every_operation_declares_a_body_for_every_response(doc):
    ops = operations(doc)
    assert len(ops) >= 20
    assert "HTTPValidationError" not in doc["components"]["schemas"]  # FastAPI's 422 shape is not what we send
    for method, path, op in ops:
        statuses = op["responses"]
        assert any(s.startswith("2") for s in statuses), (method, path)
        for status, response in statuses.items():
            assert response.get("description"), (method, path, status)
            content = response.get("content")
            assert content, (method, path, status)
            for media, body in content.items():
                schema = body.get("schema")
                assert schema, (method, path, status, media)
                if status.startswith("2") and media == "application/json":
                    resolved = resolve(doc, schema)
                    assert resolved.get("type") in ("object", "array"), (method, path, status)
                if not status.startswith("2") and path != "/health":
                    assert schema == {"$ref": "#/components/schemas/ErrorBody"}, (method, path, status)
                    assert validator(doc, schema).is_valid(body["example"]), (method, path, status)
        if path != "/health":
            assert {"400", "404", "413", "422", "503"} <= set(statuses), (method, path)


def test_response_bodies_forbid_undeclared_fields(doc):
    seen, stack = set(), [body["schema"] for _, _, op in operations(doc) for r in op["responses"].values()
                          for body in r["content"].values()]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            ref = node.get("$ref")
            if ref and ref not in seen:
                seen.add(ref)
                target = resolve(doc, node)
                assert target.get("additionalProperties") is False, ref
                stack.append(target)
            stack.extend(v for k, v in node.items() if k != "$ref")
        elif isinstance(node, list):
            stack.extend(node)
    assert len(seen) >= 20


def _auth_kind(route) -> str:
    names = {d.call.__name__ for d in route.dependant.dependencies if d.call is not None}
    return "admin" if "admin" in names else "token" if "principal" in names else \
        "optional" if "optional_principal" in names else ""


def test_routes_reading_a_token_declare_the_bearer_scheme(env, doc):
    assert doc["components"]["securitySchemes"]["token"] | {"description": ""} == \
        {"type": "http", "scheme": "bearer", "bearerFormat": "pt_...", "description": ""}
    try:
        from fastapi.routing import iter_route_contexts  # FastAPI >= 0.16x includes routers lazily

        routes = [context.route for context in iter_route_contexts(env.client.app.routes)]
    except ImportError:
        routes = env.client.app.routes
    kinds = {}
    for route in routes:
        if getattr(route, "include_in_schema", False) and hasattr(route, "dependant"):
            for method in route.methods:
                kinds[(method, route.path)] = _auth_kind(route)
    assert set(kinds) == {(m, p) for m, p, _ in operations(doc)}
    for method, path, op in operations(doc):
        kind = kinds[(method, path)]
        expected = {"": None, "token": [{"token": []}], "admin": [{"token": []}],
                    "optional": [{"token": []}, {}]}[kind]
        assert op.get("security") == expected, (method, path)
        assert ("401" in op["responses"]) == bool(kind), (method, path)
        assert ("403" in op["responses"]) >= (kind == "admin"), (method, path)
    assert sum(kind == "admin" for kind in kinds.values()) >= 8


@pytest.mark.parametrize("header,detail", [
    (None, "missing Authorization header; expected 'Bearer TOKEN'"),
    ("", "missing Authorization header; expected 'Bearer TOKEN'"),
    ("Basic YWxpY2U6eA==", "malformed Authorization header; expected 'Bearer TOKEN'"),
    ("Bearer", "malformed Authorization header; expected 'Bearer TOKEN'"),
    ("Bearer    ", "malformed Authorization header; expected 'Bearer TOKEN'"),
    ("pt_just_the_token", "malformed Authorization header; expected 'Bearer TOKEN'"),
    ("Bearer pt_unknown", "invalid or revoked token"),
])
def test_the_bearer_scheme_keeps_the_401_bodies(env, header, detail):
    headers = {} if header is None else {"Authorization": header}
    for path in ("/api/v1/me", "/api/v1/admin/audit", SPLIT.format(task="pose-tracking", split="test") + "/quota"):
        response = env.client.get(path, headers=headers)
        assert (response.status_code, response.json()) == (401, {"detail": detail, "errors": []}), path
        assert response.headers["www-authenticate"] == "Bearer"


def test_the_bearer_scheme_accepts_tokens_as_before(env):
    for header in (f"Bearer {env.user_token}", f"bearer {env.user_token}", f"Bearer   {env.user_token}  "):
        assert env.client.get("/api/v1/me", headers={"Authorization": header}).json()["user"] == "alice"
    private = env.client.get(f"/api/v1/submissions/{env.ids['pose-tracking']}")  # public: anonymous reads it
    assert private.status_code == 200
    assert env.client.get(f"/api/v1/submissions/{env.ids['pose-tracking']}",
                          headers={"Authorization": "Basic x"}).status_code == 401  # a bad header is no anonymous call


def _calls(env) -> list[tuple[str, str, dict, int]]:
    """(method, url, request kwargs, expected status): each operation's success and its errors."""
    admin, user, other = ({"headers": {"Authorization": f"Bearer {t}"}}
                          for t in (env.admin_token, env.user_token, env.other_token))
    tracking, body3d = env.ids["pose-tracking"], env.ids["body-3d"]
    val, test = SPLIT.format(task="pose-tracking", split="val"), SPLIT.format(task="pose-tracking", split="test")
    board = "/api/v1/challenges/s/leaderboard?task={}&split=test"
    invalid = {**user, "data": {"method_name": "bad"}, "files": {"file": ("x.json", b"{}", "application/json")}}
    calls = [
        ("GET", "/health", {}, 200), ("GET", "/api/v1/challenges", {}, 200),
        ("GET", val + "/gt", {}, 200), ("GET", test + "/gt", {}, 403), ("GET", val.replace("/s/", "/nope/") + "/gt", {}, 404),
        ("GET", test + "/quota", user, 200), ("GET", test + "/quota", {}, 401),
        ("POST", test + "/submissions", invalid, 422), ("POST", test + "/submissions", {}, 401),
        ("GET", f"/api/v1/submissions/{tracking}", {}, 200), ("GET", f"/api/v1/submissions/{body3d}", user, 200),
        ("GET", "/api/v1/submissions/999999", {}, 404), ("GET", "/api/v1/submissions/x", {}, 422),
        ("DELETE", f"/api/v1/submissions/{tracking}", user, 409), ("DELETE", f"/api/v1/submissions/{tracking}", other, 403),
        ("GET", "/api/v1/challenges/s/leaderboard?task=pose-tracking&sort=nope", {}, 422),
        ("GET", "/api/v1/me", user, 200), ("GET", "/api/v1/me/quotas", user, 200),
        ("GET", "/api/v1/me/submissions", user, 200), ("GET", "/api/v1/me", {}, 401),
        ("GET", test, {}, 200), ("GET", test.replace("/s/", "/nope/"), {}, 404),
        ("POST", f"/api/v1/admin/submissions/{tracking}/reevaluate", admin, 202),
        ("POST", f"/api/v1/admin/submissions/{tracking}/reevaluate", user, 403),
        ("POST", f"/api/v1/admin/submissions/{tracking}/hide", {**admin, "json": {"hidden": False}}, 200),
        ("PUT", "/api/v1/admin/teams/team-a/quota", {**admin, "json": {"challenge": "s", "task": "pose-tracking",
                                                                        "split": "test", "daily": 9, "total": 99}}, 200),
        ("PUT", "/api/v1/admin/teams/nope/quota", {**admin, "json": {"challenge": "s", "task": "pose-tracking",
                                                                      "split": "test", "daily": 1, "total": 1}}, 404),
        ("GET", "/api/v1/admin/audit", admin, 200), ("GET", "/api/v1/admin/audit?limit=ten", admin, 422),
        ("GET", "/api/v1/admin/rescore", admin, 200), ("POST", "/api/v1/admin/rescore/pause", admin, 200),
        ("POST", "/api/v1/admin/rescore/resume", admin, 200),
        ("GET", f"/api/v1/admin/submissions/{tracking}/evaluations", admin, 200),
        ("GET", "/api/v1/admin/submissions/999999/evaluations", admin, 404),
    ]
    for task in ("pose-tracking", "pose-estimation", "body-3d"):
        calls += [("GET", board.format(task), {}, 200), ("GET", board.format(task) + "&format=csv", {}, 200)]
    return calls


def _operation(doc, method: str, url: str) -> tuple[str, dict]:
    path = url.split("?")[0]
    for template, item in doc["paths"].items():
        if re.fullmatch(re.sub(r"{\w+}", "[^/]+", template), path) and method.lower() in item:
            if template.endswith("/{split}") and path.endswith(("/gt", "/quota", "/submissions")):
                continue
            return template, item[method.lower()]
    raise AssertionError(f"{method} {url} is not in the document")


def test_every_operation_answers_what_the_document_declares(env, doc):
    covered = set()
    for method, url, kwargs, status in _calls(env):
        response = env.client.request(method, url, **kwargs)
        assert response.status_code == status, (method, url, response.text)
        template, op = _operation(doc, method, url)
        covered.add((method, template))
        declared = op["responses"][str(status)]["content"]
        media = response.headers["content-type"].split(";")[0]
        assert media in declared, (method, url, media)
        if media == "application/json":
            errors = [e.message for e in validator(doc, declared[media]["schema"]).iter_errors(response.json())]
            assert errors == [], (method, url, errors[:3])
    assert covered == {(m, p) for m, p, _ in operations(doc)}  # a new route needs its calls here


def test_the_documented_examples_are_real_bodies(env, doc):
    def example(method, path, status):
        return doc["paths"][path][method]["responses"][status]["content"]["application/json"]["example"]

    admin = {"Authorization": f"Bearer {env.admin_token}"}
    user = {"Authorization": f"Bearer {env.user_token}"}
    assert env.client.get("/api/v1/me").json() == example("get", "/api/v1/me", "401")
    assert env.client.get("/api/v1/admin/audit?limit=ten", headers=admin).json() == \
        example("get", "/api/v1/admin/audit", "422")
    assert env.client.get("/api/v1/admin/audit", headers=user).json() == example("get", "/api/v1/admin/audit", "403")
    broken = env.client.put("/api/v1/admin/teams/team-a/quota", content=b"--x\r\n",
                            headers={**admin, "Content-Type": "multipart/form-data"})
    assert (broken.status_code, broken.json()) == (400, example("put", "/api/v1/admin/teams/{team}/quota", "400"))
    split = "/api/v1/challenges/{challenge}/tasks/{task}/splits/{split}"
    assert env.client.get("/api/v1/challenges/nope/tasks/pose-tracking/splits/test").json() == \
        example("get", split, "404")
    cancel = env.client.delete(f"/api/v1/submissions/{env.ids['pose-tracking']}", headers=user).json()
    assert cancel["detail"].replace(str(env.ids["pose-tracking"]), "1") == \
        example("delete", "/api/v1/submissions/{submission_id}", "409")["detail"]


def test_the_upload_is_documented_with_examples(doc):
    op = doc["paths"]["/api/v1/challenges/{challenge}/tasks/{task}/splits/{split}/submissions"]["post"]
    form = resolve(doc, op["requestBody"]["content"]["multipart/form-data"]["schema"])
    assert form["required"] == ["file", "method_name"]
    assert form["properties"]["file"]["format"] == "binary"
    assert all(form["properties"][f].get("examples") for f in ("method_name", "description", "extra_data"))
    accepted = resolve(doc, op["responses"]["202"]["content"]["application/json"]["schema"])
    assert accepted["examples"] == [{"id": 2, "status": "queued"}]
    invalid = op["responses"]["422"]["content"]["application/json"]["example"]
    assert invalid["errors"][0]["file"].endswith(".json") and invalid["errors"][0]["expected"]
    assert {p["name"] for p in op["parameters"] if p["in"] == "header"} == {"idempotency-key"}


def test_the_leaderboard_documents_every_sort_key(doc):
    from server.services.leaderboard import sortable
    from server.tasks import TASKS

    description = doc["paths"]["/api/v1/challenges/{challenge}/leaderboard"]["get"]["description"]
    for task in TASKS:
        assert all(f"`{key}`" in description for key in sortable(task)), task


def test_the_3_0_restatement_spells_3_1_constructs_the_3_0_way():
    assert openapi30.schema({"anyOf": [{"type": "string"}, {"type": "null"}], "title": "T"}) == \
        {"type": "string", "nullable": True, "title": "T"}
    assert openapi30.schema({"anyOf": [{"$ref": "#/components/schemas/X"}, {"type": "null"}]}) == \
        {"allOf": [{"$ref": "#/components/schemas/X"}], "nullable": True}
    assert openapi30.schema({"type": "object", "additionalProperties": {"anyOf": [{"type": "number"}, {"type": "null"}]},
                             "examples": [{"a": 1}]}) == \
        {"type": "object", "additionalProperties": {"type": "number", "nullable": True}, "example": {"a": 1}}
    assert openapi30.schema({"type": ["integer", "null"], "exclusiveMinimum": 0, "const": 3}) == \
        {"type": "integer", "nullable": True, "minimum": 0, "exclusiveMinimum": True, "enum": [3]}
    assert openapi30.schema({"type": "string", "format": "binary", "contentMediaType": "application/octet-stream"}) == \
        {"type": "string", "format": "binary"}
