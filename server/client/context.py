"""What the ``posetrack-submit`` commands share: the option values, the server and token in use,
turning a :class:`ClientError` into its message and exit code, and printing a submission's results."""

from __future__ import annotations

import functools
import json
import sys

import click

from . import config
from .api import EXIT_INTERNAL, EXIT_REFUSED, EXIT_SERVER, Api, ClientError
from .output import echo_err, problem_line, results_text

TASKS = ("pose-estimation", "pose-tracking", "body-3d", "hand-3d")
SPLITS = ("val", "test")
FINAL = ("finished", "failed", "cancelled")


def report(error: ClientError) -> None:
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
            report(error)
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



def print_results(view: dict, as_json: bool) -> None:
    if view.get("results") is None:
        raise_for_status(view)
        raise ClientError(EXIT_SERVER, f"submission {view['id']} is {view['status']}; no results yet", [],
                          f"wait with `posetrack-submit wait {view['id']}`")
    if view["status"] != "finished":
        echo_err(f"note: submission {view['id']} is {view['status']} (being re-evaluated); these are its previous results")
    if as_json:
        click.echo(json.dumps(view["results"], indent=2))
    else:
        click.echo(results_text(view["task"], view["results"]))


def raise_for_status(view: dict) -> None:
    if view["status"] == "failed":
        raise ClientError(EXIT_SERVER, f"submission {view['id']} failed on the server: {view.get('error')}", [],
                          "failed submissions do not count against the quota; submit again later, and tell the "
                          "hosts if it fails again")
    if view["status"] == "cancelled":
        raise ClientError(EXIT_REFUSED, f"submission {view['id']} was cancelled", [], "")
