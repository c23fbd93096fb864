"""A condition names the oracle that teaches its simulated participants: the env's own when
the env has one, else a policy (``oracle``), whose actions ``oracle_actions`` maps onto the
env's discretised ones.

Revision ID: 0019
Revises: 0018
Create Date: 2026-12-17 15:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0019"
down_revision = "0018"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("condition", schema=None) as batch_op:
        batch_op.add_column(sa.Column("oracle", sa.String(1000), nullable=True))
        batch_op.add_column(sa.Column("oracle_actions", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("condition", schema=None) as batch_op:
        batch_op.drop_column("oracle_actions")
        batch_op.drop_column("oracle")
