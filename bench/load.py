"""Load on the Celery deployment, loopback only and bounded in time: N concurrent uploads while
leaderboards are requested at a fixed rate, then every upload must be evaluated.

Deployment: ``posetrack-server serve --processes N`` (uvicorn, ``--api-processes``, default 1) +
one ``celery worker`` (2 processes, beat) + PostgreSQL and Redis on 127.0.0.1 (a fresh database
and Redis db, dropped afterwards). GT: the poseval conformance case ``basic`` (3 sequences);
each upload is its predictions. The uploads (and the polling until they are evaluated) run in a
separate client process, so that the 50 upload threads do not hold up the leaderboard client's
event loop, which measures.

Phases
1. reference, measured in the same run on the idle server: 200 sequential leaderboard requests
   (one connection, each sent when the last is answered), the same open-loop reads as in phase 2
   for 5 s, and one upload (request latency and upload -> finished);
2. load: ``--uploads`` uploads started at once (threads, one connection each) while leaderboard
   GETs are scheduled open-loop at ``--rate`` per second for ``--duration`` seconds over 20
   keep-alive connections; a request's latency counts from its scheduled time, so queueing
   under overload is measured, not hidden;
3. drain: each uploader polls its submission as ``posetrack-submit upload --wait`` does (at
   once, then after 0.25 s, each wait 1.5 times longer, at most 5 s; also while the leaderboard
   load runs) until it is final, bounded by ``--drain-timeout``. Upload -> finished comes from
   the evaluations' ``finished_at`` in the database, so the polling interval is not in it.

Prints p50/p99 of leaderboard and upload latency with their ratios to the idle reference, the
achieved request rate, the time until all uploads were evaluated, the evaluation throughput, and
whether the target holds: leaderboard p99 <= 50 ms and <= 5x the p99 of the same open-loop reads
on the idle server. (The sequential reference is printed too; it has no wake-ups, so under any
paced load, uploads or not, its ratio is larger.)
Exit code 1 if an upload was not evaluated or any response was an error (not for a missed target).

Usage: python bench/load.py [--uploads 50] [--rate 200] [--duration 60] [--short] [--api-processes N]
                            [--validation-processes N] [--identity] [--json out.json]
``--short`` (CI): 20 s at the same rate with the same 50 uploads.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import httpx

from server.client.context import FINAL
from server.client.submitting import POLL_FIRST, next_poll
from server.devstack import (
    api_server,
    celery_worker,
    fresh_postgres_database,
    fresh_redis_db,
    postgres_reachable,
    prepare_database,
    redis_reachable,
    server_env,
    zip_folder,
)

REPO = Path(__file__).resolve().parent.parent

CHALLENGE, TASK, SPLIT = "load", "pose-tracking", "test"
CONNECTIONS = 20
IDLE_PACED_SECONDS = 5.0


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


def prepare(data_dir: Path, database_url: str, broker: str, gt: Path) -> str:
    from server.settings import Settings

    settings = Settings(database_url=database_url, broker_url=broker, data_dir=data_dir, daily_quota=10_000,
                        total_quota=10_000, write_rate_per_minute=0)
    db, _admin, token, _ = prepare_database(settings, [(CHALLENGE, TASK, SPLIT, gt, "posetrack")])
    db.dispose()
    return token


class Board:
    """Raw keep-alive HTTP/1.1 GETs (a client library would cost more CPU than the server). They
    accept gzip, as browsers and httpx do, unless ``identity``; bodies are read, not decoded."""

    def __init__(self, base: str, identity: bool = False):
        self.host, port = base.removeprefix("http://").split(":")
        self.port = int(port)
        self.last_length = 0  # the body length of the latest response
        self.request = (f"GET /api/v1/challenges/{CHALLENGE}/leaderboard?task={TASK}&split={SPLIT} HTTP/1.1\r\n"
                        f"Host: {self.host}:{self.port}\r\n"
                        f"Accept-Encoding: {'identity' if identity else 'gzip, deflate'}\r\n\r\n").encode()

    async def connect(self):
        return await asyncio.open_connection(self.host, self.port)

    async def get(self, reader, writer) -> int:
        writer.write(self.request)
        await writer.drain()
        head = await reader.readuntil(b"\r\n\r\n")
        length = 0
        for line in head.split(b"\r\n"):
            if line.lower().startswith(b"content-length:"):
                length = int(line.split(b":", 1)[1])
        await reader.readexactly(length)
        self.last_length = length
        return int(head[9:12])


async def idle_board(board: Board, count: int) -> list[float]:
    reader, writer = await board.connect()
    await board.get(reader, writer)
    times = []
    for _ in range(count):
        started = time.perf_counter()
        await board.get(reader, writer)
        times.append(time.perf_counter() - started)
    writer.close()
    return times


async def paced_board(board: Board, rate: float, duration: float) -> tuple[list[float], list[int], float, list]:
    """Open loop: request i is due at t0 + i / rate; latency = completion - due time. Also
    returns (due time - t0, latency, how late the client sent it) of each request, for where in
    the load the slow ones fall."""
    queue: asyncio.Queue = asyncio.Queue()
    latencies, statuses, timeline = [], [], []

    async def connection():
        reader, writer = await board.connect()
        while (due := await queue.get()) is not None:
            sent = time.perf_counter()
            statuses.append(await board.get(reader, writer))
            latencies.append(time.perf_counter() - due)
            timeline.append((due - t0, latencies[-1], sent - due))
        writer.close()

    workers = [asyncio.create_task(connection()) for _ in range(CONNECTIONS)]
    t0 = time.perf_counter()
    total = int(rate * duration)
    for i in range(total):
        due = t0 + i / rate
        if (delay := due - time.perf_counter()) > 0:
            await asyncio.sleep(delay)
        queue.put_nowait(due)
    for _ in workers:
        queue.put_nowait(None)
    await asyncio.gather(*workers)
    return latencies, statuses, time.perf_counter() - t0, timeline


def slow_by_second(timeline: list, threshold: float) -> list[list]:
    """[[second of the load, requests over ``threshold`` s, the slowest in ms]] for seconds with any."""
    seconds: dict[int, list[float]] = {}
    for offset, latency, _ in timeline:
        if latency > threshold:
            seconds.setdefault(int(offset), []).append(latency)
    return [[second, len(slow), round(max(slow) * 1e3, 1)] for second, slow in sorted(seconds.items())]


def upload(client: httpx.Client, base: str, token: str, payload: bytes, name: str) -> tuple[float, int, int | None, float]:
    """(request latency, status, submission id, start time (wall clock, as the database's))."""
    started, wall = time.perf_counter(), time.time()
    response = client.post(f"{base}/api/v1/challenges/{CHALLENGE}/tasks/{TASK}/splits/{SPLIT}/submissions",
                           headers={"Authorization": f"Bearer {token}"}, data={"method_name": name},
                           files={"file": ("submission.zip", payload)})
    body = response.json() if response.status_code == 202 else {}
    return time.perf_counter() - started, response.status_code, body.get("id"), wall


def wait_final(client: httpx.Client, base: str, token: str, submission_id: int, deadline: float) -> str:
    """Poll one submission as ``posetrack-submit upload --wait`` does (at once, then after 0.25 s,
    each wait 1.5 times longer, at most 5 s) until it is final; its status ('timeout' if not)."""
    delay = POLL_FIRST
    while True:
        status = client.get(f"{base}/api/v1/submissions/{submission_id}",
                            headers={"Authorization": f"Bearer {token}"}).json()["status"]
        if status in FINAL or time.perf_counter() > deadline:
            return status if status in FINAL else "timeout"
        time.sleep(delay)
        delay = next_poll(delay)


def upload_and_wait(client: httpx.Client, base: str, token: str, payload: bytes, name: str, drain_timeout: float):
    """What one participant does: upload, then wait for the result."""
    result = upload(client, base, token, payload, name)
    final = wait_final(client, base, token, result[2], time.perf_counter() + drain_timeout) \
        if result[2] is not None else "refused"
    return (*result, final)


def finished_times(database_url: str) -> dict[int, float]:
    """{submission id: wall-clock time its evaluation finished}, from the database: upload ->
    finished without the uploader's polling interval in it."""
    from sqlalchemy import create_engine, text

    engine = create_engine(database_url)
    try:
        with engine.connect() as connection:
            rows = connection.execute(text("SELECT submission_id, finished_at FROM evaluations "
                                           "WHERE status = 'finished'")).all()
    finally:
        engine.dispose()
    return {submission_id: at.timestamp() for submission_id, at in rows}


def _processes() -> dict[int, tuple[int, str, float]]:
    """{pid: (parent pid, command line, CPU seconds used)} of every process (Linux /proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        found[int(entry.name)] = (int(fields[1]), cmdline, (int(fields[11]) + int(fields[12])) / tick)
    return found


def api_cpu(port: int, api_processes: int) -> tuple[float, float]:
    """CPU seconds so far of the serving process(es) of ``serve --port PORT`` and of the
    processes they spawned (intake / validation): (serving, spawned). With ``--processes N``
    the serving processes are the supervisor's spawned children and the helpers theirs."""
    table = _processes()
    root = {pid for pid, (_, cmd, _) in table.items() if "server.cli serve" in cmd and f"--port {port}" in cmd}

    def spawned(parents: set[int]) -> set[int]:
        return {pid for pid, (parent, cmd, _) in table.items() if parent in parents and "spawn_main" in cmd}

    serving = root if api_processes == 1 else spawned(root)
    return sum(table[p][2] for p in serving), sum(table[p][2] for p in spawned(serving))


def upload_burst(base: str, token: str, payload: bytes, count: int, drain_timeout: float) -> list:
    """In the client process: ``count`` participants at once (a thread and a connection each),
    each uploading and then waiting for its result as posetrack-submit does."""
    # One client for all threads (a connection each): a client per upload built an SSL context
    # each, about 1 s of CPU for 50, taken from the two cores the server runs on.
    limits = httpx.Limits(max_connections=count, max_keepalive_connections=count)
    with httpx.Client(timeout=300, limits=limits) as client, ThreadPoolExecutor(max_workers=count) as pool:
        futures = [pool.submit(upload_and_wait, client, base, token, payload, f"load {i}", drain_timeout)
                   for i in range(count)]
        return [f.result() for f in futures]


def ready() -> bool:
    return True


def run(args) -> dict:
    gt = REPO / "tests" / "data" / "poseval" / "basic"
    if not gt.exists():
        sys.exit(f"needs {gt}")
    payload = zip_folder(gt / "pred")
    work = Path(tempfile.mkdtemp(prefix="posetrack-load-"))
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        token = prepare(work, database_url, broker, gt / "gt")
        extra = {} if args.validation_processes is None else {"validation_processes": args.validation_processes}
        extra.update(item.split("=", 1) for item in args.set)
        if args.worker_nice:
            extra["worker_nice"] = args.worker_nice
        env = server_env(work, database_url, broker, write_rate_per_minute=0, sweep_interval_seconds=2, **extra)
        serve_args = ["--processes", str(args.api_processes)] if args.api_processes != 1 else []
        with api_server(env, work / "api.log", embedded=False, extra_args=serve_args) as base, \
                celery_worker(env, work / "worker.log", concurrency=2):
            board = Board(base, identity=args.identity)
            # 1. reference on the idle server
            with httpx.Client(timeout=300) as client:
                ref_upload, status, ref_id, ref_wall, ref_final = upload_and_wait(client, base, token, payload,
                                                                                     "reference", 120)
            assert (status, ref_final) == (202, "finished"), (status, ref_final)
            idle = asyncio.run(idle_board(board, 200))
            # the same open-loop reads as under load, on the idle server: what the uploads add
            idle_paced, idle_statuses, _, _ = asyncio.run(paced_board(board, args.rate, IDLE_PACED_SECONDS))
            assert set(idle_statuses) == {200}, sorted(set(idle_statuses))
            # 2. load; the client process is started (and its imports done) before the clock runs.
            # perf_counter is CLOCK_MONOTONIC, comparable across the two processes.
            with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as client:
                client.submit(ready).result()
                port = int(base.rsplit(":", 1)[1])
                cpu_before = api_cpu(port, args.api_processes)
                t0_wall = time.time()
                burst = client.submit(upload_burst, base, token, payload, args.uploads, args.drain_timeout)
                latencies, statuses, elapsed, timeline = asyncio.run(paced_board(board, args.rate, args.duration))
                results = burst.result()  # once every upload is evaluated (or the drain timed out)
                cpu = [b - a for a, b in zip(cpu_before, api_cpu(port, args.api_processes))]
            finished_at = finished_times(database_url)  # 3. drained in the client process
    ids = [r[2] for r in results if r[2] is not None]
    finished = sum(1 for r in results if r[4] == "finished")
    upload_times = [r[0] for r in results]
    to_finished = [finished_at[r[2]] - r[3] for r in results if r[2] in finished_at]
    drained = max(finished_at[i] for i in ids if i in finished_at) - t0_wall if finished else float("nan")
    ref_finish = finished_at[ref_id] - ref_wall
    summary = {
        "uploads": args.uploads, "uploads_accepted": len(ids), "uploads_finished": finished,
        "upload_statuses": sorted({r[1] for r in results}), "final_statuses": sorted({r[4] for r in results}),
        "board_requests": len(latencies), "board_errors": sum(s != 200 for s in statuses),
        "board_rate_target": args.rate, "board_rate_achieved": len(latencies) / elapsed,
        "board_p50_ms": percentile(latencies, 0.5) * 1e3, "board_p99_ms": percentile(latencies, 0.99) * 1e3,
        "board_idle_p50_ms": percentile(idle, 0.5) * 1e3, "board_idle_p99_ms": percentile(idle, 0.99) * 1e3,
        "board_idle_paced_p50_ms": percentile(idle_paced, 0.5) * 1e3,
        "board_idle_paced_p99_ms": percentile(idle_paced, 0.99) * 1e3,
        "upload_p50_s": percentile(upload_times, 0.5), "upload_p99_s": percentile(upload_times, 0.99),
        "upload_idle_s": ref_upload,
        "finished_p50_s": percentile(to_finished, 0.5), "finished_p99_s": percentile(to_finished, 0.99),
        "all_evaluated_after_s": drained, "evaluations_per_s": finished / drained if drained == drained else 0.0,
        "reference_upload_to_finished_s": ref_finish,
        "api_serving_cpu_s": cpu[0], "api_spawned_cpu_s": cpu[1],
        "board_over_50ms_by_second": slow_by_second(timeline, 0.05),
        # how late the client itself sent: the part of a latency that is the load generator's
        "board_send_late_p50_ms": percentile([late for *_, late in timeline], 0.5) * 1e3,
        "board_send_late_p99_ms": percentile([late for *_, late in timeline], 0.99) * 1e3,
        "board_body_bytes": board.last_length, "board_encoding": "identity" if args.identity else "gzip",
    }
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--uploads", type=int, default=50)
    parser.add_argument("--rate", type=float, default=200.0)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--drain-timeout", type=float, default=300.0)
    parser.add_argument("--short", action="store_true", help="CI variant: 20 s of load")
    parser.add_argument("--validation-processes", type=int, default=None,
                        help="POSETRACK_VALIDATION_PROCESSES of the API (default: the server's own default)")
    parser.add_argument("--api-processes", type=int, default=1, help="serve --processes (uvicorn worker processes)")
    parser.add_argument("--worker-nice", type=int, default=0,
                        help="POSETRACK_WORKER_NICE of the Celery worker (its processes yield the cores to the API)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="another server setting, e.g. --set intake_processes=0 --set board_cache_url=off")
    parser.add_argument("--identity", action="store_true",
                        help="leaderboard reads ask for uncompressed bodies (default: Accept-Encoding: gzip, deflate)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    if args.short:
        args.duration = min(args.duration, 20.0)
    for reason in (postgres_reachable(), redis_reachable()):
        if reason:
            sys.exit(f"skipped: {reason}")
    s = run(args)
    print(f"uploads: {s['uploads_accepted']}/{s['uploads']} accepted (statuses {s['upload_statuses']}), "
          f"{s['uploads_finished']} evaluated; all evaluated {s['all_evaluated_after_s']:.1f} s after the start "
          f"({s['evaluations_per_s']:.2f} evaluations/s)")
    print(f"upload request p50 / p99: {s['upload_p50_s']:.2f} / {s['upload_p99_s']:.2f} s "
          f"= {s['upload_p50_s'] / s['upload_idle_s']:.1f}x / {s['upload_p99_s'] / s['upload_idle_s']:.1f}x "
          f"the idle upload ({s['upload_idle_s']:.3f} s)")
    print(f"upload -> finished p50 / p99: {s['finished_p50_s']:.1f} / {s['finished_p99_s']:.1f} s")
    print(f"leaderboard: {s['board_requests']} requests, {s['board_errors']} errors, "
          f"{s['board_rate_achieved']:.0f}/s of {s['board_rate_target']:.0f}/s target, "
          f"{s['board_body_bytes']} bytes each at the end ({s['board_encoding']}); "
          f"p50 / p99 {s['board_p50_ms']:.1f} / {s['board_p99_ms']:.1f} ms = "
          f"{s['board_p50_ms'] / s['board_idle_p50_ms']:.1f}x / {s['board_p99_ms'] / s['board_idle_p99_ms']:.1f}x "
          f"the sequential idle reads ({s['board_idle_p50_ms']:.1f} / {s['board_idle_p99_ms']:.1f} ms)")
    print(f"leaderboard on the idle server at the same rate ({IDLE_PACED_SECONDS:g} s, same open loop): p50 / p99 "
          f"{s['board_idle_paced_p50_ms']:.1f} / {s['board_idle_paced_p99_ms']:.1f} ms; under load "
          f"{s['board_p50_ms'] / s['board_idle_paced_p50_ms']:.1f}x / {s['board_p99_ms'] / s['board_idle_paced_p99_ms']:.1f}x that")
    print(f"CPU used during the load: serving process(es) {s['api_serving_cpu_s']:.1f} s, "
          f"their intake/validation processes {s['api_spawned_cpu_s']:.1f} s")
    print(f"leaderboard requests sent late by the client itself (from its due time): p50 / p99 "
          f"{s['board_send_late_p50_ms']:.1f} / {s['board_send_late_p99_ms']:.1f} ms")
    slow = s["board_over_50ms_by_second"]
    print("leaderboard requests over 50 ms by second of the load (second: count, slowest ms): "
          + (", ".join(f"{sec}: {n}, {worst}" for sec, n, worst in slow) or "none"))
    met = s["board_p99_ms"] <= 50 and s["board_p99_ms"] <= 5 * s["board_idle_paced_p99_ms"]
    print(f"target (leaderboard p99 <= 50 ms and <= 5x the idle p99 at the same rate) {'met' if met else 'NOT met'}: "
          f"p99 {s['board_p99_ms']:.1f} ms beside upload p99 {s['upload_p99_s']:.2f} s "
          f"({args.api_processes} API process(es){''.join(', ' + item for item in args.set)}"
          f"{f', worker nice {args.worker_nice}' if args.worker_nice else ''}"
          f"{', uncompressed reads' if args.identity else ''}"
          f"{'' if args.validation_processes is None else f', validation processes {args.validation_processes}'})")
    if args.json:
        args.json.write_text(json.dumps(s, indent=2))
    ok = s["uploads_finished"] == s["uploads"] and s["board_errors"] == 0 and s["upload_statuses"] == [202]
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
