"""Recruiting platforms: the link's parameters kept with the participant, screen-out.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-18 10:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0011"
down_revision = "0010"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.add_column(sa.Column("platform", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("screened_out", sa.String(length=32), nullable=True))
        batch_op.add_column(sa.Column("screened_out_at", sa.DateTime(timezone=True), nullable=True))
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("url_parameters", sa.JSON(), nullable=False, server_default="[]")
        )
        batch_op.add_column(sa.Column("screen_out_code", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("screen_out_url", sa.Text(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("screen_out_url")
        batch_op.drop_column("screen_out_code")
        batch_op.drop_column("url_parameters")
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.drop_column("screened_out_at")
        batch_op.drop_column("screened_out")
        batch_op.drop_column("platform")
