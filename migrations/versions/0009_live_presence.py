"""The heartbeats of the server processes on a database and the live sessions each one holds.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-17 10:45:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0009"
down_revision = "0008"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "live_process",
        sa.Column("id", sa.String(length=32), nullable=False),
        sa.Column("host", sa.String(length=255), nullable=False),
        sa.Column("pid", sa.Integer(), nullable=False),
        sa.Column("address", sa.String(length=255), nullable=False),
        sa.Column("started", sa.Double(), nullable=False),
        sa.Column("heartbeat", sa.Double(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("live_process", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_live_process_heartbeat"), ["heartbeat"], unique=False)
    op.create_table(
        "live_presence",
        sa.Column("process_id", sa.String(length=32), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("figures", sa.JSON(), nullable=False),
        sa.Column("updated", sa.Double(), nullable=False),
        sa.ForeignKeyConstraint(["process_id"], ["live_process.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("process_id", "participant_id"),
    )
    with op.batch_alter_table("live_presence", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_live_presence_participant_id"), ["participant_id"], unique=False
        )


def downgrade() -> None:
    with op.batch_alter_table("live_presence", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_live_presence_participant_id"))
    op.drop_table("live_presence")
    with op.batch_alter_table("live_process", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_live_process_heartbeat"))
    op.drop_table("live_process")
