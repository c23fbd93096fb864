"""A study's own consent text and forms, participant cap, completion code or redirect, and
how its runs are evaluated.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-13 14:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(sa.Column("participant_cap", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("consent", sa.JSON(), nullable=True))
        batch_op.add_column(
            sa.Column("questionnaires", sa.JSON(), nullable=False, server_default="{}")
        )
        batch_op.add_column(sa.Column("completion_code", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("redirect_url", sa.Text(), nullable=True))
        batch_op.add_column(
            sa.Column("evaluation_episodes", sa.Integer(), nullable=False, server_default="100")
        )
        batch_op.add_column(
            sa.Column("evaluation_model", sa.String(length=16), nullable=False, server_default="q")
        )


def downgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        for column in (
            "evaluation_model",
            "evaluation_episodes",
            "redirect_url",
            "completion_code",
            "questionnaires",
            "consent",
            "participant_cap",
        ):
            batch_op.drop_column(column)
