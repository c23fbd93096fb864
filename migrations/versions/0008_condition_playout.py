"""Each condition's playout buffer on the training page: adaptive or off, and its longest delay.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-15 12:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("condition", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("playout", sa.String(length=16), nullable=False, server_default="adaptive")
        )
        batch_op.add_column(sa.Column("playout_max_ms", sa.Integer(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("condition", schema=None) as batch_op:
        batch_op.drop_column("playout_max_ms")
        batch_op.drop_column("playout")
