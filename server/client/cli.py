"""``posetrack-submit``: the participant's command line for a posetrack-bench evaluation server.

Exit codes: 0 ok; 2 invalid submission (every problem printed, as the server sends it) or a
wrong command line; 3 server or network trouble (with retry advice); 4 refused by the server
(token, permission, unknown challenge or submission, quota used up); 1 internal error.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time
import traceback
from pathlib import Path

import click

from . import config
from .api import EXIT_INTERNAL, EXIT_INVALID, EXIT_REFUSED, EXIT_SERVER, Api, ClientError
from .output import LiveLine, echo_err, leaderboard_text, problem_line, results_text, status_line, table

TASKS = ("pose-estimation", "pose-tracking", "body-3d", "hand-3d")
SPLITS = ("val", "test")
FINAL = ("finished", "failed", "cancelled")


def _report(error: ClientError) -> None:
    echo_err(f"error: {error.message}")
    for problem in error.problems:
        echo_err(f"  {problem_line(problem)}")
    if error.problems:
        echo_err(f"{len(error.problems)} problem(s)")
    if error.advice:
        echo_err(f"hint: {error.advice}")


def handled(command):
    """Turn a ClientError into its message, problems, advice and exit code."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except ClientError as error:
            _report(error)
            sys.exit(error.exit_code)
        except config.ConfigError as error:
            echo_err(f"error: {error}")
            sys.exit(EXIT_INTERNAL)

    return wrapper


class Context:
    def __init__(self, url: str | None, timeout: float):
        self.url_option, self.timeout = url, timeout

    def credentials(self) -> config.Credentials:
        return config.resolve(self.url_option)

    def api(self, *, auth: bool = False) -> Api:
        creds = self.credentials()
        if not creds.url:
            raise ClientError(EXIT_REFUSED, "no server given", [],
                              f"run `posetrack-submit login URL`, or pass --url / set {config.URL_ENV}")
        if auth and not creds.token:
            raise ClientError(EXIT_REFUSED, f"no API token for {creds.url}", [],
                              f"run `posetrack-submit login {creds.url}`, or set {config.TOKEN_ENV}")
        return Api(creds.url, creds.token, timeout=self.timeout)


pass_context = click.make_pass_decorator(Context)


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
    _print_results(view, as_json)


def _print_results(view: dict, as_json: bool) -> None:
    if view.get("results") is None:
        _raise_for_status(view)
        raise ClientError(EXIT_SERVER, f"submission {view['id']} is {view['status']}; no results yet", [],
                          f"wait with `posetrack-submit wait {view['id']}`")
    if view["status"] != "finished":
        echo_err(f"note: submission {view['id']} is {view['status']} (being re-evaluated); these are its previous results")
    if as_json:
        click.echo(json.dumps(view["results"], indent=2))
    else:
        click.echo(results_text(view["task"], view["results"]))


def _raise_for_status(view: dict) -> None:
    if view["status"] == "failed":
        raise ClientError(EXIT_SERVER, f"submission {view['id']} failed on the server: {view.get('error')}", [],
                          "failed submissions do not count against the quota; submit again later, and tell the "
                          "hosts if it fails again")
    if view["status"] == "cancelled":
        raise ClientError(EXIT_REFUSED, f"submission {view['id']} was cancelled", [], "")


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
        if as_csv or as_json:
            click.echo(response.text if as_csv else json.dumps(response.json(), indent=2), nl=not as_csv)
            return
        own = None
        if creds.token:
            try:
                own = api.me()["team"]
            except ClientError:
                own = None  # a stale token should not stop a public read
    click.echo(leaderboard_text(response.json(), own))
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


# --- validate ---------------------------------------------------------------------------------

@cli.command()
@click.argument("pred", type=click.Path(exists=True, path_type=Path))
@click.option("--task", type=click.Choice(TASKS), required=True)
@click.option("--gt", "gt_dir", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None,
              help="A local GT folder to check against (instead of the server's public val GT).")
@click.option("--protocol", type=click.Choice(["posetrack", "poseval"]), default=None,
              help="2D protocol of a local --gt (default posetrack); with --challenge the GT's own.")
@click.option("--challenge", default=None, help="Check against this challenge's public GT (downloaded once, cached).")
@click.option("--split", type=click.Choice(SPLITS), default="val", show_default=True,
              help="The split whose GT to use with --challenge (test GT is never served).")
@pass_context
@handled
def validate(ctx: Context, pred: Path, task: str, gt_dir: Path | None, protocol: str | None,
             challenge: str | None, split: str) -> None:
    """Check predictions offline with the server's own upload checks: the archive rules, the
    evaluator's format checks and the pairing with the GT (one file per GT sequence, frames,
    tracks). PRED is a folder of per-sequence .json files (zipped as `submit` would), a .zip or
    one .json. The GT is a local folder (--gt) or the public val GT of --challenge on the server.

    Exit codes: 0 valid, 2 invalid (every problem printed as the server would send it),
    3 server or network trouble, 4 refused."""
    from . import offline

    if gt_dir is None and challenge is None:
        raise click.UsageError("give --gt DIR (a local GT folder) or --challenge C (the server's public val GT)")
    if gt_dir is not None and challenge is not None:
        raise click.UsageError("give --gt or --challenge, not both")
    packed = offline.pack(pred)
    try:
        _note_skipped(packed)
        if gt_dir is not None:
            limits, gt_protocol, source = offline.default_limits(), protocol or "posetrack", str(gt_dir)
        else:
            with ctx.api() as api:
                info = api.split_info(challenge, task, split)
                if not info["gt_public"]:
                    raise ClientError(EXIT_REFUSED, f"the GT of {challenge}/{task}/{split} is withheld", [],
                                      f"validate against the val GT (--split val); the test upload is checked "
                                      f"by the server, and an invalid one uses no quota")
                if info["gt"] is None:
                    raise ClientError(EXIT_REFUSED, f"{challenge}/{task}/{split} has no GT loaded yet", [], "")
                gt_dir = offline.cached_gt(api, challenge, task, split, info)
            limits, source = offline.limits_from(info), f"{challenge}/{task}/{split} (cached in {gt_dir})"
            gt_protocol = info["gt"]["protocol"]
            if protocol and protocol != gt_protocol:
                echo_err(f"note: using the GT's protocol {gt_protocol!r}, not --protocol {protocol!r}")
        count = _run_checks(packed, task, gt_dir, gt_protocol, limits)
    finally:
        packed.cleanup()
    click.echo(f"valid: {count} sequence(s) of {task}, checked against {source} (protocol {gt_protocol})")


def _run_checks(packed, task, gt_dir, protocol, limits) -> int:
    from evaluator.errors import InvalidInput

    from . import offline

    try:
        return offline.check(packed, task, gt_dir, protocol, limits)
    except offline.ServiceError as exc:  # InvalidUpload, TooLarge: what the server answers 422 / 413 with
        raise ClientError(EXIT_INVALID, f"{exc.detail}", exc.error_dicts(),
                          "fix every problem listed; the server runs the same checks") from exc
    except InvalidInput as exc:  # the GT itself does not parse
        raise ClientError(EXIT_INVALID, f"the GT folder {gt_dir} is invalid",
                          [p.to_dict() for p in exc.report.errors], "check --gt") from exc


def _note_skipped(packed) -> None:
    if packed.skipped:
        shown = ", ".join(packed.skipped[:5]) + (f" (+{len(packed.skipped) - 5} more)" if len(packed.skipped) > 5 else "")
        echo_err(f"note: left out {len(packed.skipped)} file(s) that are not .json: {shown}")


# --- submit -----------------------------------------------------------------------------------

@cli.command()
@click.argument("pred", type=click.Path(exists=True, path_type=Path))
@click.option("--challenge", required=True)
@click.option("--task", type=click.Choice(TASKS), required=True)
@click.option("--split", type=click.Choice(SPLITS), required=True)
@click.option("--method", "method_name", required=True, help="Method name shown on the leaderboard (1-200 characters).")
@click.option("--description", default="", help="Method card: a short description.")
@click.option("--paper-url", default="", help="Method card: http(s) link to the paper.")
@click.option("--code-url", default="", help="Method card: http(s) link to the code.")
@click.option("--extra-data", default="", help="Method card: extra training data used.")
@click.option("--private", is_flag=True, help="Keep it off the public leaderboard (visible to your team).")
@click.option("--wait/--no-wait", default=True, show_default=True, help="Wait for the evaluation and print the results.")
@click.option("--wait-timeout", default=3600.0, show_default=True, type=click.FloatRange(min=0),
              help="Seconds to wait for the evaluation before giving up (the submission keeps going).")
@click.option("--upload-timeout", default=600.0, show_default=True, type=click.FloatRange(min=1),
              help="Seconds to wait for the server's answer to the upload (it validates before answering).")
@click.option("--progress/--no-progress", default=None,
              help="Show the upload progress bar (default: when stderr is a terminal).")
@click.option("--json", "as_json", is_flag=True, help="Print the final submission JSON instead of tables.")
@pass_context
@handled
def submit(ctx: Context, pred: Path, challenge: str, task: str, split: str, method_name: str, description: str,
           paper_url: str, code_url: str, extra_data: str, private: bool, wait: bool, wait_timeout: float,
           upload_timeout: float, progress: bool | None, as_json: bool) -> None:
    """Upload predictions and (by default) wait for the evaluation, then print the results.

    PRED is a folder of per-sequence .json files (zipped here), a .zip, or one .json file. The
    server validates the upload before queueing it: an invalid upload gets every problem back
    (exit 2) and uses no quota.

    Exit codes: 0 finished (or queued, with --no-wait), 2 invalid, 3 server or network trouble
    or the evaluation failed, 4 refused (token, unknown split, quota used up)."""
    from . import offline

    packed = offline.pack(pred)
    try:
        _note_skipped(packed)
        with ctx.api(auth=True) as api:
            info = api.split_info(challenge, task, split)
            limit = int(info["upload_limits"]["max_upload_bytes"])
            if packed.size > limit:
                raise ClientError(EXIT_INVALID, f"{packed.filename} is {packed.size} bytes; the server accepts at "
                                                f"most {limit}", [], "compress better or leave out files the split does not need")
            _check_quota_first(api, challenge, task, split)
            form = {"method_name": method_name, "description": description, "paper_url": paper_url,
                    "code_url": code_url, "extra_data": extra_data, "public": "false" if private else "true"}
            started = time.monotonic()
            show_bar = sys.stderr.isatty() if progress is None else progress
            accepted = _upload(api, challenge, task, split, packed, form, upload_timeout, show_bar)
            submission_id = accepted["id"]
            echo_err(f"submission {submission_id} accepted ({packed.filename}, {packed.size} bytes, "
                     f"{time.monotonic() - started:.1f} s): {accepted['status']}")
            if not wait:
                click.echo(submission_id)
                echo_err(f"follow it with `posetrack-submit status {submission_id}` or `wait {submission_id}`")
                return
            view = _wait(api, submission_id, wait_timeout)
    finally:
        packed.cleanup()
    _finish(api, view, as_json)


def _check_quota_first(api: Api, challenge: str, task: str, split: str) -> None:
    """Refuse before sending megabytes the server would refuse after receiving them (it checks
    the quota again, under a lock, when it stores the submission)."""
    from ..services.quotas import QuotaState

    state = api.quota(challenge, task, split)
    reason = QuotaState(state["daily_limit"], state["total_limit"], state["used_daily"], state["used_total"]).exhausted
    if reason:
        daily = reason.startswith("daily")
        raise ClientError(EXIT_REFUSED, f"{challenge}/{task}/{split}: {reason}; nothing was uploaded", [],
                          "the daily quota counts the last 24 h: retry when your oldest submission of that window "
                          "is 24 h old; see `posetrack-submit quota`" if daily else
                          "the total quota of this split is used up; ask the hosts if you need more")


def _upload(api: Api, challenge, task, split, packed, form, timeout, show_bar: bool) -> dict:
    with open(packed.path, "rb") as archive:
        if show_bar:
            from tqdm import tqdm

            # The bar reaches 100 % when the last byte is sent; the server then validates the
            # upload before it answers (a few seconds for a val-size submission).
            with tqdm(total=packed.size, unit="B", unit_scale=True, unit_divisor=1024, desc=f"upload {packed.filename}",
                      file=sys.stderr, leave=True) as bar:
                return api.upload(challenge, task, split, archive, packed.filename, form, bar.update, timeout)
        echo_err(f"uploading {packed.filename} ({packed.files} file(s), {packed.size} bytes) to "
                 f"{challenge}/{task}/{split}; the server validates it before answering")
        return api.upload(challenge, task, split, archive, packed.filename, form, None, timeout)


def _wait(api: Api, submission_id: int, timeout: float, *, network_patience: float = 60.0) -> dict:
    """Poll until the submission is finished, failed or cancelled; a live status line on
    stderr. Network trouble while waiting is retried for ``network_patience`` seconds (the
    submission is safe on the server whatever happens here)."""
    live, started, delay, trouble_since = LiveLine(), time.monotonic(), 0.25, None
    try:
        while True:
            elapsed = time.monotonic() - started
            try:
                view = api.submission(submission_id)
                trouble_since = None
            except ClientError as error:
                if error.exit_code != EXIT_SERVER:
                    raise
                trouble_since = trouble_since or time.monotonic()
                if time.monotonic() - trouble_since > network_patience:
                    error.advice = (f"submission {submission_id} is safe on the server; check it later with "
                                    f"`posetrack-submit status {submission_id}`")
                    raise
                live.show(f"submission {submission_id}: server unreachable, retrying ({elapsed:.0f} s)", "trouble")
                time.sleep(min(delay, 5.0))
                continue
            live.show(f"submission {submission_id}: {view['status']} ({elapsed:.1f} s)", view["status"])
            if view["status"] in FINAL:
                return view
            if elapsed > timeout:
                raise ClientError(EXIT_SERVER, f"submission {submission_id} is still {view['status']} after "
                                               f"{timeout:.0f} s", [],
                                  f"it keeps going on the server; check later with `posetrack-submit status {submission_id}`")
            time.sleep(delay)
            delay = min(delay * 1.5, 5.0)
    finally:
        live.done()


def _finish(api: Api, view: dict, as_json: bool) -> None:
    if as_json:
        click.echo(json.dumps(view, indent=2))
    _raise_for_status(view)
    if not as_json:
        _print_results(view, False)
        if view.get("public"):
            click.echo(f"\nleaderboard: {api.url}/challenges/{view['challenge']}?task={view['task']}&split={view['split']}")
        click.echo(f"submission: {api.url}/submissions/{view['id']}")


@cli.command("wait")
@click.argument("submission_id", type=int)
@click.option("--timeout", "wait_timeout", default=3600.0, show_default=True, type=click.FloatRange(min=0),
              help="Seconds to wait before giving up.")
@click.option("--json", "as_json", is_flag=True, help="Print the final submission JSON instead of tables.")
@pass_context
@handled
def wait_command(ctx: Context, submission_id: int, wait_timeout: float, as_json: bool) -> None:
    """Wait for a submission to finish, then print its results (exit 3 if it failed)."""
    with ctx.api() as api:
        view = _wait(api, submission_id, wait_timeout)
    _finish(api, view, as_json)


def main() -> None:
    try:
        cli(prog_name="posetrack-submit")
    except Exception:  # noqa: BLE001 - a bug here: say so, keep the traceback, exit 1
        traceback.print_exc()
        echo_err("internal error in posetrack-submit (a bug: please report it with the traceback above)")
        sys.exit(EXIT_INTERNAL)


if __name__ == "__main__":
    main()
