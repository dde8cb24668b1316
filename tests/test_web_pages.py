"""HTML pages in-process (embedded app, SQLite, in-process worker) on the tiny synthetic benchmark
with GT-derived submissions: valid HTML, accessible tables, working internal links, security
headers, visibility rules, the token and upload forms, failed-submission errors."""

from __future__ import annotations

import io
import re
import time
import zipfile
import zlib
from collections import deque
from html.parser import HTMLParser
from urllib.parse import urljoin, urlparse

import pytest

from tests.server_helpers import degraded_copy, embedded_env, submit, wait_status, zip_folder

CHALLENGE = "synth"
TASKS = ("pose-estimation", "pose-tracking")
VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}
SVG_SELF_CLOSING = {"line", "circle", "rect", "polyline", "path"}


class PageChecker(HTMLParser):
    """Strict enough for our pages: balanced tags, unique ids, captions and scoped headers on every
    table, labelled form controls, no inline scripts or style attributes; collects links."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.problems, self.links, self.ids, self.labels, self.controls = [], [], [], set(), set(), []
        self.tables, self.doctype = [], False
        self.in_script = False

    def handle_decl(self, decl):
        self.doctype = self.doctype or decl.lower() == "doctype html"

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "style" in a:
            self.problems.append(f"style attribute on <{tag}>")
        if any(k.startswith("on") for k in a):
            self.problems.append(f"inline event handler on <{tag}>")
        if "id" in a:
            if a["id"] in self.ids:
                self.problems.append(f"duplicate id {a['id']!r}")
            self.ids.add(a["id"])
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])
        if tag in ("link",) and a.get("href"):
            self.links.append(a["href"])
        if tag == "script":
            if not a.get("src"):
                self.problems.append("inline <script>")
            else:
                self.links.append(a["src"])
        if tag == "label" and a.get("for"):
            self.labels.add(a["for"])
        if tag in ("input", "select", "textarea") and a.get("type") not in ("hidden", "checkbox"):
            self.controls.append(a.get("id"))
        if tag == "table":
            self.tables.append({"caption": False, "th_without_scope": 0})
        if tag == "caption" and self.tables:
            self.tables[-1]["caption"] = True
        if tag == "th" and self.tables and a.get("scope") not in ("col", "row", "colgroup", "rowgroup"):
            self.tables[-1]["th_without_scope"] += 1
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        if tag not in VOID and tag not in SVG_SELF_CLOSING:
            self.problems.append(f"self-closed <{tag}/>")
        before = list(self.stack)
        self.handle_starttag(tag, attrs)
        self.stack = before

    def handle_endtag(self, tag):
        if tag in VOID:
            self.problems.append(f"end tag for void <{tag}>")
            return
        if not self.stack or self.stack[-1] != tag:
            self.problems.append(f"</{tag}> closes <{self.stack[-1] if self.stack else 'nothing'}>")
            if tag in self.stack:
                while self.stack.pop() != tag:
                    pass
            return
        self.stack.pop()

    def verdict(self) -> list[str]:
        out = list(self.problems)
        if not self.doctype:
            out.append("no <!DOCTYPE html>")
        if self.stack:
            out.append(f"unclosed tags {self.stack}")
        for i, table in enumerate(self.tables):
            if not table["caption"]:
                out.append(f"table {i} without <caption>")
            if table["th_without_scope"]:
                out.append(f"table {i}: {table['th_without_scope']} <th> without scope")
        for control in self.controls:
            if control not in self.labels:
                out.append(f"form control {control!r} without a <label for>")
        return out


def check_html(text: str) -> PageChecker:
    checker = PageChecker()
    checker.feed(text)
    checker.close()
    return checker


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from baselines.synth import generate_benchmark

    root = tmp_path_factory.mktemp("web-pages")
    bench = generate_benchmark("tiny", 0, root / "bench")
    gt = bench / "test" / "gt"
    gts = [(CHALLENGE, task, "test", gt, "posetrack") for task in TASKS]
    half = degraded_copy(gt, root / "half", keep_every=2)
    with embedded_env(root / "data", gts) as env:
        env.ids = {}
        for task in TASKS:
            for who, token, folder, public in (("perfect", env.user_token, gt, True), ("half", env.other_token, half, True),
                                               ("secret", env.user_token, half, False)):
                response = submit(env.client, "", token, CHALLENGE, task, "test", zip_folder(folder),
                                  method_name=who, public=str(public).lower(), description=f"{who} predictions",
                                  paper_url="https://example.org/paper")
                assert response.status_code == 202, response.text
                env.ids[(task, who)] = response.json()["id"]
        for key, submission_id in env.ids.items():
            view = wait_status(env.client, "", submission_id, timeout=120, token=env.admin_token)
            assert view["status"] == "finished", (key, view)
        for task in TASKS:  # a board section built before the last result is served, marked as
            deadline = time.monotonic() + 60  # updating, while its rebuild runs (slow on a busy machine)
            while 'class="updating"' in env.client.get(f"/challenges/{CHALLENGE}?task={task}&split=test").text:
                assert time.monotonic() < deadline, f"the {task} board stayed 'updating' for 60 s"
                time.sleep(0.05)
        env.root = root
        yield env


def broken_zip() -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        bundle.writestr("000006_synth_test.json", '{"images": [], "annotations": "not a list"}')
    return buffer.getvalue()


def signed_in(env, token):
    env.client.cookies.clear()
    response = env.client.post("/token", data={"token": token}, follow_redirects=False)
    assert response.status_code == 303
    return response


def test_every_page_is_valid_html_and_every_internal_link_returns_200(app):
    signed_in(app, app.user_token)
    seen, queue, checked = set(), deque(["/"]), 0
    while queue:
        path = queue.popleft()
        if path in seen:
            continue
        seen.add(path)
        response = app.client.get(path)
        assert response.status_code == 200, (path, response.status_code, response.text[:300])
        if not response.headers["content-type"].startswith("text/html") or path.startswith("/docs"):
            continue
        checker = check_html(response.text)
        assert checker.verdict() == [], path
        checked += 1
        for link in checker.links:
            target = urlparse(urljoin("http://testserver" + path, link))
            local = target.path + (f"?{target.query}" if target.query else "")
            if target.netloc == "testserver" and local not in seen:
                queue.append(local)
    # index, 2 boards x every column x both directions, 6 submissions, token and submit forms
    assert checked >= 50, (checked, sorted(seen))
    app.client.cookies.clear()


def test_pages_send_security_headers(app):
    for path in ("/", f"/challenges/{CHALLENGE}", f"/submissions/{app.ids[('pose-tracking', 'perfect')]}", "/token",
                 "/static/app.js"):
        headers = app.client.get(path).headers
        csp = headers["content-security-policy"]
        assert "script-src 'self'" in csp and "unsafe-inline" not in csp and "frame-ancestors 'none'" in csp
        assert headers["x-content-type-options"] == "nosniff"


def test_leaderboard_numbers_come_from_the_stored_results(app):
    text = app.client.get(f"/challenges/{CHALLENGE}?task=pose-tracking&split=test").text
    rows = re.findall(r'<tr data-submission="(\d+)">.*?<td data-value="([^"]*)">', text, re.S)
    # First numeric cell after the card columns is the rank, then MOTA.
    assert [int(r[0]) for r in rows] == [app.ids[("pose-tracking", "perfect")], app.ids[("pose-tracking", "half")]]
    perfect = re.search(rf'data-submission="{app.ids[("pose-tracking", "perfect")]}">(.*?)</tr>', text, re.S).group(1)
    assert '<td data-value="100.0">100.0' in perfect  # GT as predictions: MOTA 100


def test_private_submissions_stay_off_the_board_and_hidden_from_others(app):
    secret = app.ids[("pose-tracking", "secret")]
    app.client.cookies.clear()
    board = app.client.get(f"/challenges/{CHALLENGE}?task=pose-tracking&split=test").text
    assert f'data-submission="{secret}"' not in board
    assert app.client.get(f"/submissions/{secret}").status_code == 404
    signed_in(app, app.other_token)
    assert app.client.get(f"/submissions/{secret}").status_code == 404
    signed_in(app, app.user_token)
    assert app.client.get(f"/submissions/{secret}").status_code == 200
    app.client.cookies.clear()
    bearer = app.client.get(f"/submissions/{secret}", headers={"Authorization": f"Bearer {app.user_token}"})
    assert bearer.status_code == 200


def test_token_form_sets_an_httponly_strict_cookie(app):
    response = signed_in(app, app.user_token)
    cookie = response.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie and "path=/" in cookie
    own = app.client.get("/token").text
    assert f'href="/submissions/{app.ids[("pose-tracking", "secret")]}"' in own  # the team's private one is listed
    app.client.cookies.clear()


def test_unknown_token_is_refused_with_the_reason(app):
    app.client.cookies.clear()
    response = app.client.post("/token", data={"token": "pt_not-a-token"}, follow_redirects=False)
    assert response.status_code == 401
    assert "invalid or revoked token" in response.text
    assert "set-cookie" not in response.headers


def test_upload_form_shows_the_same_errors_as_the_api(app):
    from html import unescape

    api = submit(app.client, "", app.other_token, CHALLENGE, "pose-tracking", "test", broken_zip(), method_name="x")
    assert api.status_code == 422
    signed_in(app, app.other_token)
    page = app.client.post(f"/challenges/{CHALLENGE}/submit", data={"board": "pose-tracking/test", "method_name": "x"},
                           files={"file": ("broken.zip", broken_zip(), "application/zip")})
    assert page.status_code == 422
    body = api.json()
    assert f'id="upload-error">{body["detail"]}</p>' in page.text
    table = page.text.split('id="problems"')[1].split("</table>")[0]
    shown = [[unescape(re.sub(r"<[^>]+>", "", cell)) for cell in re.findall(r"<td>(.*?)</td>", row)]
             for row in re.findall(r"<tr>(<td>.*?)</tr>", table, re.S)]
    assert shown == [[e["file"], e["path"], e["found"], e["expected"]] for e in body["errors"]]
    assert len(shown) >= 1
    app.client.cookies.clear()


def test_upload_form_without_sign_in_asks_for_the_token(app):
    app.client.cookies.clear()
    page = app.client.post(f"/challenges/{CHALLENGE}/submit", data={"board": "pose-tracking/test", "method_name": "x"},
                           files={"file": ("broken.zip", broken_zip(), "application/zip")})
    assert page.status_code == 401
    assert "sign in with your API token first" in page.text


def test_valid_upload_through_the_form_redirects_to_its_page(app):
    signed_in(app, app.other_token)
    payload = zip_folder(app.root / "half")
    response = app.client.post(f"/challenges/{CHALLENGE}/submit", follow_redirects=False,
                               data={"board": "pose-estimation/test", "method_name": "form upload", "public": "true"},
                               files={"file": ("half.zip", payload, "application/zip")})
    assert response.status_code == 303
    location = response.headers["location"]
    assert re.fullmatch(r"/submissions/\d+", location)
    wait_status(app.client, "", int(location.rsplit("/", 1)[1]), timeout=120, token=app.other_token)
    page = app.client.get(location).text
    assert "form upload" in page and 'id="per-joint"' in page
    app.client.cookies.clear()


def test_any_column_sorts_on_the_server(app):
    text = app.client.get(f"/challenges/{CHALLENGE}?task=pose-estimation&split=test&sort=method_name:asc").text
    names = re.findall(r'<th scope="row" data-value="([^"]+)">', text)
    assert names == sorted(names) and len(names) >= 2
    assert 'data-key="method_name" data-numeric="false" aria-sort="ascending"' in text


def test_invalid_sort_gets_an_error_page_naming_the_field(app):
    response = app.client.get(f"/challenges/{CHALLENGE}?task=pose-tracking&split=test&sort=bogus")
    assert response.status_code == 422
    assert "<td>query</td><td><code>sort</code></td><td>&#39;bogus&#39;</td>" in response.text


def test_failed_submission_page_lists_its_errors(app):
    from sqlalchemy import select

    from server.models import Evaluation
    from server.services import evaluation

    app.client.app.state.runtime.worker.stop()  # keep the next upload queued
    try:
        response = submit(app.client, "", app.user_token, CHALLENGE, "pose-tracking", "test",
                          zip_folder(app.root / "half"), method_name="doomed")
        submission_id = response.json()["id"]
        with app.db.read_session() as session:
            evaluation_id = session.scalar(select(Evaluation.id).where(Evaluation.submission_id == submission_id))
        plan = evaluation.claim(app.db, app.settings, evaluation_id, "pages-test")
        assert evaluation.record_failure(app.db, plan, "invalid input: 000006_synth_test.json: frame 3 missing\nsecond line")
    finally:
        from server.worker.embedded import EmbeddedWorker

        rt = app.client.app.state.runtime
        # stop() leaves one wake-up sentinel per thread (the sweeper's too) in the queue; take
        # them out, or the new worker thread would read one and exit.
        while not rt.dispatcher.queue.empty():
            rt.dispatcher.take()
        rt.worker = EmbeddedWorker(rt.db, app.settings, rt.dispatcher).start()
    page = app.client.get(f"/submissions/{submission_id}", headers={"Authorization": f"Bearer {app.user_token}"}).text
    assert 'data-status="failed"' in page and "data-poll" not in page
    items = re.findall(r"<li>(.*?)</li>", page.split('id="errors"')[1].split("</ul>")[0])
    assert items == ["invalid input: 000006_synth_test.json: frame 3 missing", "second line"]


def test_csv_and_json_download_links_serve_the_board(app):
    text = app.client.get(f"/challenges/{CHALLENGE}?task=pose-tracking&split=test").text
    csv_link = re.search(r'href="([^"]*format=csv[^"]*)"', text).group(1).replace("&amp;", "&")
    json_link = re.search(r'href="([^"]*format=json[^"]*)"', text).group(1).replace("&amp;", "&")
    csv_text = app.client.get(csv_link).text
    assert csv_text.splitlines()[0].startswith("rank,submission_id,method_name")
    rows = app.client.get(json_link).json()["rows"]
    assert [r["method_name"] for r in rows][:2] == ["perfect", "half"]


def test_a_board_changed_during_a_slow_rebuild_is_served_stale_then_fresh(app):
    import time
    from dataclasses import replace

    from server.web.board import BOARDS

    url = f"/challenges/{CHALLENGE}?task=pose-estimation&split=test"
    deadline = time.monotonic() + 30
    while 'data-fresh="true"' not in app.client.get(url).text:  # earlier tests changed this board too
        assert time.monotonic() < deadline
        time.sleep(0.05)
    key = (app.db.url, CHALLENGE, "pose-estimation", "test", "ap", True, 100)
    BOARDS._sections[key] = replace(BOARDS._sections[key], build_ms=10_000.0)  # as if it took 10 s to build
    response = submit(app.client, "", app.user_token, CHALLENGE, "pose-estimation", "test",
                      zip_folder(app.root / "half"), method_name="late arrival")
    late = response.json()["id"]
    wait_status(app.client, "", late, timeout=120, token=app.user_token)
    stale = app.client.get(url).text
    assert 'data-fresh="false"' in stale and "being updated and will reload by itself" in stale
    assert f'data-submission="{late}"' not in stale  # the previous board, served without waiting
    deadline = time.monotonic() + 30
    while 'data-fresh="true"' not in (page := app.client.get(url).text):
        assert time.monotonic() < deadline, "the rebuilt board never arrived"
        time.sleep(0.05)
    assert f'data-submission="{late}"' in page


def test_submission_status_endpoint_answers_json(app):
    submission_id = app.ids[("pose-tracking", "perfect")]
    assert app.client.get(f"/submissions/{submission_id}/status").json() == {"id": submission_id, "status": "finished"}
    missing = app.client.get("/submissions/999999/status")
    assert missing.status_code == 404 and missing.json() == {"detail": "no submission 999999"}


def test_the_favicon_is_served_as_ico_and_svg_and_linked_from_every_page(app):
    import struct
    import xml.etree.ElementTree as ET

    ico = app.client.get("/favicon.ico")
    assert ico.status_code == 200 and ico.headers["content-type"] == "image/vnd.microsoft.icon"
    reserved, kind, count = struct.unpack("<HHH", ico.content[:6])
    width, height, *_, size, offset = struct.unpack("<BBBBHHII", ico.content[6:22])
    assert (reserved, kind, count, width, height) == (0, 1, 1, 32, 32)
    image = ico.content[offset:offset + size]
    assert image[:8] == b"\x89PNG\r\n\x1a\n" and struct.unpack(">II", image[16:24]) == (32, 32)
    rows = zlib.decompress(image[image.index(b"IDAT") + 4:-16])  # one IDAT chunk, then its CRC and IEND
    pixels = [rows[r * 129 + 1:(r + 1) * 129] for r in range(32)]  # filter byte + 32 RGBA pixels per row
    colours = {bytes(row[i:i + 4]) for row in pixels for i in range(0, 128, 4)}
    assert b"\xff\xff\xff\xff" in colours and len(colours) > 3  # the white figure on the coloured square
    svg = app.client.get("/favicon.svg")
    assert svg.headers["content-type"].startswith("image/svg+xml")
    assert ET.fromstring(svg.text).tag == "{http://www.w3.org/2000/svg}svg"
    for path in ("/", f"/challenges/{CHALLENGE}", "/token"):
        page = app.client.get(path).text
        assert '<link rel="icon" href="/favicon.svg"' in page and '<link rel="icon" href="/favicon.ico"' in page
