"""Submissions remember the upload's Idempotency-Key (unique per team), so a retried upload
returns the existing submission instead of creating a second one.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-19 02:30:00
"""
import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("submissions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("idempotency_key", sa.String(length=200), nullable=True))
        batch_op.create_index("ix_submissions_team_idempotency_key", ["team_id", "idempotency_key"], unique=True)


def downgrade() -> None:
    with op.batch_alter_table("submissions", schema=None) as batch_op:
        batch_op.drop_index("ix_submissions_team_idempotency_key")
        batch_op.drop_column("idempotency_key")
