"""Control characters are refused at the edge, before any route or database sees them.

PostgreSQL text cannot hold NUL (psycopg raises ``DataError``: a 500), SQLite stores it, and no
name, id or form field of this API has a use for C0 control characters or DEL. So, on every
backend alike:

* a path containing one is a 404 (no resource has such a name), by :class:`ControlCharacters`;
* a query parameter containing one is a 422 naming the parameter, by the same middleware;
* a form field or JSON body string containing one (tab, newline and carriage return allowed:
  descriptions have lines) is a 422 naming the field, by the app-wide dependency
  :func:`reject_in_body`.
"""

from __future__ import annotations

import re
from urllib.parse import parse_qsl

import orjson
from fastapi import Request

from evaluator.errors import Problem

from ..services.errors import InvalidUpload
from .errors import json_response

CONTROL = re.compile(r"[\x00-\x1f\x7f]")
CONTROL_IN_TEXT = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")  # tab, LF, CR allowed


def escaped(value: str, pattern: re.Pattern = CONTROL) -> str:
    return ", ".join(sorted({repr(c).strip("'") for c in pattern.findall(value)}))


def _body(detail: str, where: str, name: str, value: str, expected: str) -> dict:
    return {"detail": detail, "errors": [{"file": where, "path": name, "found": f"control character(s) {escaped(value)}",
                                          "expected": expected}]}


class ControlCharacters:
    """404 for a path with control characters, 422 for such a query parameter."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http":
            path = scope.get("path", "")
            if CONTROL.search(path):
                response = json_response(_body("not found: the path contains control characters", "path", "",
                                               path, "printable characters"), 404)
                await response(scope, receive, send)
                return
            query = scope.get("query_string", b"").decode("latin-1")
            if "%" in query or CONTROL.search(query):
                for name, value in parse_qsl(query, keep_blank_values=True):
                    if CONTROL.search(name) or CONTROL.search(value):
                        response = json_response(_body(f"invalid query parameter {name!r}", "query", name,
                                                       name + value, "printable characters"), 422)
                        await response(scope, receive, send)
                        return
        await self.app(scope, receive, send)


def _strings(node, path: str = ""):
    """(JSON path, string) of every key and string value in a parsed JSON document."""
    if isinstance(node, str):
        yield path, node
    elif isinstance(node, dict):
        for key, value in node.items():
            yield f"{path}.{key}" if path else str(key), str(key)
            yield from _strings(value, f"{path}.{key}" if path else str(key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _strings(value, f"{path}[{index}]")


async def reject_in_body(request: Request) -> None:
    """App-wide dependency: form fields and JSON strings without control characters. The form
    is parsed once (Starlette caches it for the route's own parameters); uploaded files are not
    read here."""
    content_type = request.headers.get("content-type", "")
    found: list[Problem] = []
    if content_type.startswith(("multipart/form-data", "application/x-www-form-urlencoded")):
        form = await request.form()
        for name, value in form.multi_items():
            for text, what in ((name, "name"), (value if isinstance(value, str) else "", "value")):
                if CONTROL_IN_TEXT.search(text):
                    found.append(Problem("form", name, f"control character(s) {escaped(text, CONTROL_IN_TEXT)} "
                                                       f"in the field's {what}", "printable text"))
    elif content_type.startswith("application/json"):
        try:
            document = orjson.loads(await request.body())
        except orjson.JSONDecodeError:
            return  # the route's own validation names the syntax error
        for path, text in _strings(document):
            if CONTROL_IN_TEXT.search(text):
                found.append(Problem("body", path, f"control character(s) {escaped(text, CONTROL_IN_TEXT)}",
                                     "printable text"))
    if found:
        raise InvalidUpload("control characters in the request", found)
