"""The REST API as ``posetrack-submit`` calls it (httpx), and how each answer maps to an exit code.

Exit codes: 0 ok; 2 invalid submission (422, 413: every problem as the server sent it);
3 server or network trouble, worth retrying (unreachable, time-outs, 5xx, 503 with
``Retry-After``, the write rate limit, an evaluation that failed on the worker); 4 refused
(401 no or bad token, 403, 404, 409, quota used up); 1 a bug in this program.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import BinaryIO
from urllib.parse import quote

import httpx

EXIT_OK, EXIT_INTERNAL, EXIT_INVALID, EXIT_SERVER, EXIT_REFUSED = 0, 1, 2, 3, 4


@dataclass
class ClientError(Exception):
    """An outcome other than success; ``message`` is what the user reads, ``problems`` the
    server's ``errors`` list, ``advice`` what to do next."""

    exit_code: int
    message: str
    problems: list[dict] = field(default_factory=list)
    advice: str = ""
    status_code: int | None = None

    def __str__(self) -> str:
        return self.message


def _retry_after(response: httpx.Response) -> str:
    value = response.headers.get("retry-after")
    return f"retry in {value} s" if value else "retry in a minute"


def error_from_response(response: httpx.Response, what: str, *, upload: bool = False) -> ClientError:
    """A non-2xx answer as a :class:`ClientError` with the server's detail and problems."""
    try:
        body = response.json()
    except ValueError:
        body = {}
    if not isinstance(body, dict):
        body = {}
    detail = str(body.get("detail") or response.reason_phrase or "no detail")
    problems = [p for p in body.get("errors") or [] if isinstance(p, dict)]
    status = response.status_code
    message = f"{what}: HTTP {status}: {detail}"
    if status in (413, 422):
        advice = ("fix every problem listed and submit again (an invalid upload uses no quota)" if upload
                  else "fix the request (the problems name the parameter)")
        return ClientError(EXIT_INVALID, message, problems, advice, status)
    if status == 401:
        return ClientError(EXIT_REFUSED, message, problems,
                           "log in with `posetrack-submit login URL` (or set POSETRACK_TOKEN) with a valid token", status)
    if status == 429:
        if detail.startswith("rate limit"):
            return ClientError(EXIT_SERVER, message, problems, "too many write requests; retry in a minute", status)
        advice = ("the daily quota counts the last 24 h: retry when your oldest submission of that window is 24 h old;"
                  " see `posetrack-submit quota`" if "daily" in detail else
                  "the total quota of this split is used up; ask the hosts if you need more")
        return ClientError(EXIT_REFUSED, message, problems, advice, status)
    if status in (403, 404, 409):
        return ClientError(EXIT_REFUSED, message, problems, "", status)
    if status >= 500:
        return ClientError(EXIT_SERVER, message, problems,
                           f"the server has a problem; {_retry_after(response)}; if it persists, tell the hosts", status)
    return ClientError(EXIT_INTERNAL, message, problems, "an answer this program does not expect", status)


def network_error(exc: httpx.HTTPError, url: str, what: str, *, upload: bool = False) -> ClientError:
    kind = type(exc).__name__
    if isinstance(exc, httpx.TimeoutException):
        advice = "the server did not answer in time; retry later, or raise --timeout"
    else:
        advice = f"check the URL ({url}) and your network, and that the server is running; then retry"
    if upload:
        # Not retried automatically: the server may have stored the upload before the
        # connection broke, and a blind retry would use a second quota slot.
        advice += ("; the upload may have reached the server: run `posetrack-submit submissions` "
                   "before submitting again")
    return ClientError(EXIT_SERVER, f"{what}: cannot reach {url} ({kind}: {exc})", [], advice)


class Api:
    """One server: base URL, optional bearer token, one keep-alive httpx client."""

    def __init__(self, url: str, token: str | None = None, *, timeout: float = 60.0):
        self.url = url.rstrip("/")
        self.token = token
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        headers["User-Agent"] = "posetrack-submit"
        self.http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)

    def close(self) -> None:
        self.http.close()

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.close()

    def request(self, method: str, path: str, what: str, *, upload: bool = False, **kwargs) -> httpx.Response:
        try:
            response = self.http.request(method, path, **kwargs)
        except httpx.HTTPError as exc:
            raise network_error(exc, self.url, what, upload=upload) from exc
        if response.status_code >= 400:
            raise error_from_response(response, what, upload=upload)
        return response

    def json(self, method: str, path: str, what: str, **kwargs):
        return self.parse(self.request(method, path, what, **kwargs), what)

    def parse(self, response: httpx.Response, what: str):
        try:
            return response.json()
        except ValueError as exc:
            raise ClientError(EXIT_SERVER, f"{what}: the server sent no JSON (HTTP {response.status_code}, "
                                           f"{response.headers.get('content-type', 'no content type')})", [],
                              f"is {self.url} a posetrack-server? check the URL") from exc

    # --- routes ---------------------------------------------------------------------------

    @staticmethod
    def split_path(challenge: str, task: str, split: str) -> str:
        return f"/api/v1/challenges/{quote(challenge, safe='')}/tasks/{quote(task, safe='')}/splits/{quote(split, safe='')}"

    def me(self) -> dict:
        return self.json("GET", "/api/v1/me", "checking the token")

    def challenges(self) -> list[dict]:
        return self.json("GET", "/api/v1/challenges", "listing challenges")

    def split_info(self, challenge: str, task: str, split: str) -> dict:
        return self.json("GET", self.split_path(challenge, task, split), f"reading {challenge}/{task}/{split}")

    def gt_zip(self, challenge: str, task: str, split: str) -> bytes:
        return self.request("GET", self.split_path(challenge, task, split) + "/gt",
                            f"downloading the GT of {challenge}/{task}/{split}").content

    def quota(self, challenge: str, task: str, split: str) -> dict:
        return self.json("GET", self.split_path(challenge, task, split) + "/quota",
                         f"reading the quota of {challenge}/{task}/{split}")

    def all_quotas(self) -> list[dict]:
        return self.json("GET", "/api/v1/me/quotas", "reading quotas")

    def my_submissions(self) -> list[dict]:
        return self.json("GET", "/api/v1/me/submissions", "listing your submissions")

    def submission(self, submission_id: int) -> dict:
        return self.json("GET", f"/api/v1/submissions/{int(submission_id)}", f"reading submission {submission_id}")

    def cancel(self, submission_id: int) -> dict:
        return self.json("DELETE", f"/api/v1/submissions/{int(submission_id)}", f"cancelling submission {submission_id}")

    def leaderboard(self, challenge: str, task: str, split: str, sort: str | None, fmt: str) -> httpx.Response:
        params = {"task": task, "split": split, "format": fmt}
        if sort:
            params["sort"] = sort
        return self.request("GET", f"/api/v1/challenges/{quote(challenge, safe='')}/leaderboard",
                            f"reading the leaderboard of {challenge}/{task}/{split}", params=params)

    def upload(self, challenge: str, task: str, split: str, archive: BinaryIO, filename: str, form: dict,
               on_progress: Callable[[int], None] | None = None, timeout: float | None = None) -> dict:
        """POST the archive as multipart ``file``; ``on_progress(bytes)`` as httpx reads it."""
        source = _Progress(archive, on_progress) if on_progress else archive
        return self.json("POST", self.split_path(challenge, task, split) + "/submissions",
                         f"uploading to {challenge}/{task}/{split}", upload=True,
                         data=form, files={"file": (filename, source, "application/zip")},
                         timeout=httpx.Timeout(timeout or self.http.timeout.read or 60.0, connect=10.0))


class _Progress:
    """A read-only file wrapper reporting how many bytes httpx has read (the upload progress:
    httpx streams the multipart body in chunks as it sends it)."""

    def __init__(self, raw: BinaryIO, report: Callable[[int], None]):
        self.raw, self.report = raw, report

    def read(self, size: int = -1) -> bytes:
        chunk = self.raw.read(size)
        if chunk:
            self.report(len(chunk))
        return chunk

    def seek(self, offset: int, whence: int = 0) -> int:
        return self.raw.seek(offset, whence)

    def tell(self) -> int:
        return self.raw.tell()

    def fileno(self) -> int:
        return self.raw.fileno()
