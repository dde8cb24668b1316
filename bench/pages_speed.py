"""Leaderboard page render time with 1,000 submissions on one leaderboard, against the 200 ms target.

    python bench/pages_speed.py [--submissions 1000] [--partner 200] [--requests 50]

Set-up (not timed): the tiny synthetic benchmark's test GT as challenge ``bench`` (pose tracking
and pose estimation), a few real evaluations (GT and degraded copies of it, evaluated by the
evaluator exactly as the worker does, per sequence included), stored through the evaluation
service (``record_success``) as ``--submissions`` tracking and ``--partner`` estimation
submissions of distinct teams' methods. Then, in-process through the ASGI app, measured in the
same run:

  reference   GET /api/v1/challenges/bench/leaderboard (JSON, the service's cached body)
  warm        GET /challenges/bench (tracking board, 100 rows + 4 plots), nothing changed
  all rows    the same with ?rows=all (1,000 rows in the HTML)
  changed     a new submission finished just before each request (leaderboard version bumped)
  cold        the first request of a fresh process (every result JSON parsed once)
  submission  GET /submissions/{id}

Prints p50 / p99 of the server time (the route's Server-Timing, where present) and of the wall
time per request, the ratio to the 200 ms target and the ratio to the reference.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

TARGET_MS = 200.0


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


def evaluations(gt: Path, work: Path) -> dict[str, list[dict]]:
    """Real evaluator results for a handful of prediction sets, per task."""
    from evaluator.evaluate import evaluate
    from evaluator.formats import load_collection
    from server.devstack import degraded_copy

    gt_collection, _ = load_collection(gt, role="gt")
    folders = [gt] + [degraded_copy(gt, work / f"keep{k}", keep_every=k) for k in (2, 3, 4, 5)]
    out = {"pose-tracking": [], "pose-estimation": []}
    for folder in folders:
        pred, _ = load_collection(folder, role="pred")
        for task in out:
            out[task].append(evaluate(gt_collection, pred, protocol="posetrack", tasks=(task,), per_sequence=True))
    return out


def seed(db, settings, split_id: int, team_ids: list[int], user_id: int, results: list[dict], count: int,
         start: int) -> list[int]:
    """``count`` finished submissions, stored as the worker stores them."""
    from server.models import Evaluation, Submission
    from server.services import evaluation

    ids = []
    for i in range(count):
        with db.session() as session:
            submission = Submission(split_id=split_id, team_id=team_ids[i % len(team_ids)], user_id=user_id,
                                    method_name=f"method-{start + i:04d}", description="bench", is_baseline=i < 4,
                                    is_public=True, hidden=False, status="running", upload_dir="bench",
                                    upload_sha256="0" * 64, num_sequences=3)
            session.add(submission)
            session.flush()
            row = Evaluation(submission_id=submission.id, gt_version_id=1, evaluator_version=evaluation.EVALUATOR_VERSION,
                             status="running", attempts=1, claimed_by="bench")
            session.add(row)
            session.flush()
            plan = evaluation.Plan(row.id, submission.id, "bench", Path("."), Path("."), "posetrack", "", 3)
        assert evaluation.record_success(db, plan, results[i % len(results)])
        ids.append(plan.submission_id)
    return ids


STALE = []  # per "changed" request: served the previous board while the new one was built


def measure(client, path: str, requests: int, before=None) -> tuple[list[float], list[float]]:
    server, wall = [], []
    for _ in range(requests):
        if before is not None:
            before()
        started = time.perf_counter()
        response = client.get(path)
        wall.append((time.perf_counter() - started) * 1000)
        assert response.status_code == 200, (path, response.status_code, response.text[:300])
        if before is not None:
            STALE.append('data-fresh="false"' in response.text)
        timing = response.headers.get("server-timing", "")
        if "dur=" in timing:
            server.append(float(timing.split("dur=")[1]))
    return server, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--submissions", type=int, default=1000)
    parser.add_argument("--partner", type=int, default=200)
    parser.add_argument("--requests", type=int, default=50)
    args = parser.parse_args()

    from fastapi.testclient import TestClient

    from baselines.synth import generate_benchmark
    from server.api.app import create_app
    from server.devstack import make_settings, prepare_database
    from server.services import accounts, catalog

    work = Path(tempfile.mkdtemp(prefix="pages-speed-"))
    started = time.perf_counter()
    bench = generate_benchmark("tiny", 0, work / "bench")
    gt = bench / "test" / "gt"
    results = evaluations(gt, work)
    settings = make_settings(work / "data")
    db, *_ = prepare_database(settings, [("bench", task, "test", gt, "posetrack") for task in results])
    with db.session() as session:
        tracking = catalog.find_split(session, "bench", "pose-tracking", "test").split_id
        estimation = catalog.find_split(session, "bench", "pose-estimation", "test").split_id
        teams = [accounts.get_or_create_team(session, f"team-{i:03d}").id for i in range(100)]
    seed(db, settings, tracking, teams, 1, results["pose-tracking"], args.submissions, 0)
    seed(db, settings, estimation, teams, 1, results["pose-estimation"], args.partner, 0)
    print(f"set-up: {args.submissions} tracking + {args.partner} estimation submissions in "
          f"{time.perf_counter() - started:.1f} s ({work})")

    page = "/challenges/bench?task=pose-tracking&split=test"
    with TestClient(create_app(settings, start_worker=False)) as client:
        cold_server, cold_wall = measure(client, page, 1)
        rows = {}
        rows["reference"] = measure(client, "/api/v1/challenges/bench/leaderboard?task=pose-tracking&split=test",
                                    args.requests)
        rows["warm"] = measure(client, page, args.requests)
        rows["all rows"] = measure(client, page + "&rows=all", args.requests)
        counter = [args.submissions]

        def one_more():
            seed(db, settings, tracking, teams, 1, results["pose-tracking"], 1, counter[0])
            counter[0] += 1

        rows["changed"] = measure(client, page, max(5, args.requests // 5), before=one_more)
        time.sleep(0.1)
        from server.web.board import BOARDS

        for _ in range(100):  # the last rebuild, to report how long a board stays stale after a change
            client.get(page)
            section = BOARDS._sections.get((db.url, "bench", "pose-tracking", "test", "mota", True, 100))
            if section is not None and 'data-fresh="true"' in client.get(page).text:
                break
            time.sleep(0.1)
        rebuild_ms = section.build_ms
        rows["submission"] = measure(client, "/submissions/1", args.requests)
        rows["cold"] = (cold_server, cold_wall)
    reference = statistics.median(rows["reference"][1])
    print(f"\n{'case':<12} {'server p50':>10} {'server p99':>10} {'wall p50':>9} {'wall p99':>9} "
          f"{'p99/200ms':>9} {'p50/ref':>8}")
    for name, (server, wall) in rows.items():
        s50 = f"{percentile(server, 50):.1f}" if server else "-"
        s99 = f"{percentile(server, 99):.1f}" if server else "-"
        worst = percentile(server or wall, 99)
        print(f"{name:<12} {s50:>10} {s99:>10} {percentile(wall, 50):>9.1f} {percentile(wall, 99):>9.1f} "
              f"{worst / TARGET_MS:>9.2f} {percentile(wall, 50) / reference:>8.1f}")
    print(f"\nafter a change: {sum(STALE)} of {len(STALE)} requests served the previous board (marked updating, "
          f"reloaded by the page); a rebuild of this board took {rebuild_ms:.0f} ms")
    print(f"times in ms; reference = cached JSON leaderboard, p50 {reference:.1f} ms; "
          f"target: page server time < {TARGET_MS:.0f} ms (p99/200ms below 1.00)")
    db.dispose()


if __name__ == "__main__":
    main()
