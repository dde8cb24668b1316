"""``posetrack-baselines``: synthetic benchmark, reference baselines and reference scores."""

from __future__ import annotations

import click

from evaluator.lazycli import LazyGroup

COMMANDS = {
    "synth": "baselines.commands.synth:synth_command",
    "synth3d": "baselines.commands.synth3d:synth3d_command",
    "run": "baselines.commands.run:run_command",
    "reference": "baselines.commands.reference:reference_command",
    "hand25d": "baselines.commands.hand25d:hand25d_command",
    "lift3d": "baselines.commands.lift3d:lift3d_command",
}


@click.group(cls=LazyGroup, lazy_commands=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
def cli() -> None:
    """Generate the synthetic benchmark and run the reference baselines."""


def main() -> None:
    cli(prog_name="posetrack-baselines")


if __name__ == "__main__":
    main()
