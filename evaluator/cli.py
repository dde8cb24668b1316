"""``posetrack-eval``: the offline evaluator.

Exit codes: 0 success, 1 internal error, 2 invalid input (after printing every problem),
3 reference-score drift (``check``).
"""

from __future__ import annotations

import click

from . import __version__
from .lazycli import LazyGroup

COMMANDS = {
    "evaluate": "evaluator.commands.evaluate:evaluate_command",
    "validate": "evaluator.commands.validate:validate_command",
    "convert": "evaluator.commands.convert:convert_command",
    "check": "evaluator.commands.check:check_command",
    "coco": "evaluator.commands.coco:coco_command",
    "plot": "evaluator.commands.plot:plot_command",
    "pose3d": "evaluator.commands.pose3d:pose3d_command",
    "hand3d": "evaluator.commands.hand3d:hand3d_command",
}


@click.group(cls=LazyGroup, lazy_commands=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="posetrack-eval")
def cli() -> None:
    """Evaluate multi-person pose estimation and tracking (PoseTrack 2017/2018, COCO, 3D)."""


def main() -> None:
    cli(prog_name="posetrack-eval")


if __name__ == "__main__":
    main()
