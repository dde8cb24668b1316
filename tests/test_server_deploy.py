"""docker-compose.yml (not runnable here: no Docker engine) stays consistent with the CLI: the
four services exist, API and worker share the data volume and environment, and their commands
parse as ``posetrack-server`` commands."""

from __future__ import annotations

import shlex

import click
import pytest
import yaml
from conftest import REPO_ROOT

from server.cli import cli


@pytest.fixture(scope="module")
def compose():
    return yaml.safe_load((REPO_ROOT / "docker-compose.yml").read_text())


def posetrack_commands(command) -> list[list[str]]:
    text = command[-1] if command[:2] == ["sh", "-c"] else shlex.join(command)
    return [shlex.split(part)[1:] for part in text.split("&&") if shlex.split(part)[0] == "posetrack-server"]


def test_compose_has_api_worker_postgres_and_redis(compose):
    assert set(compose["services"]) == {"api", "worker", "postgres", "redis"}


def test_api_and_worker_share_environment_and_data_volume(compose):
    api, worker = compose["services"]["api"], compose["services"]["worker"]
    assert api["environment"] == worker["environment"]
    assert api["environment"]["POSETRACK_DATA_DIR"] == "/data"
    assert "posetrack-data:/data" in api["volumes"] and "posetrack-data:/data" in worker["volumes"]


@pytest.mark.parametrize("service,expected", [("api", ["migrate", "serve"]), ("worker", ["worker"])])
def test_service_commands_parse_as_posetrack_server_commands(compose, service, expected):
    commands = posetrack_commands(compose["services"][service]["command"])
    assert [args[0] for args in commands] == expected
    for args in commands:
        with click.Context(cli) as ctx:
            sub = cli.get_command(ctx, args[0])
            sub.make_context(args[0], args[1:], parent=ctx)  # raises on an unknown option


def test_the_api_runs_the_measured_production_shape(compose):
    """docs/reliability.md ("Load") measured 2 serving processes with 1 intake process each:
    the compose file runs that, and its environment is valid settings for it."""
    from server.settings import Settings

    serve = next(args for args in posetrack_commands(compose["services"]["api"]["command"]) if args[0] == "serve")
    with click.Context(cli) as ctx:
        params = cli.get_command(ctx, "serve").make_context("serve", serve[1:], parent=ctx).params
    assert params["processes"] == 2 and not params["embedded"]
    environment = compose["services"]["api"]["environment"]
    settings = Settings(**{k.removeprefix("POSETRACK_").lower(): v for k, v in environment.items()})
    assert settings.resolved_intake_processes == 1 and settings.intake_nice == 10
    assert settings.resolved_board_cache_url == environment["POSETRACK_BROKER_URL"]
    assert settings.leaderboard_cache_seconds <= settings.leaderboard_stale_seconds


def test_serve_refuses_several_processes_with_the_embedded_worker(tmp_path):
    from click.testing import CliRunner

    result = CliRunner().invoke(cli, ["serve", "--embedded", "--data-dir", str(tmp_path), "--processes", "2"])
    assert result.exit_code == 2 and "--processes > 1 needs the Celery deployment" in result.output
