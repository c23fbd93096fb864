"""The episode paused while the training page is hidden (the study's ``pause_when_hidden``, each
episode's ``paused_s``), and the claims of the pre-session checks measured now, which hold one
check of a participant at a time across server processes.

Revision ID: 0016
Revises: 0015
Create Date: 2026-12-17 14:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0016"
down_revision = "0015"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("pause_when_hidden", sa.Boolean(), nullable=False, server_default=sa.false())
        )
    with op.batch_alter_table("episode", schema=None) as batch_op:
        batch_op.add_column(sa.Column("paused_s", sa.Double(), nullable=False, server_default="0"))
    op.create_table(
        "check_claim",
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("holder", sa.String(length=32), nullable=False),
        sa.Column("expires", sa.Double(), nullable=False),
        sa.ForeignKeyConstraint(["participant_id"], ["participant.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("participant_id"),
    )


def downgrade() -> None:
    op.drop_table("check_claim")
    with op.batch_alter_table("episode", schema=None) as batch_op:
        batch_op.drop_column("paused_s")
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("pause_when_hidden")
