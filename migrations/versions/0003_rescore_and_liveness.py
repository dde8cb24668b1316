"""Automatic rescoring (evaluations.is_rescore, status "pending", rescore_control) and claim
liveness (heartbeat_at, chunks_total, chunks_done, broker_run_id).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-19 02:30:00
"""
import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("evaluations", schema=None) as batch_op:
        batch_op.add_column(sa.Column("heartbeat_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("chunks_total", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("chunks_done", sa.Integer(), server_default="0", nullable=False))
        batch_op.add_column(sa.Column("broker_run_id", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("is_rescore", sa.Boolean(), server_default=sa.false(), nullable=False))
    op.create_table(
        "rescore_control",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("paused", sa.Boolean(), nullable=False),
        sa.Column("changed_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("changed_by", sa.String(length=100), nullable=True),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_rescore_control")),
    )
    # The one control row exists from the start, so concurrent first users never race to insert it.
    control = sa.table("rescore_control", sa.column("id", sa.Integer()), sa.column("paused", sa.Boolean()))
    op.bulk_insert(control, [{"id": 1, "paused": False}])


def downgrade() -> None:
    op.drop_table("rescore_control")
    with op.batch_alter_table("evaluations", schema=None) as batch_op:
        batch_op.drop_column("is_rescore")
        batch_op.drop_column("broker_run_id")
        batch_op.drop_column("chunks_done")
        batch_op.drop_column("chunks_total")
        batch_op.drop_column("heartbeat_at")
