"""The pre-session check: the study's limits and each participant's figures and outcome.

Revision ID: 0015
Revises: 0014
Create Date: 2026-12-18 11:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0015"
down_revision = "0014"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(sa.Column("pre_check", sa.JSON(), nullable=True))
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.add_column(sa.Column("pre_check", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.drop_column("pre_check")
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("pre_check")
