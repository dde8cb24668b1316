"""Submissions per hour that one worker core evaluates at PoseTrack-val size, and what the API
spends per upload: the figures behind the capacity section of docs/server.md.

    python bench/worker_throughput.py [--uploads 6] [--cache DIR]

Set: ``bench/eval_speed.py``'s val-shaped generator (170 sequences of 100 frames, 30 labeled,
5-10 people, predictions on every frame). Stack: ``posetrack-server serve`` + one
``celery worker --concurrency 1`` (one pool process = one core) on PostgreSQL and Redis. One
upload warms the GT caches; then ``--uploads`` uploads are sent back to back and drained.
Printed: CPU seconds of the worker's pool process per submission (3600 / that = submissions per
hour per core when the core is the worker's alone), the same from the wall time between the
first claim and the last finish (lower on a shared machine), and the API process' CPU seconds
per upload (receiving, unpacking, validating; with its intake processes).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from scale import CHALLENGE, SPLIT, TASK, _api_pid, cpu_seconds, descendants  # noqa: E402


def _upload(client, base: str, token: str, payload: bytes) -> int:
    response = client.post(f"{base}/api/v1/challenges/{CHALLENGE}/tasks/{TASK}/splits/{SPLIT}/submissions",
                           headers={"Authorization": f"Bearer {token}"}, data={"method_name": "throughput"},
                           files={"file": ("sub.zip", payload)})
    response.raise_for_status()
    return response.json()["id"]


def _wait(client, base: str, token: str, ids: list[int]) -> None:
    for submission_id in ids:
        while True:
            body = client.get(f"{base}/api/v1/submissions/{submission_id}", headers={"Authorization": f"Bearer {token}"}).json()
            if body["status"] in ("finished", "failed"):
                break
            time.sleep(0.2)
        if body["status"] != "finished":
            raise SystemExit(f"submission {submission_id} failed: {body['error']}")


def _span(database_url: str, ids: list[int]) -> float:
    from sqlalchemy import func, select

    from server.db import Database
    from server.models import Evaluation

    db = Database(database_url)
    try:
        with db.read_session() as session:
            first, last = session.execute(select(func.min(Evaluation.started_at), func.max(Evaluation.finished_at))
                                          .where(Evaluation.submission_id.in_(ids))).one()
    finally:
        db.dispose()
    return (last - first).total_seconds()


def main() -> None:
    import httpx
    from eval_speed import generate

    from server.devstack import (
        api_server,
        celery_worker,
        fresh_postgres_database,
        fresh_redis_db,
        run_cli,
        server_env,
        zip_folder,
    )

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--uploads", type=int, default=6)
    parser.add_argument("--cache", type=Path, default=ROOT / ".cache" / "bench_scale" / "x1")
    args = parser.parse_args()
    gt, pred = generate(args.cache, 170)
    payload = zip_folder(pred)
    size = sum(f.stat().st_size for f in pred.glob("*.json"))
    print(f"val-size submission: 170 sequences, {size / 1e6:.0f} MB JSON, {len(payload) / 1e6:.1f} MB zipped", flush=True)
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        work = args.cache.parent / f"throughput-{time.time_ns()}"
        env = server_env(work, database_url, broker, daily_quota=1000, total_quota=1000, write_rate_per_minute=0,
                         max_upload_bytes=10**9)
        for command in (["migrate"], ["load-gt", "--challenge", CHALLENGE, "--task", TASK, "--split", SPLIT, str(gt)]):
            done = run_cli(command, env, timeout=600)
            if done.returncode != 0:
                raise SystemExit(done.stderr)
        token = run_cli(["create-user", "tp", "--team", "tp"], env).stdout.strip().splitlines()[-1]
        with celery_worker(env, work / "worker.log", concurrency=1) as worker, \
                api_server(env, work / "api.log", embedded=False) as base, httpx.Client(timeout=600) as client:
            _wait(client, base, token, [_upload(client, base, token, payload)])  # warm: GT parsed by API and worker
            serving = _api_pid(base)  # and its intake processes (started by the warm-up upload)
            api, pool = [serving, *descendants(serving)], [worker.popen.pid, *descendants(worker.popen.pid)]
            api_before, pool_before = cpu_seconds(api), cpu_seconds(pool)
            started = time.perf_counter()
            ids = [_upload(client, base, token, payload) for _ in range(args.uploads)]
            uploaded = time.perf_counter() - started
            api_cpu = (cpu_seconds(api) - api_before) / args.uploads
            _wait(client, base, token, ids)
            worker_cpu = (cpu_seconds(pool) - pool_before) / args.uploads
            span = _span(database_url, ids)
    per_wall = span / args.uploads
    print(f"{args.uploads} uploads sent in {uploaded:.1f} s; API processes {api_cpu:.2f} s CPU per upload "
          f"(receive, unpack, validate) = {3600 / api_cpu:.0f} uploads per hour per API core")
    print(f"worker (1 pool process): {worker_cpu:.2f} s CPU per submission = {3600 / worker_cpu:.0f} submissions per hour "
          f"per core; wall, first claim to last finish: {span:.1f} s = {per_wall:.2f} s per submission = "
          f"{3600 / per_wall:.0f} per hour on this (shared) machine")


if __name__ == "__main__":
    main()
