"""Service-level errors; the API turns each into ``{"detail": ..., "errors": [...]}`` with its status."""

from __future__ import annotations

from evaluator.errors import Problem


class ServiceError(Exception):
    status_code = 400

    def __init__(self, detail: str, errors: list[Problem] | None = None, *, retry_after: int | None = None):
        super().__init__(detail)
        self.detail = detail
        self.errors = list(errors or [])
        self.retry_after = retry_after  # seconds, sent as Retry-After

    def headers(self) -> dict | None:
        headers = {"WWW-Authenticate": "Bearer"} if self.status_code == 401 else {}
        if self.retry_after is not None:
            headers["Retry-After"] = str(self.retry_after)
        return headers or None

    def error_dicts(self) -> list[dict]:
        return [
            {"file": p.file, "path": p.path, "found": p.found, "expected": p.expected} for p in self.errors
        ]


class NotFound(ServiceError):
    status_code = 404


class Unauthorized(ServiceError):
    status_code = 401


class Forbidden(ServiceError):
    status_code = 403


class Conflict(ServiceError):
    status_code = 409


class TooLarge(ServiceError):
    status_code = 413


class InvalidUpload(ServiceError):
    status_code = 422


class QuotaExceeded(ServiceError):
    status_code = 429


class RateLimited(ServiceError):
    status_code = 429


class Unavailable(ServiceError):
    status_code = 503
