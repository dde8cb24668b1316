"""NUL and other control characters in any path segment, query value, form field or JSON string
of any route: a 404 (paths) or 422 (the rest), never a 500, on PostgreSQL (whose text type
cannot hold NUL: psycopg's DataError was a 500 on 10 routes) and SQLite alike.

The walk is generic: every route of the app (API, admin and pages), each of its parameters in
turn set to a valid value with ``\\x00`` appended, the others valid; as an admin, so that every
route gets past authentication."""

from __future__ import annotations

import typing
from urllib.parse import quote

import pytest
from conftest import data_path
from fastapi.routing import APIRoute
from server_helpers import fresh_postgres_database, fresh_redis_db, make_settings, prepare_database, zip_folder

BASIC = data_path("poseval", "basic")
GOOD = {"challenge": "w", "task": "pose-tracking", "split": "test", "submission_id": "1", "team": "team-a",
        "name": "style.css", "format": "json", "board": "pose-tracking/test"}


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def app_client(request, tmp_path_factory):
    from fastapi.testclient import TestClient

    from server.api.app import create_app

    data_dir = tmp_path_factory.mktemp(f"nul-{request.param}")
    gts = [("w", "pose-tracking", "test", BASIC / "gt", "posetrack")]
    if request.param == "sqlite":
        settings = make_settings(data_dir)
        db, admin, *_ = prepare_database(settings, gts)
        with TestClient(create_app(settings, start_worker=False)) as client:
            yield client, admin, db
        db.dispose()
        return
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        settings = make_settings(data_dir, embedded=False, database_url=database_url, broker_url=broker)
        db, admin, *_ = prepare_database(settings, gts)
        with TestClient(create_app(settings)) as client:
            yield client, admin, db
        db.dispose()


def _value(name: str, annotation) -> object:
    if name in GOOD:
        return GOOD[name]
    origin = typing.get_origin(annotation)
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    kind = args[0] if origin is not None and args else annotation
    return {bool: "true", int: "1", float: "1.0"}.get(kind, "x")


def _requests(app):
    """(label, method, path, query, form, files, json, expected status) for every parameter of every route."""
    payload = zip_folder(BASIC / "pred")
    try:  # FastAPI >= 0.16x includes routers lazily
        from fastapi.routing import iter_route_contexts

        routes = [(c.path, c.methods, getattr(c, "route", None) or c.original_route) for c in iter_route_contexts(app.routes)]
    except ImportError:
        routes = [(r.path, r.methods, r) for r in app.routes]
    for route_path, methods, route in routes:
        if not isinstance(route, APIRoute):
            continue
        dependant = route.dependant
        path_params = {p.name: str(_value(p.name, p.field_info.annotation)) for p in dependant.path_params}
        query = {p.name: str(_value(p.name, p.field_info.annotation)) for p in dependant.query_params}
        form, files, body_model = {}, {}, None
        for p in dependant.body_params:
            annotation = p.field_info.annotation
            if hasattr(annotation, "model_fields"):
                body_model = annotation
            elif "UploadFile" in str(annotation) or p.name == "file":
                files[p.name] = ("submission.zip", payload, "application/zip")
            else:
                form[p.name] = str(_value(p.name, annotation))
        json_body = None
        if body_model is not None:
            json_body = {name: _value(name, field.annotation) for name, field in body_model.model_fields.items()}
            json_body = {k: (v == "true" if v in ("true", "false") else int(v) if v == "1" else v)
                         for k, v in json_body.items()}
        for method in sorted(set(methods) - {"HEAD"}):
            def build(path_values, q, f, j, route_path=route_path):
                path = route_path
                for name, value in path_values.items():
                    path = path.replace("{" + name + "}", quote(value, safe=""))
                return path, q, f, j
            for name in path_params:
                values = {**path_params, name: path_params[name] + "\x00"}
                yield (f"{method} {route_path} path {name}", method, *build(values, query, form, json_body), files, 404)
            for name in query:
                yield (f"{method} {route_path} query {name}", method,
                       *build(path_params, {**query, name: query[name] + "\x00"}, form, json_body), files, 422)
            for name in form:
                yield (f"{method} {route_path} form {name}", method,
                       *build(path_params, query, {**form, name: form[name] + "\x00"}, json_body), files, 422)
            if json_body:
                for name, value in json_body.items():
                    if isinstance(value, str):
                        yield (f"{method} {route_path} json {name}", method,
                               *build(path_params, query, form, {**json_body, name: value + "\x00"}), files, 422)
            # And the route once without any NUL (a control: it must not be a 500 either).
            yield (f"{method} {route_path} control", method, *build(path_params, query, form, json_body), files, None)


def test_every_route_rejects_nul_in_each_parameter_without_a_500(app_client):
    client, admin, _db = app_client
    headers = {"Authorization": f"Bearer {admin}"}
    calls, wrong = 0, []
    for label, method, path, query, form, json_body, files, expected in _requests(client.app):
        kwargs = {"params": query, "headers": headers}
        if json_body is not None:
            kwargs["json"] = json_body
        elif form or files:
            kwargs["data"], kwargs["files"] = form, files or None
        response = client.request(method, path, **kwargs)
        calls += 1
        if response.status_code >= 500 or (expected is not None and response.status_code != expected):
            wrong.append(f"{label}: {response.status_code} {response.text[:200]}")
        elif expected is not None and "control character" not in response.text:
            wrong.append(f"{label}: {response.status_code} without naming the control character: {response.text[:200]}")
    assert calls > 50
    assert wrong == []
    print(f"NUL route walk on {_db.engine.dialect.name}: {calls} requests, none 5xx")


def test_nul_on_the_anonymous_leaderboard_and_in_the_method_card_names_the_field(app_client):
    client, admin, _db = app_client
    response = client.get("/api/v1/challenges/c%00/leaderboard", params={"task": "pose-tracking"})
    assert response.status_code == 404 and "control character" in response.json()["detail"]
    response = client.get("/api/v1/challenges/w/leaderboard", params={"task": "pose-tracking\x00"})
    assert response.status_code == 422 and response.json()["errors"][0]["path"] == "task"
    response = client.post("/api/v1/challenges/w/tasks/pose-tracking/splits/test/submissions",
                           headers={"Authorization": f"Bearer {admin}"},
                           data={"method_name": "ok", "description": "line one\nline two\x07"},
                           files={"file": ("s.zip", zip_folder(BASIC / "pred"), "application/zip")})
    assert response.status_code == 422
    assert response.json()["errors"][0]["path"] == "description" and "\\x07" in response.text
