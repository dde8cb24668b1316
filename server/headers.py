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


def accepts_gzip(accept_encoding: str | None) -> bool:
    """Whether an ``Accept-Encoding`` value admits gzip (RFC 9110 section 12.5.3: ``gzip`` or
    ``*`` with a q-value above 0; an explicit ``gzip;q=0`` refuses it even beside ``*``)."""
    if not accept_encoding:
        return False
    weights = {}
    for item in accept_encoding.split(","):
        name, _, params = item.strip().partition(";")
        q = 1.0
        for param in params.split(";"):
            key, _, value = param.strip().partition("=")
            if key.strip().lower() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        weights[name.strip().lower()] = q
    return weights.get("gzip", weights.get("x-gzip", weights.get("*", 0.0))) > 0
