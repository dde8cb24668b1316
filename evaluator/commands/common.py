"""Shared CLI plumbing: exit codes, problem printing, progress bars."""

from __future__ import annotations

import functools
import sys
import traceback
from collections.abc import Callable, Iterator

import click

from ..errors import InvalidInput, Report

EXIT_OK, EXIT_INTERNAL, EXIT_INVALID, EXIT_DRIFT = 0, 1, 2, 3


def print_problems(report: Report, *, stream=None) -> None:
    stream = stream or sys.stderr
    for problem in report.problems:
        click.echo(str(problem), file=stream)
    if report.errors:
        click.echo(f"{len(report.errors)} error(s), {len(report.warnings)} warning(s)", file=stream)


def progress_factory(enabled: bool, desc: str) -> Callable[[Iterator], Iterator] | None:
    """A tqdm wrapper when enabled and stderr is a terminal (or forced by --progress)."""
    if not enabled:
        return None
    from tqdm import tqdm

    return lambda it: tqdm(it, desc=desc, unit="seq", file=sys.stderr, leave=False)


def guarded(func):
    """Map exceptions to the documented exit codes: 2 invalid input, 1 internal error."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except InvalidInput as exc:
            print_problems(exc.report)
            sys.exit(EXIT_INVALID)
        except (click.exceptions.Exit, click.ClickException, SystemExit, KeyboardInterrupt):
            raise
        except Exception:  # noqa: BLE001 - the CLI's last line of defence
            traceback.print_exc()
            click.echo("internal error (exit 1): please report it with the traceback above", err=True)
            sys.exit(EXIT_INTERNAL)

    return wrapper


def progress_option(func):
    return click.option(
        "--progress/--no-progress", default=None,
        help="Show progress bars (default: when stderr is a terminal).",
    )(func)


def format_option(func):
    """``--format``: the input format of every file read (default: detected per file)."""
    from ..formats import FORMATS

    return click.option(
        "--format", "input_format", type=click.Choice(list(FORMATS)), default="auto", show_default=True,
        help="Input format: auto (detected from each file's content: annolist -> posetrack17; images/annotations "
             "-> posetrack21 when a person has person_id or an image has_labeled_person, else posetrack18).",
    )(func)


def want_progress(flag: bool | None) -> bool:
    return sys.stderr.isatty() if flag is None else flag
