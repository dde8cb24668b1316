"""Interactive API docs at ``/docs``, served entirely by this server: Swagger UI's script and
stylesheet come from the ``swagger-ui-bundle`` package, the page and its start-up script are
below. Nothing is loaded from another host and no script or style is inline, so the page's
Content-Security-Policy is as strict as the leaderboard pages' (``script-src 'self'``).

Swagger UI 4 (the bundle's) reads OpenAPI 3.0 only: it is given ``/docs/openapi-3.0.json``
(:mod:`openapi30`, the same document restated); ``/openapi.json`` stays the 3.1 contract.
There is no ``/redoc``: no installed package ships ReDoc's script.
"""

from __future__ import annotations

import functools
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, Response

from .. import headers
from . import openapi30
from .errors import json_response

router = APIRouter(include_in_schema=False)

HEADERS = headers.PAGES  # the pages' CSP: no inline script or style, nothing from another host
BUNDLED = {"swagger-ui-bundle.js": "text/javascript; charset=utf-8", "swagger-ui.css": "text/css; charset=utf-8"}

PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title} · API</title>
<link rel="icon" href="/favicon.svg" type="image/svg+xml">
<link rel="stylesheet" href="/docs/assets/swagger-ui.css">
</head>
<body>
<div id="swagger-ui"></div>
<script src="/docs/assets/swagger-ui-bundle.js"></script>
<script src="/docs/assets/start.js"></script>
</body>
</html>
"""

# Authorize keeps the token for the page only (not in localStorage); the deep links name operations.
START = """"use strict";
window.ui = SwaggerUIBundle({
  url: "/docs/openapi-3.0.json",
  dom_id: "#swagger-ui",
  deepLinking: true,
  persistAuthorization: false,
  displayRequestDuration: true,
  presets: [SwaggerUIBundle.presets.apis],
  layout: "BaseLayout"
});
"""


def bundle_dir() -> Path:
    from swagger_ui_bundle import swagger_ui_path

    return Path(str(swagger_ui_path))


@functools.lru_cache(maxsize=len(BUNDLED))
def _asset(name: str) -> bytes:
    return (bundle_dir() / name).read_bytes()


@router.get("/docs")
def docs(request: Request):
    title = request.app.title.replace("&", "&amp;").replace("<", "&lt;")
    return HTMLResponse(PAGE.format(title=title), headers={**HEADERS, "Cache-Control": "no-cache"})


@router.get("/docs/assets/{name}")
def asset(name: str):
    if name == "start.js":
        body, media = START.encode(), "text/javascript; charset=utf-8"
    elif name in BUNDLED:
        body, media = _asset(name), BUNDLED[name]
    else:
        return json_response({"detail": f"no docs asset {name!r}", "errors": []}, 404)
    return Response(body, media_type=media, headers={**HEADERS, "Cache-Control": "public, max-age=86400"})


@router.get("/docs/openapi-3.0.json")
def openapi_30(request: Request):
    return json_response(openapi30.downgrade(request.app.openapi()), headers=HEADERS)
