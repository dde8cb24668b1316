"""The FastAPI app factory. ``create_app(settings)`` wires the database, the dispatcher (Celery,
or the embedded in-process worker) and the routes; HTML pages join via ``server.web.routes``."""

from __future__ import annotations

import importlib
import importlib.util
import logging
from contextlib import asynccontextmanager
from urllib.parse import parse_qsl

import anyio.to_thread
from fastapi import Depends, FastAPI

import evaluator

from .. import auth_limits, headers
from ..db import Database
from ..headers import accepts_gzip
from ..settings import Settings, get_settings
from . import admin, docs, errors, middleware, rescore, routes
from .runtime import Runtime

log = logging.getLogger(__name__)

DESCRIPTION = (
    "Submit pose estimation, tracking and 3D pose results; read evaluations and leaderboards.\n\n"
    "Authenticate with an API token (**Authorize**, then `Bearer pt_...`). Every error body is "
    "`{\"detail\": str, \"errors\": [{\"file\", \"path\", \"found\", \"expected\"}]}`. "
    "The participant guide is docs/participants.md; `posetrack-submit` wraps these routes.")
TAGS = [{"name": "public", "description": "Challenges, GT downloads, uploads, submissions, leaderboards"},
        {"name": "participant", "description": "What `posetrack-submit` reads: who am I, quotas, own submissions, "
                                               "what a split checks uploads against"},
        {"name": "admin", "description": "Host actions (admin tokens only); every one is audited"}]


class BodySizeLimit:
    """413 before reading a body whose declared Content-Length exceeds the upload limit
    (undeclared lengths are caught while the upload is streamed to disk)."""

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http":
            for name, value in scope.get("headers", ()):
                if name == b"content-length" and value.isdigit() and int(value) > self.max_bytes:
                    response = errors.json_response(
                        {"detail": f"request body exceeds the limit of {self.max_bytes} bytes",
                         "errors": [{"file": "request", "path": "", "found": f"{int(value)} bytes",
                                     "expected": f"at most {self.max_bytes} bytes"}]}, 413)
                    await response(scope, receive, send)
                    return
        await self.app(scope, receive, send)


class SecurityHeaders:
    """``nosniff``, no framing and a same-origin referrer on every response (API included). The
    app's pages and the API docs (server/api/docs.py) set their Content-Security-Policy themselves."""

    COMMON = tuple((name.lower().encode(), value.encode()) for name, value in headers.COMMON.items())

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", ()))
                present = {name.lower() for name, _ in headers}
                headers.extend(h for h in self.COMMON if h[0] not in present)
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


class ServingApp(FastAPI):
    """The API, with cached leaderboards served before the middleware stack is entered: no
    routing, no dependency injection, no database and none of the middlewares' frames. Under
    many concurrent readers this is most requests. A body past its TTL but within the staleness
    bound is served too, while its re-check runs in the background. A miss, and anything
    unusual, goes through the whole stack to the regular route, which renders and fills the
    cache. The responses carry the headers SecurityHeaders gives every other response."""

    PREFIX, SUFFIX = "/api/v1/challenges/", "/leaderboard"

    async def __call__(self, scope, receive, send):
        path = scope.get("path", "")
        if scope["type"] == "http" and scope["method"] == "GET" and path.startswith(self.PREFIX) \
                and path.endswith(self.SUFFIX) and await self._cached(scope, send, path):
            return
        await super().__call__(scope, receive, send)

    async def _cached(self, scope, send, path: str) -> bool:
        challenge = path[len(self.PREFIX):-len(self.SUFFIX)]
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1")))
        if "/" in challenge or not query.get("task"):
            return False
        rt: Runtime = self.state.runtime
        fmt, split = query.get("format", "json"), query.get("split", "test")
        encodings = [value.decode("latin-1") for name, value in scope.get("headers", ()) if name == b"accept-encoding"]
        gzipped = accepts_gzip(", ".join(encodings))
        body = rt.leaderboards.serve(rt.board_pool, rt.db, challenge, query["task"], split, query.get("sort"), fmt,
                                     gzipped=gzipped)
        if body is None:
            return False
        headers = [*routes.board_headers(challenge, query["task"], split, fmt, gzipped),
                   (b"content-length", str(len(body)).encode()), *SecurityHeaders.COMMON]
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": body})
        return True


def make_runtime(settings: Settings) -> Runtime:
    settings.ensure_dirs()
    db = Database(settings.resolved_database_url)
    if settings.embedded:
        from ..worker.embedded import EmbeddedDispatcher

        dispatcher = EmbeddedDispatcher()
    else:
        from ..worker.celery_app import CeleryDispatcher, make_celery

        dispatcher = CeleryDispatcher(make_celery(settings))
    return Runtime(settings=settings, db=db, dispatcher=dispatcher)


def create_app(settings: Settings | None = None, *, runtime: Runtime | None = None,
               start_worker: bool = True, worker_threads: int = 1) -> FastAPI:
    settings = settings or (runtime.settings if runtime else get_settings())
    rt = runtime or make_runtime(settings)

    @asynccontextmanager
    async def lifespan(_app: FastAPI):
        if settings.embedded and start_worker and rt.worker is None:
            from ..worker.embedded import EmbeddedWorker

            rt.worker = EmbeddedWorker(rt.db, settings, rt.dispatcher, threads=worker_threads).start()
        if settings.resolved_intake_processes > 0:
            from . import intake

            intake.warm(settings)
        web_module = _web_module()
        if web_module is not None:
            try:  # build the leaderboard pages in the background so the first visitor does not wait
                web_module.warm_boards(rt)
            except Exception:
                log.exception("warming the leaderboard pages failed")
        # The request thread pool runs sync routes and dependencies. AnyIO starts its threads on
        # demand, on the event loop, which waits for each to start: a burst of uploads used to
        # start up to 40 of them while reads queued (docs/reliability.md, "Request threads").
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.request_threads
        try:
            yield
        finally:
            from . import intake

            intake.shutdown()
            if rt.worker is not None:
                rt.worker.stop()
                rt.worker = None

    app = ServingApp(title="posetrack-bench evaluation server", version=evaluator.__version__, lifespan=lifespan,
                     description=DESCRIPTION, openapi_tags=TAGS, docs_url=None, redoc_url=None,
                     swagger_ui_oauth2_redirect_url=None, dependencies=[Depends(middleware.reject_in_body)])
    app.state.runtime = rt
    errors.install(app)
    app.include_router(routes.router)
    app.include_router(routes.api)
    app.include_router(admin.router)
    app.include_router(importlib.import_module(".participant_routes", __package__).router)  # /me, split info: posetrack-submit
    app.include_router(rescore.router)
    app.include_router(docs.router)  # /docs: Swagger UI from the swagger-ui-bundle package, no CDN
    web = _web_router()
    if web is not None:
        app.include_router(web)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_upload_bytes + 64 * 1024)  # multipart overhead
    app.add_middleware(middleware.ControlCharacters)  # before anything looks a name up
    app.add_middleware(auth_limits.ClientAddress, limit=settings.failed_logins_per_minute)
    app.add_middleware(SecurityHeaders)
    return app


def app_from_environment() -> FastAPI:
    """The app of one process of ``serve --processes N`` (uvicorn's factory), from ``POSETRACK_*``."""
    return create_app(get_settings())


def _web_module():
    """``server.web.routes`` (the HTML leaderboard pages), when that module exists."""
    try:
        if importlib.util.find_spec("server.web.routes") is None:
            return None
    except ModuleNotFoundError:
        return None
    return importlib.import_module("server.web.routes")


def _web_router():
    module = _web_module()
    return module.router if module is not None else None
