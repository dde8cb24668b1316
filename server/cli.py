"""``posetrack-server``: serve, worker, migrate, create-user, load-gt, rescore, store-gc, demo.

Every command takes ``--embedded``: SQLite in ``POSETRACK_DATA_DIR`` and an in-process worker,
no Redis or PostgreSQL needed. Exit codes: 0 ok, 1 error, 2 invalid input (every problem printed).
"""

from __future__ import annotations

import functools
import logging
import sys
from pathlib import Path

import click

from .settings import Settings, SettingsError, get_settings


def common(command):
    """``--embedded`` and ``--data-dir`` on every command; passes ``settings`` to it."""

    @click.option("--embedded", is_flag=True, default=None,
                  help="SQLite in the data dir + in-process worker (no Redis/PostgreSQL).")
    @click.option("--data-dir", type=click.Path(path_type=Path), default=None,
                  help="Overrides POSETRACK_DATA_DIR.")
    @functools.wraps(command)
    def wrapper(*args, embedded, data_dir, **kwargs):
        try:
            settings = get_settings(embedded=embedded, data_dir=data_dir)
        except SettingsError as exc:
            raise click.UsageError(str(exc)) from None
        settings.ensure_dirs()
        return command(*args, settings=settings, **kwargs)

    return wrapper


def _fail_on_service_error(function):
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        from .services.errors import InvalidUpload, ServiceError

        try:
            return function(*args, **kwargs)
        except InvalidUpload as exc:
            click.echo(f"error: {exc.detail}", err=True)
            for problem in exc.errors:
                click.echo(f"  {problem}", err=True)
            sys.exit(2)
        except ServiceError as exc:
            click.echo(f"error: {exc.detail}", err=True)
            sys.exit(1)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-v", "--verbose", is_flag=True, help="Log at INFO level.")
def cli(verbose: bool) -> None:
    """posetrack-bench evaluation server."""
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def _database(settings: Settings):
    from .db import Database

    return Database(settings.resolved_database_url)


@cli.command()
@click.option("--revision", default="head", show_default=True, help="Target revision for upgrade.")
@click.option("--downgrade", "downgrade_to", default=None, help="Downgrade to this revision instead (e.g. base).")
@common
def migrate(settings: Settings, revision: str, downgrade_to: str | None) -> None:
    """Apply (or roll back) database migrations."""
    from . import migrate as migrations

    url = settings.resolved_database_url
    if downgrade_to:
        migrations.downgrade(url, downgrade_to)
    else:
        migrations.upgrade(url, revision)
    from .db import make_engine

    engine = make_engine(url)
    click.echo(f"database at revision {migrations.current_revision(engine) or 'base'}")
    engine.dispose()


def _require_schema(settings: Settings) -> None:
    from . import migrate as migrations
    from .db import make_engine

    engine = make_engine(settings.resolved_database_url)
    try:
        if settings.embedded:
            migrations.upgrade(settings.resolved_database_url)
        elif not migrations.is_up_to_date(engine):
            raise click.ClickException("database schema is not at the latest revision; run `posetrack-server migrate`")
    finally:
        engine.dispose()


@cli.command("create-user")
@click.argument("name")
@click.option("--team", required=True, help="Team name (created when new).")
@click.option("--admin", is_flag=True, help="Give admin rights.")
@common
@_fail_on_service_error
def create_user(settings: Settings, name: str, team: str, admin: bool) -> None:
    """Create a user; the new API token is printed alone on the last line."""
    from .services import accounts

    _require_schema(settings)
    db = _database(settings)
    with db.session() as session:
        _, token = accounts.create_user(session, name, team, admin=admin, nbytes=settings.token_bytes)
    click.echo(f"created user {name!r} in team {team!r}{' (admin)' if admin else ''}; the token is shown once:")
    click.echo(token)


@cli.command("revoke-tokens")
@click.argument("name")
@click.option("--prefix", default=None, help="Only the token starting with these characters (as shown at creation).")
@common
@_fail_on_service_error
def revoke_tokens(settings: Settings, name: str, prefix: str | None) -> None:
    """Revoke a user's API tokens (all of them, or the one with --prefix); effective immediately."""
    from .services import accounts

    _require_schema(settings)
    db = _database(settings)
    with db.session() as session:
        count = accounts.revoke_tokens(session, name, prefix)
    click.echo(f"revoked {count} token(s) of user {name!r}")


@cli.command("load-gt")
@click.option("--challenge", required=True)
@click.option("--task", required=True, type=click.Choice(["pose-estimation", "pose-tracking", "body-3d", "hand-3d"]))
@click.option("--split", required=True, type=click.Choice(["val", "test"]))
@click.option("--protocol", default="posetrack", show_default=True, type=click.Choice(["posetrack", "poseval"]),
              help="2D evaluation protocol; the 3D tasks (one protocol) take the default.")
@click.option("--title", default=None, help="Challenge title (when creating it).")
@click.argument("gt_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@common
@_fail_on_service_error
def load_gt(settings: Settings, challenge: str, task: str, split: str, protocol: str, title: str | None, gt_dir: Path) -> None:
    """Load a GT folder as the current GT of a split (creating challenge, task and split).

    GT_DIR holds one JSON file per sequence: PoseTrack files for the 2D tasks, the body-3d /
    hand-3d format (docs/formats_3d.md) for the 3D tasks."""
    from .services import catalog

    _require_schema(settings)
    db = _database(settings)
    with db.session() as session:
        gt = catalog.load_gt(session, settings, challenge, task, split, gt_dir, protocol=protocol, title=title)
        click.echo(f"{challenge}/{task}/{split}: GT {gt.content_hash[:12]} ({gt.num_sequences} sequences, "
                   f"protocol {protocol})")


@cli.command()
@click.option("--status", "action", flag_value="status", default=True, help="Show the rescore's progress (default).")
@click.option("--pause", "action", flag_value="pause", help="Queue no further rescore (running ones finish).")
@click.option("--resume", "action", flag_value="resume", help="Continue (workers pick it up at their next job or sweep).")
@click.option("--json", "as_json", is_flag=True, help="Print the progress as JSON (as GET /api/v1/admin/rescore).")
@common
@_fail_on_service_error
def rescore(settings: Settings, action: str, as_json: bool) -> None:
    """Automatic rescoring after a GT change or an evaluator upgrade: progress, pause, resume."""
    import getpass

    import orjson

    from .services.evaluation import rescore as rescoring

    _require_schema(settings)
    db = _database(settings)
    if action == "status":
        progress = rescoring.progress(db)
    else:
        progress = rescoring.set_paused(db, action == "pause", f"cli:{getpass.getuser()}")
    if as_json:
        click.echo(orjson.dumps(progress, option=orjson.OPT_INDENT_2).decode())
        return
    total = progress["total"]
    state = "paused" if progress["paused"] else ("done" if progress["done"] else "running")
    click.echo(f"rescore to evaluator {progress['evaluator_version']}: {state}; " +
               ", ".join(f"{total[s]} {s}" for s in total))
    for entry in progress["splits"]:
        click.echo(f"  {entry['challenge']}/{entry['task']}/{entry['split']}: " +
                   ", ".join(f"{entry[s]} {s}" for s in total if entry[s]))


@cli.command("store-gc")
@click.option("--older-than-hours", type=click.FloatRange(min=0), default=24.0, show_default=True,
              help="Grace period: keys written more recently stay (an upload is published seconds before "
                   "its row commits).")
@click.option("--dry-run", is_flag=True, help="List what would be removed; remove nothing.")
@common
def store_gc(settings: Settings, older_than_hours: float, dry_run: bool) -> None:
    """Remove from the file store what no submission or GT version names (uploads published before
    a commit that never came, GT loads cut short), once older than the grace period."""
    from . import filestore
    from .services import store_gc as gc

    _require_schema(settings)
    try:
        orphans = gc.find_orphans(_database(settings), settings, older_than_hours * 3600)
        for orphan in orphans:
            click.echo(f"{orphan.key}  ({orphan.age_seconds / 3600:.1f} h old)")
        click.echo(f"{len(orphans)} unnamed keys older than {older_than_hours:g} h in the "
                   f"{filestore.store_for(settings).name} store" + ("; would remove them (--dry-run)" if dry_run else ""))
        if not dry_run and orphans:
            gc.remove(settings, orphans)
            click.echo(f"removed {len(orphans)}")
    except filestore.StoreError as exc:
        click.echo(f"error: the file store: {exc}", err=True)
        sys.exit(1)


@cli.command()
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", default=8000, show_default=True, type=int)
@click.option("--workers", "worker_threads", default=1, show_default=True, help="Embedded worker threads.")
@click.option("--processes", default=1, show_default=True, type=click.IntRange(min=1), envvar="POSETRACK_API_PROCESSES",
              help="API worker processes (uvicorn workers on one socket; not with --embedded). They share "
                   "leaderboards through the database and the board store; uploads are validated outside them.")
@common
def serve(settings: Settings, host: str, port: int, worker_threads: int, processes: int) -> None:
    """Serve the API (and, with --embedded, run the worker in-process; migrations applied)."""
    import uvicorn

    from .api.app import create_app

    if processes > 1 and settings.embedded:
        raise click.UsageError("--processes > 1 needs the Celery deployment: the embedded worker and its SQLite "
                               "file belong to one process")
    _require_schema(settings)
    click.echo(f"posetrack-server on http://{host}:{port}/ (API docs at /docs)"
               f"{' [embedded: SQLite + in-process worker]' if settings.embedded else ''}"
               f"{f' [{processes} processes]' if processes > 1 else ''}")
    if processes == 1:
        uvicorn.run(create_app(settings, worker_threads=worker_threads), host=host, port=port, log_level="warning")
        return
    # Spawned workers read their settings from the environment: carry the command line's over.
    import os

    os.environ["POSETRACK_DATA_DIR"] = str(settings.data_dir)
    uvicorn.run("server.api.app:app_from_environment", factory=True, workers=processes, host=host, port=port,
                log_level="warning")


@cli.command()
@click.option("--concurrency", default=1, show_default=True, type=int)
@click.option("--beat/--no-beat", default=True, show_default=True,
              help="Run the periodic outbox/stale-work sweep in this worker (exactly one worker should).")
@click.option("--loglevel", default="info", show_default=True)
@common
def worker(settings: Settings, concurrency: int, beat: bool, loglevel: str) -> None:
    """Run a Celery worker (or, with --embedded, a polling in-process worker on the SQLite file)."""
    _require_schema(settings)
    if settings.embedded:
        from .worker.embedded import EmbeddedDispatcher, EmbeddedWorker

        click.echo(f"embedded worker on {settings.resolved_database_url} (Ctrl-C to stop)")
        runner = EmbeddedWorker(_database(settings), settings, EmbeddedDispatcher(), threads=concurrency,
                                poll_seconds=1.0).start()
        try:
            runner.join()
        except KeyboardInterrupt:
            runner.stop()
        return
    from .worker.celery_app import app

    argv = ["worker", f"--loglevel={loglevel}", f"--concurrency={concurrency}", "-Q", "posetrack"]
    if beat:
        argv += ["--beat", "--schedule", str(settings.data_dir / "celerybeat-schedule")]
    app.worker_main(argv)


@cli.command()
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", default=8000, show_default=True, type=int)
@click.option("--no-serve", is_flag=True, help="Prepare the demo and exit (for scripts and tests).")
@common
def demo(settings: Settings, host: str, port: int, no_serve: bool) -> None:
    """Synthetic benchmark + baselines as reference submissions, served on 127.0.0.1:8000."""
    from .demo import run_demo

    run_demo(settings.model_copy(update={"embedded": True}), host=host, port=port, serve=not no_serve)


def main() -> None:
    cli(prog_name="posetrack-server")


if __name__ == "__main__":
    main()
