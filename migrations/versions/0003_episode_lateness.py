"""Each episode's step lateness (p50, p99, max) and how often its pace slipped.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-13 12:50:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("episode", schema=None) as batch_op:
        batch_op.add_column(sa.Column("lateness_p50", sa.Double(), nullable=True))
        batch_op.add_column(sa.Column("lateness_p99", sa.Double(), nullable=True))
        batch_op.add_column(sa.Column("lateness_max", sa.Double(), nullable=True))
        batch_op.add_column(
            sa.Column("reanchors", sa.Integer(), nullable=False, server_default="0")
        )


def downgrade() -> None:
    with op.batch_alter_table("episode", schema=None) as batch_op:
        batch_op.drop_column("reanchors")
        batch_op.drop_column("lateness_max")
        batch_op.drop_column("lateness_p99")
        batch_op.drop_column("lateness_p50")
