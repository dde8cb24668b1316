"""Every error response is JSON ``{"detail": str, "errors": [{"file", "path", "found", "expected"}]}``."""

from __future__ import annotations

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import Response
from sqlalchemy.exc import InterfaceError, OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

from ..services.errors import ServiceError


def json_response(payload, status_code: int = 200, headers: dict | None = None) -> Response:
    """orjson-encoded JSON (NaN becomes null, as in the evaluator's files)."""
    return Response(orjson.dumps(payload, option=orjson.OPT_SERIALIZE_NUMPY), status_code=status_code,
                    media_type="application/json", headers=headers)


def install(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def _service_error(_request: Request, exc: ServiceError):
        return json_response({"detail": exc.detail, "errors": exc.error_dicts()}, status_code=exc.status_code,
                              headers=exc.headers())

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(_request: Request, exc: StarletteHTTPException):
        return json_response({"detail": exc.detail, "errors": []}, status_code=exc.status_code,
                              headers=getattr(exc, "headers", None))

    @app.exception_handler(OperationalError)
    @app.exception_handler(InterfaceError)
    async def _database_down(_request: Request, exc: Exception):
        # The database is unreachable (stopped, restarting, connections exhausted): a temporary
        # condition the client should retry, not a server bug. Nothing was committed.
        return json_response({"detail": "database unavailable; nothing was stored, retry in a few seconds",
                              "errors": [{"file": "server", "path": "database", "found": type(exc).__name__,
                                          "expected": "a reachable database"}]},
                             status_code=503, headers={"Retry-After": "5"})

    @app.exception_handler(RequestValidationError)
    async def _request_error(_request: Request, exc: RequestValidationError):
        errors = []
        for error in exc.errors():
            location = [str(part) for part in error.get("loc", ())]
            errors.append({
                "file": location[0] if location else "request",
                "path": ".".join(location[1:]),
                "found": "nothing" if error.get("type") == "missing" else repr(error.get("input"))[:200],
                "expected": error.get("msg", ""),
            })
        return json_response({"detail": "invalid request", "errors": errors}, status_code=422)
