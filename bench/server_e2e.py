"""Server end-to-end latency, printed as ratios against ``posetrack-eval`` measured in the same run.

1. Upload-to-finished latency of a val-scale submission (synthetic benchmark size "val": 170
   sequences; predictions of the ``argmax`` baseline) through ``posetrack-server serve``:
   embedded (SQLite + in-process worker) and Celery (PostgreSQL + Redis + a celery worker
   subprocess, evaluated as a chord over chunks). Reference: the offline evaluator on the same
   files -- in-process (load + validate + evaluate) and the ``posetrack-eval evaluate`` command.
   Target: median end-to-end within 1.5x of the offline evaluator.
2. Leaderboard latency under 50 concurrent clients on loopback (asyncio + httpx, each client
   requesting in a closed loop). Target: p99 < 50 ms.

Usage: python bench/server_e2e.py [--repeats 5] [--requests 40] [--size val] [--work-dir DIR]
Needs PostgreSQL and Redis on 127.0.0.1 for the Celery part (skipped with a note otherwise).
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import subprocess
import sys
import time
from pathlib import Path

import httpx

from server.devstack import (
    api_server,
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    postgres_reachable,
    redis_reachable,
    run_cli,
    server_env,
    zip_folder,
)

REPO = Path(__file__).resolve().parent.parent

CHALLENGE, TASK, SPLIT = "bench", "pose-tracking", "val"


def prepare_inputs(work: Path, size: str) -> tuple[Path, Path]:
    from baselines.runner import run_baseline
    from baselines.synth import generate_benchmark

    bench = work / f"benchmark-{size}"
    if not (bench / "benchmark.json").exists():
        print(f"generating the '{size}' synthetic benchmark in {bench} ...", flush=True)
        generate_benchmark(size, 0, bench)
    pred = bench / "predictions" / "argmax"
    if not any(pred.glob("*.json")):
        print("running the argmax baseline on the val split ...", flush=True)
        run_baseline("argmax", bench, SPLIT, pred)
    return bench / SPLIT / "gt", pred


def offline_in_process(gt: Path, pred: Path) -> float:
    from evaluator.evaluate import evaluate
    from evaluator.formats import load_collection
    from evaluator.validation import validate_submission

    started = time.perf_counter()
    gt_c, _ = load_collection(gt, "gt")
    pred_c, read = load_collection(pred, "pred")
    validate_submission(gt_c, pred_c, tasks=(TASK,), read_report=read)
    evaluate(gt_c, pred_c, tasks=(TASK,), per_sequence=True)
    return time.perf_counter() - started


def offline_cli(gt: Path, pred: Path, out: Path) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "evaluator.cli", "evaluate", str(gt), str(pred), "--tasks", TASK,
                    "--per-sequence", "--output-json", str(out), "-q"], check=True, cwd=REPO, capture_output=True)
    return time.perf_counter() - started


def setup_server_data(env: dict, gt: Path) -> str:
    for args in (["migrate"], ["load-gt", "--challenge", CHALLENGE, "--task", TASK, "--split", SPLIT, str(gt)]):
        done = run_cli(args, env)
        assert done.returncode == 0, done.stderr
    created = run_cli(["create-user", f"bench{time.time_ns()}", "--team", "bench"], env)
    assert created.returncode == 0, created.stderr
    return created.stdout.strip().splitlines()[-1]


def upload_latencies(base: str, token: str, payload: bytes, repeats: int, gt: Path, pred: Path) -> list[tuple[float, float]]:
    """(server upload->finished, offline in-process) pairs, measured alternately so that load
    from other processes on the machine affects both alike."""
    url = f"{base}/api/v1/challenges/{CHALLENGE}/tasks/{TASK}/splits/{SPLIT}/submissions"
    pairs = []
    with httpx.Client(timeout=300) as client:
        for _ in range(repeats):
            reference = offline_in_process(gt, pred)
            started = time.perf_counter()
            response = client.post(url, headers={"Authorization": f"Bearer {token}"}, data={"method_name": "bench"},
                                   files={"file": ("sub.zip", payload)})
            response.raise_for_status()
            submission_id = response.json()["id"]
            while True:
                body = client.get(f"{base}/api/v1/submissions/{submission_id}",
                                  headers={"Authorization": f"Bearer {token}"}).json()
                if body["status"] in ("finished", "failed"):
                    break
                time.sleep(0.02)  # a tighter poll would steal the server's CPU from the evaluation
            if body["status"] != "finished":
                raise RuntimeError(f"submission failed: {body['error']}")
            pairs.append((time.perf_counter() - started, reference))
    return pairs


async def _get(reader, writer, request: bytes) -> None:
    """One keep-alive GET on an open connection; reads the status line, headers and body."""
    writer.write(request)
    await writer.drain()
    head = await reader.readuntil(b"\r\n\r\n")
    if not head.startswith(b"HTTP/1.1 200"):
        raise RuntimeError(f"leaderboard request failed: {head[:80]!r}")
    length = 0
    for line in head.split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            length = int(line.split(b":", 1)[1])
    await reader.readexactly(length)


async def _leaderboard_load(base: str, clients: int, requests_each: int) -> list[float]:
    # A minimal HTTP/1.1 client on raw asyncio streams: a full client library would spend more
    # CPU per request than the server and, on a shared 2-core machine, measure itself.
    host, port = base.removeprefix("http://").split(":")
    request = (f"GET /api/v1/challenges/{CHALLENGE}/leaderboard?task={TASK}&split={SPLIT} HTTP/1.1\r\n"
               f"Host: {host}:{port}\r\n\r\n").encode()

    async def one_client() -> list[float]:
        reader, writer = await asyncio.open_connection(host, int(port))
        await _get(reader, writer, request)  # connect and warm outside the measurement
        times = []
        for _ in range(requests_each):
            started = time.perf_counter()
            await _get(reader, writer, request)
            times.append(time.perf_counter() - started)
        writer.close()
        return times

    results = await asyncio.gather(*(one_client() for _ in range(clients)))
    return [t for times in results for t in times]


def leaderboard_latencies(base: str, clients: int, requests_each: int) -> list[float]:
    return asyncio.run(_leaderboard_load(base, clients, requests_each))


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q / 100 * (len(ordered) - 1)))]


def report_mode(name: str, pairs: list[tuple[float, float]], board: list[float]) -> None:
    latencies = [server for server, _ in pairs]
    ratios = [server / reference for server, reference in pairs]
    print(f"{name:9s} upload->finished median {statistics.median(latencies) * 1000:8.1f} ms "
          f"(offline in-process alongside: median {statistics.median(r for _, r in pairs) * 1000:.1f} ms); "
          f"ratio median {statistics.median(ratios):4.2f}x, per run {', '.join(f'{r:.2f}' for r in ratios)} "
          f"(target <= 1.5x)")
    print(f"{name:9s} leaderboard x{CLIENTS[0]} clients: p50 {percentile(board, 50) * 1000:6.2f} ms  "
          f"p99 {percentile(board, 99) * 1000:6.2f} ms  ({len(board)} requests; target p99 < 50 ms)")


CLIENTS = [50]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--requests", type=int, default=40, help="leaderboard requests per client")
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--size", default="val", help="synthetic benchmark size (val = PoseTrack-val scale)")
    parser.add_argument("--work-dir", type=Path, default=REPO / ".cache" / "server_e2e")
    parser.add_argument("--skip-celery", action="store_true")
    args = parser.parse_args()
    args.work_dir.mkdir(parents=True, exist_ok=True)
    gt, pred = prepare_inputs(args.work_dir, args.size)
    payload = zip_folder(pred)
    print(f"submission: {len(list(pred.glob('*.json')))} sequences, {len(payload) / 1e6:.1f} MB zipped")

    CLIENTS[0] = args.clients
    offline_in_process(gt, pred)  # warm the file cache and imports
    cli = offline_cli(gt, pred, args.work_dir / "offline.json")
    print(f"reference: posetrack-eval command line {cli * 1000:.1f} ms (incl. interpreter start); the in-process "
          f"evaluator (load + validate + evaluate) is timed alongside every upload")

    run_dir = args.work_dir / f"run-{time.time_ns()}"
    embedded_env = server_env(run_dir / "embedded", daily_quota=10000, total_quota=10000, write_rate_per_minute=0)
    embedded_env["POSETRACK_EMBEDDED"] = "true"
    token = setup_server_data(embedded_env, gt)
    with api_server(embedded_env, args.work_dir / "embedded-api.log", embedded=True) as base:
        upload_latencies(base, token, payload, 1, gt, pred)  # warm the server's GT cache
        pairs = upload_latencies(base, token, payload, args.repeats, gt, pred)
        board = leaderboard_latencies(base, args.clients, args.requests)
    report_mode("embedded", pairs, board)

    reason = postgres_reachable() or redis_reachable()
    if args.skip_celery or reason:
        print(f"celery    skipped: {reason or '--skip-celery'}")
        return
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(run_dir / "celery", database_url, broker, daily_quota=10000,
                         total_quota=10000, write_rate_per_minute=0)
        token = setup_server_data(env, gt)
        with celery_worker(env, args.work_dir / "celery-worker.log", concurrency=2), \
                api_server(env, args.work_dir / "celery-api.log", embedded=False) as base:
            upload_latencies(base, token, payload, 1, gt, pred)  # warm both workers' GT caches
            upload_latencies(base, token, payload, 1, gt, pred)
            pairs = upload_latencies(base, token, payload, args.repeats, gt, pred)
            board = leaderboard_latencies(base, args.clients, args.requests)
        report_mode("celery", pairs, board)


if __name__ == "__main__":
    main()
