"""Pilot participants (simulated, left out of the results by default) and the study's pilot speed.

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-18 09:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0010"
down_revision = "0009"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("pilot", sa.Boolean(), nullable=False, server_default=sa.false())
        )
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("pilot_speed", sa.Double(), nullable=False, server_default="1.0")
        )


def downgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("pilot_speed")
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.drop_column("pilot")
