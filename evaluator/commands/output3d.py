"""What the ``pose3d`` and ``hand3d`` commands share: their arguments, running the evaluation with
the exit codes of ``common`` (problems printed), the JSON file and the per-joint tables."""

from __future__ import annotations

import sys
import traceback
from collections.abc import Callable
from pathlib import Path

import click
import orjson

from ..errors import InvalidInput
from .common import EXIT_INTERNAL, EXIT_INVALID


def gt_pred_command(name: str):
    """``@click.command(name)`` with the arguments and options both 3D commands take: GT, PRED,
    ``--output-json`` and ``--per-sequence/--no-per-sequence``."""

    def decorate(func):
        for option in (
            click.option("--per-sequence/--no-per-sequence", default=True, show_default=True,
                         help="Per-sequence breakdown."),
            click.option("--output-json", type=click.Path(dir_okay=False, path_type=Path),
                         help="Write the results as JSON."),
            click.argument("pred", type=click.Path(exists=True, path_type=Path)),
            click.argument("gt", type=click.Path(exists=True, path_type=Path)),
        ):
            func = option(func)
        return click.command(name)(func)

    return decorate


def run_evaluation(compute: Callable[[], dict], output_json: Path | None, render: Callable[[dict], str]) -> None:
    """Run ``compute``; print the table, write JSON; exit 2 on invalid input, 1 on internal errors."""
    try:
        result = compute()
    except InvalidInput as exc:
        for problem in exc.report.problems:
            click.echo(str(problem), err=True)
        click.echo(f"{len(exc.report.errors)} error(s): input is invalid", err=True)
        sys.exit(EXIT_INVALID)
    except Exception as exc:  # noqa: BLE001 - the exit code contract: anything else is internal
        traceback.print_exc(file=sys.stderr)
        click.echo(f"internal error: {exc}", err=True)
        sys.exit(EXIT_INTERNAL)
    for warning in result.get("warnings", []):
        click.echo(warning, err=True)
    click.echo(render(result))
    if output_json is not None:
        output_json.write_bytes(orjson.dumps(result, option=orjson.OPT_INDENT_2 | orjson.OPT_SERIALIZE_NUMPY))


def table(rows: list[tuple[str, dict]], names: tuple[str, ...], digits: int = 2) -> str:
    """Rows of per-joint dictionaries as a fixed-width text table (joints as rows, metrics as columns)."""
    width = max(len(n) for n in (*names, "total")) + 2
    header = "".ljust(width) + "".join(label.rjust(max(12, len(label) + 2)) for label, _ in rows)
    lines = [header]
    for joint in (*names, "total"):
        cells = []
        for label, values in rows:
            v = values.get(joint)
            text = "nan" if v is None or v != v else f"{v:.{digits}f}"
            cells.append(text.rjust(max(12, len(label) + 2)))
        lines.append(joint.ljust(width) + "".join(cells))
    return "\n".join(lines)
