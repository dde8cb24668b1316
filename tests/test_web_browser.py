"""Browser tests of the leaderboard pages: Playwright (Python) driving Debian's Chromium against
the server running as subprocesses (the API on SQLite and the stand-alone embedded worker) on a
free loopback port, loaded with the tiny synthetic benchmark and the bundled baselines.

Chromium: ``/usr/bin/chromium`` (Debian package ``chromium``; ``.ci/run`` installs it with apt).
Playwright's own browser downloads are never used. Baseline predictions are computed once per
(benchmark bytes, baseline source) and kept in pytest's cache directory, because L-JPA takes
minutes; everything after that is evaluated by the server during the test.
"""

from __future__ import annotations

import hashlib
import shutil
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.server_helpers import REPO_ROOT, Process, free_port, prepare_database, server_env, submit, zip_folder

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"]
CHALLENGE = "posetrack-synth"
TASKS = ("pose-estimation", "pose-tracking")

pytestmark = pytest.mark.browser

if not CHROMIUM.exists():
    pytest.skip(f"Chromium not found at {CHROMIUM}: scripts/test installs it (scripts/services runs "
                "apt-get install -y chromium chromium-driver when run as root)", allow_module_level=True)
from playwright import sync_api  # noqa: E402 - the test extra installs it; only the browser may be missing

# The API without its in-process worker, so the tests decide when evaluations run.
SERVE = """
import sys, uvicorn
from server.api.app import create_app
from server.settings import get_settings
uvicorn.run(create_app(get_settings(), start_worker=False), host="127.0.0.1", port=int(sys.argv[1]), log_level="warning")
"""


def _source_digest(bench: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted((bench / "test").rglob("*")) + sorted((REPO_ROOT / "baselines").rglob("*.py")):
        if path.is_file():
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _baseline_predictions(bench: Path, cache_root: Path) -> dict[str, Path]:
    from baselines.runner import BASELINE_NAMES, run_baseline

    folder = cache_root / _source_digest(bench)
    out = {}
    for name in BASELINE_NAMES:
        target = folder / name
        if not any(target.glob("*.json")):
            partial = folder / f"{name}.partial"
            shutil.rmtree(partial, ignore_errors=True)
            run_baseline(name, bench, "test", partial)
            partial.rename(target)
        out[name] = target
    return out


class Worker:
    """``posetrack-server worker --embedded`` as a subprocess that can be stopped and restarted."""

    def __init__(self, env: dict, log_dir: Path):
        self.env, self.log_dir, self.process, self.runs = env, log_dir, None, 0

    def start(self) -> None:
        if self.process is None:
            self.runs += 1
            self.process = Process([sys.executable, "-m", "server.cli", "worker", "--embedded"], self.env,
                                   self.log_dir / f"worker-{self.runs}.log")
            self.process.wait_for_log("embedded worker on", timeout=60)

    def stop(self) -> None:
        if self.process is not None:
            self.process.stop()
            self.process = None


class Site:
    def __init__(self, base, settings, db, tokens, worker, baselines, bench, shots):
        self.base, self.settings, self.db, self.tokens = base, settings, db, tokens
        self.worker, self.baselines, self.bench, self.shots = worker, baselines, bench, shots
        self.client = httpx.Client(base_url=base, timeout=60)

    def wait_finished(self, ids: list[int], timeout: float = 180) -> None:
        deadline = time.monotonic() + timeout
        while True:
            statuses = [self.client.get(f"/api/v1/submissions/{i}",
                                        headers={"Authorization": f"Bearer {self.tokens['admin']}"}).json()["status"]
                        for i in ids]
            if all(s == "finished" for s in statuses):
                return
            assert not any(s in ("failed", "cancelled") for s in statuses), statuses
            assert time.monotonic() < deadline, f"submissions not finished after {timeout} s: {statuses}"
            time.sleep(0.3)


@pytest.fixture(scope="module")
def site(tmp_path_factory, request):
    from baselines.synth import generate_benchmark
    from tests.server_helpers import make_settings

    root = tmp_path_factory.mktemp("web-browser")
    bench = generate_benchmark("tiny", 0, root / "bench")
    baselines = _baseline_predictions(bench, Path(request.config.cache.mkdir("web-baseline-predictions")))
    data_dir = root / "data"
    settings = make_settings(data_dir)
    gts = [(CHALLENGE, task, split, bench / split / "gt", "posetrack") for task in TASKS for split in ("val", "test")]
    db, admin, alice, bob = prepare_database(settings, gts)
    env = server_env(data_dir, embedded="true", write_rate_per_minute=0, daily_quota=50, total_quota=100,
                     sweep_interval_seconds=3600)
    port = free_port()
    server = Process([sys.executable, "-c", SERVE, str(port)], env, root / "server.log")
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(f"{base}/health", timeout=1).status_code == 200:
                break
        except httpx.TransportError:
            pass
        assert server.popen.poll() is None and time.monotonic() < deadline, server.log()[-3000:]
        time.sleep(0.1)
    worker = Worker(env, root)
    shots = root / "screenshots"
    shots.mkdir()
    result = Site(base, settings, db, {"admin": admin, "alice": alice, "bob": bob}, worker, baselines, bench, shots)
    result.baseline_ids = []
    for name, folder in baselines.items():
        payload = zip_folder(folder)
        for task in TASKS:
            response = submit(result.client, "", admin, CHALLENGE, task, "test", payload, method_name=name,
                              is_baseline="true", description=f"bundled baseline {name}", extra_data="synthetic train split")
            assert response.status_code == 202, response.text
            result.baseline_ids.append(response.json()["id"])
    worker.start()
    try:
        yield result
    finally:
        worker.stop()
        server.stop()
        result.client.close()
        db.dispose()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True)
        yield chromium
        chromium.close()


@pytest.fixture
def page(browser):
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    tab = context.new_page()
    tab.set_default_timeout(30_000)
    yield tab
    context.close()


def open_board(site, page, task: str, split: str = "test") -> None:
    """Open a leaderboard; one served while its rebuild runs reloads itself until fresh."""
    page.goto(f"{site.base}/challenges/{CHALLENGE}?task={task}&split={split}")
    page.wait_for_selector("#board-section[data-fresh=true]")


def _board_methods(page) -> list[str]:
    return page.locator("#leaderboard tbody th[scope=row] > a").all_inner_texts()


def test_submission_page_refreshes_from_running_to_finished(site, page):
    from sqlalchemy import select

    from server.models import Evaluation
    from server.services import evaluation

    site.wait_finished(site.baseline_ids)  # never stop the worker in the middle of an evaluation
    site.worker.stop()  # this test plays the worker, so it decides when the evaluation runs
    try:
        payload = zip_folder(site.baselines["argmax"])
        response = submit(site.client, "", site.tokens["alice"], CHALLENGE, "pose-tracking", "test", payload,
                          method_name="alice-live")
        assert response.status_code == 202, response.text
        submission_id = response.json()["id"]
        with site.db.read_session() as session:
            evaluation_id = session.scalar(select(Evaluation.id).where(Evaluation.submission_id == submission_id))
        assert evaluation.claim(site.db, site.settings, evaluation_id, "browser-test") is not None
        page.goto(f"{site.base}/submissions/{submission_id}")
        assert page.locator("#status").inner_text() == "running"
        assert page.locator("#per-joint").count() == 0
        page.screenshot(path=str(site.shots / "submission-running.png"), full_page=True)
        assert evaluation.run_in_process(site.db, site.settings, evaluation_id, "browser-test") == "finished"
        # No reload from the test: the page's script polls and reloads itself.
        page.wait_for_selector("#status[data-status=finished]", timeout=20_000)
        page.wait_for_selector("#per-joint")
        assert page.locator("#per-joint tbody tr").count() == 4  # MOTA, MOTP, precision, recall
        assert page.locator("#per-sequence tbody tr").count() == 3  # the tiny test split's sequences
        page.screenshot(path=str(site.shots / "submission-finished.png"), full_page=True)
    finally:
        site.worker.start()


@pytest.mark.parametrize("task", TASKS)
def test_leaderboard_shows_every_baseline(site, page, task):
    site.wait_finished(site.baseline_ids)
    open_board(site, page, task)
    baseline_rows = page.locator("#leaderboard tbody tr.baseline")
    names = baseline_rows.locator("th[scope=row] > a").all_inner_texts()
    assert sorted(names) == sorted(site.baselines)
    assert baseline_rows.locator(".badge").all_inner_texts() == ["baseline"] * len(site.baselines)
    page.screenshot(path=str(site.shots / f"leaderboard-{task}.png"), full_page=True)


def test_sorting_by_a_column_reorders_rows(site, page):
    site.wait_finished(site.baseline_ids)
    open_board(site, page, "pose-tracking")
    assert page.locator("#leaderboard").get_attribute("data-complete") == "true"
    method = page.locator("#leaderboard thead th[data-key=method_name]")
    method.locator("a").click()
    ascending = _board_methods(page)
    assert method.get_attribute("aria-sort") == "ascending"
    assert ascending == sorted(ascending, key=str.lower) and len(ascending) >= len(site.baselines)
    method.locator("a").click()
    assert _board_methods(page) == ascending[::-1]
    assert method.get_attribute("aria-sort") == "descending"
    motp = page.locator("#leaderboard thead th[data-key=motp]")
    index = page.locator("#leaderboard thead th").evaluate_all("cells => cells.map(c => c.dataset.key)").index("motp")
    cells = page.locator(f"#leaderboard tbody tr > :nth-child({index + 1})")
    motp.locator("a").click()
    values = [float(v) for v in cells.evaluate_all("cells => cells.map(c => c.dataset.value)")]
    assert values == sorted(values, reverse=True) and motp.get_attribute("aria-sort") == "descending"
    motp.locator("a").click()
    values = [float(v) for v in cells.evaluate_all("cells => cells.map(c => c.dataset.value)")]
    assert values == sorted(values) and motp.get_attribute("aria-sort") == "ascending"
    assert "sort=motp" in page.url  # the address keeps the order, so a reload or a shared link shows it too
    page.screenshot(path=str(site.shots / "leaderboard-sorted-motp.png"), full_page=True)


def test_failed_upload_shows_its_errors(site, page, tmp_path):
    broken = tmp_path / "broken.zip"
    import io
    import zipfile

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        bundle.writestr("000006_synth_test.json", '{"images": [], "annotations": "not a list"}')
    broken.write_bytes(buffer.getvalue())
    api = submit(site.client, "", site.tokens["bob"], CHALLENGE, "pose-tracking", "test", broken.read_bytes(),
                 filename="broken.zip", method_name="bob-broken")
    assert api.status_code == 422
    expected = api.json()

    page.goto(f"{site.base}/token")
    page.fill("#token", site.tokens["bob"])
    page.click("form[action='/token'] button")
    page.wait_for_selector("text=Signed in as")
    page.goto(f"{site.base}/challenges/{CHALLENGE}/submit")
    page.select_option("#board", "pose-tracking/test")
    page.set_input_files("#file", str(broken))
    page.fill("#method_name", "bob-broken")
    page.click("form[enctype] button[type=submit]")
    page.wait_for_selector("#problems")
    assert page.locator("#upload-error").inner_text() == expected["detail"]
    shown = [[cell.strip() for cell in row] for row in page.locator("#problems tbody tr").evaluate_all(
        "rows => rows.map(r => Array.from(r.cells).map(c => c.textContent))")]
    assert shown == [[e["file"], e["path"], e["found"], e["expected"]] for e in expected["errors"]]
    assert len(shown) >= 1
    page.screenshot(path=str(site.shots / "upload-errors.png"), full_page=True)


@pytest.mark.parametrize("task, plots", [("pose-tracking", ("scatter", "difficulty", "threshold", "joints")),
                                         ("pose-estimation", ("scatter", "difficulty", "joints"))])
def test_plots_are_present_and_not_empty(site, page, task, plots):
    site.wait_finished(site.baseline_ids)
    open_board(site, page, task)
    for name in plots:
        svg = page.locator(f"#plot-{name} svg")
        box = svg.bounding_box()
        assert box is not None and box["width"] > 100 and box["height"] > 100, name
        assert svg.locator(".empty").count() == 0, name
        marks = svg.locator("circle, rect, polyline").count()
        assert marks >= {"scatter": len(site.baselines), "threshold": len(site.baselines)}.get(name, 3), (name, marks)
    page.screenshot(path=str(site.shots / f"plots-{task}.png"), full_page=True)
