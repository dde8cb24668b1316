"""``posetrack-server demo``: the whole product on one machine, no services needed.

1. generate the small synthetic benchmark (seeded, deterministic) under ``data_dir/demo-benchmark``
   and small synthetic 3D splits (``synth3d``: body-3d and hand-3d, val and test) under ``3d/``;
2. load their val and test GT as challenge ``posetrack-synth`` (tasks pose-estimation,
   pose-tracking, body-3d, hand-3d);
3. run every bundled baseline on the test split and submit its predictions as an ``is_baseline``
   submission of team ``baselines`` -- through the same service and queue as any upload; the 3D
   tasks get the ``lift3d`` (body-3d) and ``hand25d`` (hand-3d) baselines;
4. serve the API and leaderboards on 127.0.0.1:8000 with the embedded worker.

Re-running reuses the benchmark, the predictions and the finished submissions.
"""

from __future__ import annotations

import io
import time
import zipfile
from pathlib import Path

import click
from sqlalchemy import select

from . import migrate
from .models import TERMINAL_STATUSES, Submission
from .services import accounts, catalog, quotas
from .services.accounts import Principal
from .services.submissions import MethodCard, create_submission
from .settings import Settings
from .tasks import TASKS as TASK_SPECS

CHALLENGE = "posetrack-synth"
TITLE = "PoseTrack synthetic benchmark (demo)"
TASKS = tuple(name for name, spec in TASK_SPECS.items() if not spec.is_3d)  # PoseTrack 2D: the synthetic split
TASKS_3D = tuple(name for name, spec in TASK_SPECS.items() if spec.is_3d)
BOARD_TASK = "pose-tracking"  # the board the demo's leaderboard link opens
# Small seeded 3D splits (sequences, frames per sequence, seed per split). The body seeds keep
# the motions out of the lifting baseline's library (seed 0); val and test differ.
SPLITS_3D = {
    "body-3d": {"sequences": 4, "frames": 40, "seeds": {"val": 2, "test": 1}},
    "hand-3d": {"sequences": 4, "frames": 30, "seeds": {"val": 1, "test": 0}},
}
BASELINES_3D = {"body-3d": "lift3d", "hand-3d": "hand25d"}
BASELINE_CARDS = {
    "argmax": "Per person box, the highest-scoring candidate of each joint type; no tracking.",
    "ljpa": "L-JPA: per person box, an ILP over joint candidates with learned pairwise terms (thesis ch. 4).",
    "bbox-ljpa": "Person boxes tracked over time, L-JPA per tracked box (thesis ch. 5 baseline).",
    "stgraph": "Spatio-temporal graph partitioning of joint candidates, multicut heuristic (thesis ch. 5).",
    "lift3d": "3D poses lifted from noisy 2D joints by MoCap retrieval over a synthetic motion library "
              "(thesis ch. 8).",
    "hand25d": "Absolute 3D hands from noisy 2.5D keypoints: root depth from the normalisation bone, root "
               "chosen by a bone-length prior (thesis ch. 9).",
}


def generate_3d(bench: Path, *, echo=click.echo) -> dict[tuple[str, str], Path]:
    """The synthetic 3D splits (``posetrack-baselines synth3d``): {(task, split): split folder}."""
    from baselines.hands.synthetic import write_hand_split
    from baselines.lift3d.heldout import write_body_split

    folders = {}
    for task, spec in SPLITS_3D.items():
        for split, seed in spec["seeds"].items():
            folder = bench / "3d" / task / split
            if not any((folder / "gt").glob("*.json")):
                echo(f"generating the synthetic {task} {split} split in {folder} ...")
                write = write_body_split if task == "body-3d" else write_hand_split
                write(folder, num_sequences=spec["sequences"], frames_per_sequence=spec["frames"], seed=seed)
            folders[(task, split)] = folder
    return folders


def run_baseline_3d(task: str, evidence: Path, out: Path) -> None:
    """The 3D baseline of ``task`` with its command's defaults (``posetrack-baselines lift3d|hand25d``)."""
    if task == "body-3d":
        from baselines.commands.lift3d import run

        run(evidence, out, (), step=4, k=256, eps=0.1, alpha=1.0, seed=0)
    else:
        from baselines.commands.hand25d import run

        run(evidence, out, None, "prior")


def _zip(folder: Path) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as bundle:
        for path in sorted(folder.glob("*.json")):
            bundle.write(path, path.name)
    return buffer.getvalue()


def prepare_demo(settings: Settings, runtime, *, echo=click.echo) -> dict:
    """Steps 1-3; returns {"token": demo user's token, "submissions": [ids]}."""
    from baselines.runner import BASELINE_NAMES, run_baseline, train_from_benchmark
    from baselines.synth import generate_benchmark

    bench = settings.data_dir / "demo-benchmark"
    if not (bench / "benchmark.json").exists():
        echo(f"generating the small synthetic benchmark in {bench} ...")
        generate_benchmark("small", 0, bench)
    folders_3d = generate_3d(bench, echo=echo)
    db = runtime.db
    with db.session() as session:
        for task in TASKS:
            for split in ("val", "test"):
                catalog.load_gt(session, settings, CHALLENGE, task, split, bench / split / "gt", title=TITLE)
        for (task, split), folder in folders_3d.items():
            catalog.load_gt(session, settings, CHALLENGE, task, split, folder / "gt", title=TITLE)
        baseline_user, _ = accounts.get_or_create_user(session, "baselines", "baselines", admin=True)
        demo_user, _ = accounts.get_or_create_user(session, "demo", "demo")
        token = accounts.issue_token(session, demo_user)
        principal = Principal(baseline_user.id, baseline_user.name, baseline_user.team_id, "baselines", True)
        refs = {task: catalog.find_split(session, CHALLENGE, task, "test") for task in TASKS + TASKS_3D}
        for ref in refs.values():  # reference submissions are not limited by the participants' quota
            quotas.set_override(session, None, baseline_user.team_id, ref.split_id, 1000, 100000)
        done = {(s.split_id, s.method_name) for s in session.scalars(select(Submission).where(
            Submission.team_id == baseline_user.team_id, Submission.status.in_(("queued", "running", "finished"))))}
    ids = []
    models = None  # pairwise models, trained once on the train split when a baseline must run
    for name in BASELINE_NAMES:
        pending = [task for task in TASKS if (refs[task].split_id, name) not in done]
        if not pending:
            continue
        out = bench / "predictions" / name
        if not any(out.glob("*.json")):
            echo(f"running baseline {name} on the test split ...")
            started = time.monotonic()
            if models is None:
                models = train_from_benchmark(bench)
            run_baseline(name, bench, "test", out, models=models)
            echo(f"  {name}: {time.monotonic() - started:.1f} s")
        payload = _zip(out)
        card = MethodCard(method_name=name, description=BASELINE_CARDS.get(name, "bundled baseline"),
                          code_url="", extra_data="synthetic train split", public=True)
        for task in pending:
            ids.append(create_submission(db, settings, runtime.dispatcher, principal, refs[task], io.BytesIO(payload),
                                         f"{name}.zip", card, is_baseline=True))
    for task, name in BASELINES_3D.items():
        if (refs[task].split_id, name) in done:
            continue
        out = bench / "predictions" / name
        if not any(out.glob("*.json")):
            echo(f"running baseline {name} on the {task} test split ...")
            started = time.monotonic()
            run_baseline_3d(task, folders_3d[(task, "test")] / "evidence", out)
            echo(f"  {name}: {time.monotonic() - started:.1f} s")
        card = MethodCard(method_name=name, description=BASELINE_CARDS[name], code_url="",
                          extra_data="synthetic motion library" if task == "body-3d" else "built-in mean bone lengths",
                          public=True)
        ids.append(create_submission(db, settings, runtime.dispatcher, principal, refs[task], io.BytesIO(_zip(out)),
                                     f"{name}.zip", card, is_baseline=True))
    return {"token": token, "submissions": ids}


def wait_for(runtime, ids: list[int], timeout: float = 600.0) -> dict[int, str]:
    deadline = time.monotonic() + timeout
    while True:
        with runtime.db.read_session() as session:
            statuses = dict(session.execute(select(Submission.id, Submission.status).where(Submission.id.in_(ids))).all())
        if all(s in TERMINAL_STATUSES for s in statuses.values()) or time.monotonic() > deadline:
            return statuses
        time.sleep(0.2)


def run_demo(settings: Settings, *, host: str = "127.0.0.1", port: int = 8000, serve: bool = True) -> dict:
    from .api.app import create_app, make_runtime
    from .worker.embedded import EmbeddedWorker

    settings.ensure_dirs()
    migrate.upgrade(settings.resolved_database_url)
    runtime = make_runtime(settings)
    runtime.worker = EmbeddedWorker(runtime.db, settings, runtime.dispatcher).start()
    outcome = prepare_demo(settings, runtime)
    statuses = wait_for(runtime, outcome["submissions"])
    failed = [i for i, s in statuses.items() if s != "finished"]
    base = f"http://{host}:{port}"
    click.echo(f"\nbaseline submissions evaluated: {len(statuses) - len(failed)} finished"
               + (f", not finished: {failed}" if failed else ""))
    click.echo(f"data directory:   {settings.data_dir.resolve()}")
    from .api.app import _web_router

    if _web_router() is not None:
        click.echo(f"leaderboard page: {base}/challenges/{CHALLENGE}?task={BOARD_TASK}&split=test")
    click.echo(f"API docs:         {base}/docs")
    click.echo(f"challenges:       {base}/api/v1/challenges")
    for task in TASKS + TASKS_3D:
        click.echo(f"leaderboard:      {base}/api/v1/challenges/{CHALLENGE}/leaderboard?task={task}&split=test")
    click.echo("                  (add &format=csv for CSV)")
    click.echo(f"upload as 'demo': curl -H 'Authorization: Bearer {outcome['token']}' -F method_name=mine "
               f"-F file=@predictions.zip {base}/api/v1/challenges/{CHALLENGE}/tasks/pose-tracking/splits/val/submissions")
    if not serve:
        runtime.worker.stop()
        runtime.worker = None
        return {**outcome, "statuses": statuses}
    import uvicorn

    click.echo(f"serving on {base} (Ctrl-C to stop)")
    uvicorn.run(create_app(settings, runtime=runtime), host=host, port=port, log_level="warning")
    return {**outcome, "statuses": statuses}
