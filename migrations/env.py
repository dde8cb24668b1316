"""Alembic environment. The database URL comes from ``config.attributes["database_url"]`` (set by
``server.migrate``) or, for plain ``alembic`` use, from ``POSETRACK_DATABASE_URL``."""

from __future__ import annotations

import os

from alembic import context
from sqlalchemy import create_engine, pool

from server.models import Base

config = context.config
url = config.attributes.get("database_url") or os.environ["POSETRACK_DATABASE_URL"]


def run_offline() -> None:
    context.configure(url=url, target_metadata=Base.metadata, literal_binds=True, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    engine = create_engine(url, poolclass=pool.NullPool)
    with engine.connect() as connection:
        # Batch mode lets the same migration ALTER tables on SQLite (copy-and-move).
        context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
        with context.begin_transaction():
            context.run_migrations()
    engine.dispose()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
