"""``posetrack-submit``: the participant's command line for a posetrack-bench evaluation server.

Exit codes: 0 ok; 2 invalid submission (every problem printed, as the server sends it) or a
wrong command line; 3 server or network trouble (with retry advice); 4 refused by the server
(token, permission, unknown challenge or submission, quota used up); 1 internal error.
"""

from __future__ import annotations

import json
import os
import sys
import traceback

import click

from . import config
from .api import EXIT_INTERNAL, EXIT_INVALID, EXIT_REFUSED, Api, ClientError
from .context import SPLITS, TASKS, Context, handled, pass_context, print_results
from .output import echo_err, leaderboard_text, status_line, table
from .submitting import submit, validate, wait_command


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--url", default=None, metavar="URL",
              help=f"Server to talk to (default: ${config.URL_ENV}, else the last `login`).")
@click.option("--timeout", default=60.0, show_default=True, type=click.FloatRange(min=1),
              help="Seconds to wait for each server answer (uploads: --upload-timeout).")
@click.version_option(package_name="posetrack-bench", prog_name="posetrack-submit")
@click.pass_context
def cli(ctx: click.Context, url: str | None, timeout: float) -> None:
    """Submit predictions to a posetrack-bench evaluation server and read results and leaderboards.

    Typical session: `login URL`, `challenges`, `validate PRED --task T --challenge C`,
    `submit PRED --challenge C --task T --split test --method NAME`, `leaderboard C --task T`.

    Exit codes: 0 ok; 2 invalid submission (every problem printed) or wrong command line;
    3 server or network trouble (retry later); 4 refused (token, permission, not found,
    quota used up); 1 internal error.
    """
    ctx.obj = Context(url, timeout)


# --- login ------------------------------------------------------------------------------------

@cli.command()
@click.argument("url")
@click.option("--token-stdin", is_flag=True, help="Read the token from standard input (for scripts).")
@pass_context
@handled
def login(ctx: Context, url: str, token_stdin: bool) -> None:
    """Check an API token against the server at URL and store both.

    The token (`pt_...`, from the hosts: `posetrack-server create-user`) is asked for without
    echo, read from stdin with --token-stdin, or taken from $POSETRACK_TOKEN. It is stored in
    $XDG_CONFIG_HOME/posetrack-bench/credentials.json (~/.config without XDG_CONFIG_HOME), mode
    0600; URL becomes the default server."""
    url = config.normalise_url(url)
    if token_stdin:
        token = sys.stdin.readline().strip()
    elif os.environ.get(config.TOKEN_ENV):
        token = os.environ[config.TOKEN_ENV].strip()
    else:
        token = click.prompt("API token", hide_input=True, err=True).strip()
    if not token:
        raise ClientError(EXIT_INVALID, "empty token", [], "paste the pt_... token the hosts gave you")
    with Api(url, token, timeout=ctx.timeout) as api:
        me = api.me()
    path = config.store(url, token)
    click.echo(f"logged in to {url} as {me['user']} (team {me['team']}{', admin' if me.get('is_admin') else ''}); "
               f"token stored in {path}")


@cli.command()
@pass_context
@handled
def logout(ctx: Context) -> None:
    """Forget the stored token of the current server."""
    creds = ctx.credentials()
    if not creds.url:
        raise ClientError(EXIT_REFUSED, "no server given", [], "pass --url")
    removed = config.forget(creds.url)
    click.echo(f"{'removed the token' if removed else 'no stored token'} for {creds.url}")


@cli.command()
@pass_context
@handled
def whoami(ctx: Context) -> None:
    """Show the server, user and team the current token belongs to."""
    creds = ctx.credentials()
    with ctx.api(auth=True) as api:
        me = api.me()
    click.echo(f"{me['user']} (team {me['team']}{', admin' if me.get('is_admin') else ''}) on {api.url}; "
               f"token from {creds.token_source}")


# --- reading ----------------------------------------------------------------------------------

@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Print the server's JSON.")
@pass_context
@handled
def challenges(ctx: Context, as_json: bool) -> None:
    """List the challenges with their tasks and splits (no login needed)."""
    with ctx.api() as api:
        listing = api.challenges()
    if as_json:
        click.echo(json.dumps(listing, indent=2))
        return
    rows = [[c["slug"], t["task"], ", ".join(t["splits"]), c["title"]] for c in listing for t in c["tasks"]]
    click.echo(table(["challenge", "task", "splits", "title"], rows) if rows else "no challenges yet")


@cli.command()
@click.argument("submission_id", type=int)
@click.option("--json", "as_json", is_flag=True, help="Print the server's JSON (results included).")
@pass_context
@handled
def status(ctx: Context, submission_id: int, as_json: bool) -> None:
    """Show the status of a submission (queued, running, finished, failed, cancelled)."""
    with ctx.api() as api:
        view = api.submission(submission_id)
    click.echo(json.dumps(view, indent=2) if as_json else status_line(view))


@cli.command()
@click.argument("submission_id", type=int)
@click.option("--json", "as_json", is_flag=True,
              help="Print the evaluator's JSON (what `posetrack-eval ... --output-json` writes).")
@pass_context
@handled
def results(ctx: Context, submission_id: int, as_json: bool) -> None:
    """Print the results of a finished submission (the evaluator's tables, or --json)."""
    with ctx.api() as api:
        view = api.submission(submission_id)
    print_results(view, as_json)


@cli.command()
@click.argument("challenge")
@click.option("--task", type=click.Choice(TASKS), required=True)
@click.option("--split", type=click.Choice(SPLITS), default="test", show_default=True)
@click.option("--sort", default=None, help="Column to rank by, e.g. mota or mota:asc (default: the task's headline).")
@click.option("--csv", "as_csv", is_flag=True, help="Print the server's CSV export.")
@click.option("--json", "as_json", is_flag=True, help="Print the server's JSON export.")
@pass_context
@handled
def leaderboard(ctx: Context, challenge: str, task: str, split: str, sort: str | None, as_csv: bool,
                as_json: bool) -> None:
    """Print a leaderboard: rank, method, team and headline metrics (rows of your team marked *)."""
    creds = ctx.credentials()
    with ctx.api() as api:
        response = api.leaderboard(challenge, task, split, sort, "csv" if as_csv else "json")
        if as_csv:
            click.echo(response.text, nl=False)
            return
        board = api.parse(response, f"reading the leaderboard of {challenge}/{task}/{split}")
        if as_json:
            click.echo(json.dumps(board, indent=2))
            return
        own = None
        if creds.token:
            try:
                own = api.me()["team"]
            except ClientError:
                own = None  # a stale token should not stop a public read
    click.echo(leaderboard_text(board, own))
    click.echo(f"page: {api.url}/challenges/{challenge}?task={task}&split={split}")


@cli.command()
@click.option("--challenge", default=None, help="Only this challenge.")
@click.option("--task", type=click.Choice(TASKS), default=None, help="Only this task.")
@click.option("--split", type=click.Choice(SPLITS), default=None, help="Only this split.")
@click.option("--json", "as_json", is_flag=True, help="Print the server's JSON.")
@pass_context
@handled
def quota(ctx: Context, challenge: str | None, task: str | None, split: str | None, as_json: bool) -> None:
    """Show your team's submission quota on every split: used in the last 24 h and in total."""
    with ctx.api(auth=True) as api:
        if challenge and task and split:
            states = [{"challenge": challenge, "task": task, "split": split, **api.quota(challenge, task, split)}]
        else:
            states = [q for q in api.all_quotas() if (challenge in (None, q["challenge"]))
                      and (task in (None, q["task"])) and (split in (None, q["split"]))]
    if as_json:
        click.echo(json.dumps(states, indent=2))
        return
    rows = [[q["challenge"], q["task"], q["split"], f"{q['used_daily']}/{q['daily_limit']}",
             f"{q['used_total']}/{q['total_limit']}",
             max(0, min(q["daily_limit"] - q["used_daily"], q["total_limit"] - q["used_total"]))] for q in states]
    click.echo(table(["challenge", "task", "split", "last 24 h", "total", "left now"], rows, {3, 4, 5})
               if rows else "no splits match")
    if rows:
        click.echo("failed submissions and invalid uploads do not count; cancelled ones do")


@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Print the server's JSON.")
@pass_context
@handled
def submissions(ctx: Context, as_json: bool) -> None:
    """List your team's latest submissions (private and cancelled ones included)."""
    with ctx.api(auth=True) as api:
        own = api.my_submissions()
    if as_json:
        click.echo(json.dumps(own, indent=2))
        return
    rows = [[s["id"], s["status"], f"{s['challenge']}/{s['task']}/{s['split']}", s["method_name"],
             "public" if s["public"] else "private", s["created_at"]] for s in own]
    click.echo(table(["id", "status", "split", "method", "visibility", "submitted"], rows, {0})
               if rows else "no submissions yet")


@cli.command()
@click.argument("submission_id", type=int)
@pass_context
@handled
def cancel(ctx: Context, submission_id: int) -> None:
    """Cancel a queued or running submission of your team (it still counts against the quota)."""
    with ctx.api(auth=True) as api:
        body = api.cancel(submission_id)
    click.echo(f"submission {body['id']}: {body['status']}")


for _command in (validate, submit, wait_command):
    cli.add_command(_command)


def main() -> None:
    try:
        cli(prog_name="posetrack-submit")
    except Exception:  # noqa: BLE001 - a bug here: say so, keep the traceback, exit 1
        traceback.print_exc()
        echo_err("internal error in posetrack-submit (a bug: please report it with the traceback above)")
        sys.exit(EXIT_INTERNAL)


if __name__ == "__main__":
    main()
