"""10x the data: a PoseTrack-val-shaped set N times larger, against the 1x set in the same run.

    python bench/eval_speed.py --scale 10 [--cache DIR]     (or: python bench/scale.py --scale 10)

Both sets come from ``bench/eval_speed.py``'s generator (170 x N sequences of 100 frames, 30
labeled, 5-10 people, noisy tracked predictions on every frame). For each set:

  offline   a ``posetrack-eval evaluate --per-sequence`` process (both tasks, every metric, the
            default bootstrap): CPU time, and its peak memory (VmHWM above the interpreter with
            the evaluator imported) against the set's JSON size (GT + predictions)
  server    upload -> finished (wall time, and CPU time of the API and worker processes) of the prediction zip through ``posetrack-server serve`` with
            PostgreSQL, Redis and a ``celery worker --concurrency 2`` on fresh data (default
            chord thresholds: 1x runs as one task, 10x as a chord); a cold upload (neither API nor
            worker has parsed the GT yet) and a warm one; peak memory of the API process and of
            the largest worker process against the JSON size (the API's: its serving process or
            an intake process, whichever peaked higher)

Printed ratios (targets of issue 19): time at N x over time at 1 x (<= N), peak memory over the
JSON size (<= 3x). Needs PostgreSQL and Redis on 127.0.0.1 for the server part (skipped with a
note otherwise); the 10x set takes ~1.5 GB in the cache directory.
"""

from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

VAL_SEQUENCES = 170
CHALLENGE, TASK, SPLIT = "scale", "pose-tracking", "val"


@dataclass
class Offline:
    cpu: float
    peak: int


@dataclass
class Online:
    cold: float
    warm: float
    cold_cpu: float  # CPU seconds of the API process and every worker process during the upload
    warm_cpu: float
    api_peak: int
    worker_peak: int
    chunks: int | None


def json_size(gt: Path, pred: Path) -> int:
    return sum(f.stat().st_size for folder in (gt, pred) for f in folder.glob("*.json"))


def offline(gt: Path, pred: Path) -> Offline:
    code = (
        "import re;from click.testing import CliRunner;from evaluator.cli import cli;"
        "import evaluator.commands.evaluate, evaluator.results;"
        "hwm=lambda: int(re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1));"
        "base=hwm();"
        f"r=CliRunner().invoke(cli,['evaluate',{str(gt)!r},{str(pred)!r},'--quiet','--per-sequence']);"
        "print(base, hwm(), r.exit_code)"
    )
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout.split()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out[2] != "0":
        raise SystemExit(f"evaluate failed on {gt}")
    return Offline((after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime), (int(out[1]) - int(out[0])) * 1024)


def peak_rss(pid: int) -> int:
    """VmHWM (bytes) of a live process; 0 once it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0
    found = re.search(r"VmHWM:\s+(\d+)", text)
    return int(found.group(1)) * 1024 if found else 0


def cpu_seconds(pids: list[int]) -> float:
    """utime + stime of live processes (their own, not their children's)."""
    import os

    total = 0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def descendants(pid: int) -> list[int]:
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            parents[int(stat.parent.name)] = int(fields[1])
        except (OSError, IndexError, ValueError):
            continue
    found, frontier = [], [pid]
    while frontier:
        parent = frontier.pop()
        children = [child for child, ppid in parents.items() if ppid == parent]
        found += children
        frontier += children
    return found


def _upload(client, base: str, token: str, payload: Path) -> tuple[float, int]:
    """Upload -> finished. The zip is sent from its file, as posetrack-submit sends it: httpx
    sending a 514 MB bytes object took 17 s where the file took about 1 s (see docs/server.md)."""
    started = time.perf_counter()
    with open(payload, "rb") as archive:
        response = client.post(f"{base}/api/v1/challenges/{CHALLENGE}/tasks/{TASK}/splits/{SPLIT}/submissions",
                               headers={"Authorization": f"Bearer {token}"}, data={"method_name": "scale"},
                               files={"file": ("sub.zip", archive, "application/zip")})
    response.raise_for_status()
    submission_id = response.json()["id"]
    while True:
        body = client.get(f"{base}/api/v1/submissions/{submission_id}", headers={"Authorization": f"Bearer {token}"}).json()
        if body["status"] in ("finished", "failed"):
            break
        time.sleep(0.1)
    if body["status"] != "finished":
        raise SystemExit(f"submission failed: {body['error']}")
    return time.perf_counter() - started, submission_id


def _chunks(database_url: str, submission_id: int) -> int | None:
    from sqlalchemy import select

    from server.db import Database
    from server.models import Evaluation

    db = Database(database_url)
    try:
        with db.read_session() as session:
            return session.scalar(select(Evaluation.chunks_total).where(Evaluation.submission_id == submission_id))
    finally:
        db.dispose()


def online(gt: Path, pred: Path, work: Path, payload: Path) -> Online:
    import httpx

    from server.devstack import api_server, celery_worker, fresh_postgres_database, fresh_redis_db, run_cli, server_env

    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(work / f"run-{time.time_ns()}", database_url, broker, daily_quota=100, write_rate_per_minute=0,
                         max_upload_bytes=8 * 10**9, max_uncompressed_bytes=16 * 10**9)
        for args in (["migrate"], ["load-gt", "--challenge", CHALLENGE, "--task", TASK, "--split", SPLIT, str(gt)]):
            done = run_cli(args, env, timeout=3600)
            if done.returncode != 0:
                raise SystemExit(done.stderr)
        created = run_cli(["create-user", "scale", "--team", "scale"], env)
        token = created.stdout.strip().splitlines()[-1]
        with celery_worker(env, work / "worker.log", concurrency=2) as worker, \
                api_server(env, work / "api.log", embedded=False) as base, httpx.Client(timeout=3600) as client:
            serving = _api_pid(base)

            def processes() -> list[int]:  # the API with its intake processes (spawned on first use), the worker's
                return [serving, *descendants(serving), worker.popen.pid, *descendants(worker.popen.pid)]

            before = cpu_seconds(processes())  # processes that appear later start from 0
            cold, submission_id = _upload(client, base, token, payload)
            middle = cpu_seconds(processes())
            warm, _ = _upload(client, base, token, payload)
            after = cpu_seconds(processes())
            api_peak = max(peak_rss(pid) for pid in [serving, *descendants(serving)])
            worker_peak = max(peak_rss(pid) for pid in [worker.popen.pid, *descendants(worker.popen.pid)])
        return Online(cold, warm, middle - before, after - middle, api_peak, worker_peak, _chunks(database_url, submission_id))


def _api_pid(base: str) -> int:
    """The pid listening on the API's port (``ss`` would need iproute2: read /proc/net/tcp)."""
    port = int(base.rsplit(":", 1)[1])
    inodes = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        if int(fields[1].split(":")[1], 16) == port and fields[3] == "0A":  # LISTEN
            inodes.add(fields[9])
    for fd in Path("/proc").glob("[0-9]*/fd/*"):
        try:
            target = fd.readlink().as_posix()
        except OSError:
            continue
        if target.startswith("socket:[") and target[8:-1] in inodes:
            return int(fd.parent.parent.name)
    raise RuntimeError(f"no process listens on port {port}")


def run(scale: int, cache: Path, skip_server: bool = False) -> None:
    from eval_speed import generate

    from server.devstack import postgres_reachable, redis_reachable, zip_folder

    sets = {}
    for factor in (1, scale):
        print(f"generating / reusing the {factor}x set ({VAL_SEQUENCES * factor} sequences) ...", flush=True)
        sets[factor] = generate(cache / f"x{factor}", VAL_SEQUENCES * factor)
    results: dict[int, tuple[Offline, Online | None, int]] = {}
    reason = "--skip-server" if skip_server else (postgres_reachable() or redis_reachable())
    for factor, (gt, pred) in sets.items():
        size = json_size(gt, pred)
        off = offline(gt, pred)
        on = None
        if not reason:
            payload = cache / "server" / f"x{factor}.zip"  # kept beside the set it zips
            if not payload.exists() or payload.stat().st_mtime < pred.stat().st_mtime:
                payload.parent.mkdir(parents=True, exist_ok=True)
                partial = payload.with_suffix(".part")
                partial.write_bytes(zip_folder(pred))
                partial.rename(payload)
            on = online(gt, pred, cache / "server" / f"x{factor}", payload)
        results[factor] = (off, on, size)
        line = (f"{factor:3d}x: {VAL_SEQUENCES * factor} sequences, {size / 1e6:.0f} MB JSON | offline {off.cpu:.1f} s CPU, "
                f"peak {off.peak / 1e6:.0f} MB = {off.peak / size:.2f}x JSON")
        if on is not None:
            line += (f" | server cold {on.cold:.1f} s ({on.cold_cpu:.1f} s CPU), warm {on.warm:.1f} s "
                     f"({on.warm_cpu:.1f} s CPU) "
                     f"({f'chord of {on.chunks} chunks' if on.chunks else 'one task'}), "
                     f"API peak {on.api_peak / 1e6:.0f} MB = {on.api_peak / size:.2f}x, "
                     f"worker peak {on.worker_peak / 1e6:.0f} MB = {on.worker_peak / size:.2f}x JSON")
        print(line, flush=True)
    (off1, on1, _), (offn, onn, sizen) = results[1], results[scale]
    print(f"time ratio {scale}x / 1x (target <= {scale}): offline {offn.cpu / off1.cpu:.2f}", end="")
    if on1 is not None and onn is not None:
        print(f", server cold {onn.cold / on1.cold:.2f} (CPU {onn.cold_cpu / on1.cold_cpu:.2f}), "
              f"warm {onn.warm / on1.warm:.2f} (CPU {onn.warm_cpu / on1.warm_cpu:.2f})")
    else:
        print(f"; server skipped: {reason}")
    print(f"peak memory / JSON size at {scale}x (target <= 3): offline {offn.peak / sizen:.2f}"
          + (f", API {onn.api_peak / sizen:.2f}, worker {onn.worker_peak / sizen:.2f}" if onn is not None else ""))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", type=int, default=10)
    parser.add_argument("--cache", type=Path, default=ROOT / ".cache" / "bench_scale")
    parser.add_argument("--skip-server", action="store_true")
    args = parser.parse_args(argv)
    run(args.scale, args.cache, args.skip_server)


if __name__ == "__main__":
    main()
