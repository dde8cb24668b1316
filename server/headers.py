"""The security headers, defined once. Every response, API included, carries :data:`COMMON`
(``server.api.app.SecurityHeaders`` adds what a response lacks); the HTML pages, their static
files and their JSON carry :data:`PAGES`: also a Content-Security-Policy without inline scripts
or styles and with ``frame-ancestors 'none'`` (``server.web.routes``)."""

from __future__ import annotations

COMMON = {
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "same-origin",
}
PAGE_CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
            "connect-src 'self'; form-action 'self'; base-uri 'none'; frame-ancestors 'none'")
PAGES = {"Content-Security-Policy": PAGE_CSP, **COMMON}
