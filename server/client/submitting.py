"""``posetrack-submit validate``, ``submit`` and ``wait``: packing, the offline checks, the upload
with its progress bar, and waiting with a live status line."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import click

from .api import EXIT_INVALID, EXIT_REFUSED, EXIT_SERVER, Api, ClientError
from .context import FINAL, SPLITS, TASKS, Context, handled, pass_context, print_results, raise_for_status
from .output import LiveLine, echo_err

# How often ``wait`` asks for a submission's status: at once, then after POLL_FIRST seconds, each
# wait POLL_GROWTH times longer, at most POLL_MAX (bench/load.py's uploaders poll the same way).
POLL_FIRST, POLL_GROWTH, POLL_MAX = 0.25, 1.5, 5.0


def next_poll(delay: float) -> float:
    return min(delay * POLL_GROWTH, POLL_MAX)


# --- validate ---------------------------------------------------------------------------------

@click.command()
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
                                      "validate against the val GT (--split val); the test upload is checked "
                                      "by the server, and an invalid one uses no quota")
                if info["gt"] is None:
                    raise ClientError(EXIT_REFUSED, f"{challenge}/{task}/{split} has no GT loaded yet", [], "")
                try:
                    gt_dir = offline.cached_gt(api, challenge, task, split, info)
                except offline.ServiceError as exc:  # a GT download that does not match its stated hash
                    raise ClientError(EXIT_SERVER, exc.detail, exc.error_dicts(), "retry in a minute") from exc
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

@click.command()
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
    live, started, delay, trouble_since = LiveLine(), time.monotonic(), POLL_FIRST, None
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
                live.show(f"submission {submission_id}: server unreachable or failing (HTTP {error.status_code or '-'}), "
                          f"retrying ({elapsed:.0f} s)", "trouble")
                time.sleep(delay)
                delay = next_poll(delay)
                continue
            live.show(f"submission {submission_id}: {view['status']} ({elapsed:.1f} s)", view["status"])
            if view["status"] in FINAL:
                return view
            if elapsed > timeout:
                raise ClientError(EXIT_SERVER, f"submission {submission_id} is still {view['status']} after "
                                               f"{timeout:.0f} s", [],
                                  f"it keeps going on the server; check later with `posetrack-submit status {submission_id}`")
            time.sleep(delay)
            delay = next_poll(delay)
    finally:
        live.done()


def _finish(api: Api, view: dict, as_json: bool) -> None:
    if as_json:
        click.echo(json.dumps(view, indent=2))
    raise_for_status(view)
    if not as_json:
        print_results(view, False)
        if view.get("public"):
            click.echo(f"\nleaderboard: {api.url}/challenges/{view['challenge']}?task={view['task']}&split={view['split']}")
        click.echo(f"submission: {api.url}/submissions/{view['id']}")


@click.command("wait")
@click.argument("submission_id", type=int)
@click.option("--timeout", "wait_timeout", default=3600.0, show_default=True, type=click.FloatRange(min=0),
              help="Seconds to wait before giving up.")
@click.option("--patience", default=60.0, show_default=True, type=click.FloatRange(min=0),
              help="Seconds of network or server trouble to ride out before giving up.")
@click.option("--json", "as_json", is_flag=True, help="Print the final submission JSON instead of tables.")
@pass_context
@handled
def wait_command(ctx: Context, submission_id: int, wait_timeout: float, patience: float, as_json: bool) -> None:
    """Wait for a submission to finish, then print its results (exit 3 if it failed)."""
    with ctx.api() as api:
        view = _wait(api, submission_id, wait_timeout, network_patience=patience)
    _finish(api, view, as_json)
