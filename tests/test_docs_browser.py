"""/docs in a real browser with the network off: Debian's Chromium (Playwright driving
``/usr/bin/chromium``, never a downloaded browser) opens the server's Swagger UI, served by
``posetrack-server serve`` on a loopback port. Every host but 127.0.0.1 is unresolvable for the
browser (``--host-resolver-rules``) and any request elsewhere is aborted and recorded, so the
page can only render from what the server itself serves. It must show every operation of
/openapi.json, the Authorize dialog of the bearer scheme, a response model, and raise no script
error and no Content-Security-Policy violation."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest
from conftest import data_path
from server_helpers import api_server, make_settings, prepare_database, server_env

CHROMIUM = Path("/usr/bin/chromium")
OFFLINE_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--no-first-run", "--no-pings",
                "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"]

pytestmark = pytest.mark.browser

if not CHROMIUM.exists():
    pytest.skip(f"Chromium not found at {CHROMIUM}: scripts/test installs it (scripts/services runs "
                "apt-get install -y chromium chromium-driver when run as root)", allow_module_level=True)
from playwright import sync_api  # noqa: E402 - the test extra installs it; only the browser may be missing


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("docs-browser")
    settings = make_settings(data_dir)
    db, *_ = prepare_database(settings, [("s", "pose-tracking", "val", data_path("poseval", "basic", "gt"),
                                          "posetrack")])
    db.dispose()
    with api_server(server_env(data_dir, embedded="true"), data_dir / "server.log", embedded=True) as url:
        yield url


@pytest.fixture(scope="module")
def visit(base):
    """The /docs page loaded offline: (page, requests made, requests refused, console errors)."""
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=OFFLINE_ARGS, headless=True)
        context = browser.new_context(viewport={"width": 1400, "height": 1000}, service_workers="block")
        made, refused, problems = [], [], []

        def route(request_route):
            url = request_route.request.url
            if url.startswith(base + "/") or url == base:
                made.append(url)
                request_route.continue_()
            else:
                refused.append(url)
                request_route.abort("internetdisconnected")

        context.route("**/*", route)
        page = context.new_page()
        page.set_default_timeout(30_000)
        page.on("console", lambda m: problems.append(m.text) if m.type in ("error", "warning") else None)
        page.on("pageerror", lambda e: problems.append(f"pageerror: {e}"))
        page.goto(f"{base}/docs")
        page.wait_for_selector(".opblock-summary")
        yield page, made, refused, problems
        context.close()
        browser.close()


def test_docs_render_every_operation_offline(base, visit):
    page, made, refused, problems = visit
    document = httpx.get(f"{base}/openapi.json").json()
    expected = sorted(f"{method.upper()} {path}" for path, item in document["paths"].items() for method in item)
    page.wait_for_function(f"document.querySelectorAll('.opblock').length >= {len(expected)}")
    summaries = page.locator(".opblock-summary")
    shown = sorted(f"{summaries.nth(i).locator('.opblock-summary-method').inner_text().strip()} "
                   f"{summaries.nth(i).locator('.opblock-summary-path').get_attribute('data-path')}"
                   for i in range(summaries.count()))
    assert shown == expected
    assert page.locator(".info .title").inner_text().startswith(document["info"]["title"])
    assert page.locator(".errors-wrapper").count() == 0  # Swagger UI's panel of schema / resolver errors
    assert refused == []  # nothing was even attempted off the server
    assert {url.split("?")[0].removeprefix(base) for url in made} >= {
        "/docs", "/docs/assets/swagger-ui.css", "/docs/assets/swagger-ui-bundle.js", "/docs/assets/start.js",
        "/docs/openapi-3.0.json"}
    assert [p for p in problems if "Content Security Policy" in p or "pageerror" in p or "Failed" in p] == []


def test_docs_offer_the_bearer_scheme_and_show_the_models(visit):
    page, _, refused, problems = visit
    page.locator("button.authorize").first.click()
    dialog = page.locator(".dialog-ux .modal-ux")
    dialog.wait_for()
    text = dialog.inner_text()
    assert "token" in text and "http, Bearer" in text and "pt_..." in text
    page.locator(".dialog-ux .close-modal").click()
    page.locator("#operations-participant-me_api_v1_me_get .opblock-summary").click()
    page.locator("#operations-participant-me_api_v1_me_get .responses-table").first.wait_for()
    block = page.locator("#operations-participant-me_api_v1_me_get").inner_text()
    assert "is_admin" in block and "401" in block and "missing Authorization header" in block
    assert refused == [] and [p for p in problems if "pageerror" in p] == []
