"""The ``posetrack-baselines`` subcommands."""

from __future__ import annotations

import functools
import sys

import click

from evaluator.errors import InvalidInput


def bad_input_exits_2(func):
    """Exit 2 on bad input: every problem of an InvalidInput printed, or the message of a
    ValueError / FileNotFoundError (a missing or wrong benchmark folder)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except InvalidInput as exc:
            for problem in exc.report.errors:
                click.echo(str(problem), err=True)
            sys.exit(2)
        except (ValueError, FileNotFoundError) as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)

    return wrapper
