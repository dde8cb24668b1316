"""Migrations are the only schema path: upgrade from empty, downgrade/upgrade round trip, and the
migrated schema equals the models, on SQLite and on PostgreSQL."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from server_helpers import fresh_postgres_database
from sqlalchemy import create_engine, inspect

from server import migrate
from server.models import Base

TABLES = {"teams", "users", "api_tokens", "challenges", "tasks", "splits", "gt_versions", "submissions",
          "evaluations", "results", "quota_overrides", "outbox", "audit_log", "rescore_control",
          "alembic_version"}


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path):
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'm.sqlite3'}"
    else:
        with fresh_postgres_database() as url:
            yield url


def schema_diff(url: str) -> list:
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            return compare_metadata(MigrationContext.configure(connection), Base.metadata)
    finally:
        engine.dispose()


def tables(url: str) -> set[str]:
    engine = create_engine(url)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_upgrade_from_empty_creates_the_model_schema(database_url):
    migrate.upgrade(database_url)
    assert tables(database_url) == TABLES
    assert schema_diff(database_url) == []


def test_downgrade_to_base_removes_every_table(database_url):
    migrate.upgrade(database_url)
    migrate.downgrade(database_url, "base")
    assert tables(database_url) <= {"alembic_version"}


def test_downgrade_upgrade_round_trip_restores_the_schema(database_url):
    migrate.upgrade(database_url)
    migrate.downgrade(database_url, "0001")
    migrate.upgrade(database_url)
    engine = create_engine(database_url)
    try:
        assert migrate.current_revision(engine) == migrate.head_revision() == "0004"
        assert {ix["name"] for ix in inspect(engine).get_indexes("evaluations")} >= {"ix_evaluations_status_lease"}
    finally:
        engine.dispose()
    assert schema_diff(database_url) == []
