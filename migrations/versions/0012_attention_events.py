"""Attention and engagement: the training page's hidden, blur, fullscreen and idle events, each
episode's hidden and idle seconds and count of them, and the study's request for fullscreen.

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-18 11:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0012"
down_revision = "0011"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "attention_event",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("episode_id", sa.Integer(), nullable=True),
        sa.Column("kind", sa.String(length=24), nullable=False),
        sa.Column("t_browser", sa.Double(), nullable=False),
        sa.Column("t_server", sa.Double(), nullable=False),
        sa.Column("t_received", sa.Double(), nullable=False),
        sa.Column("clock_offset", sa.Double(), nullable=True),
        sa.ForeignKeyConstraint(["participant_id"], ["participant.id"], ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["episode_id"], ["episode.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("attention_event", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_attention_event_participant_id"), ["participant_id"], unique=False
        )
    with op.batch_alter_table("episode", schema=None) as batch_op:
        batch_op.add_column(sa.Column("hidden_s", sa.Double(), nullable=False, server_default="0"))
        batch_op.add_column(sa.Column("idle_s", sa.Double(), nullable=False, server_default="0"))
        batch_op.add_column(
            sa.Column("attention_events", sa.Integer(), nullable=False, server_default="0")
        )
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("fullscreen", sa.Boolean(), nullable=False, server_default=sa.false())
        )


def downgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("fullscreen")
    with op.batch_alter_table("episode", schema=None) as batch_op:
        batch_op.drop_column("attention_events")
        batch_op.drop_column("idle_s")
        batch_op.drop_column("hidden_s")
    with op.batch_alter_table("attention_event", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_attention_event_participant_id"))
    op.drop_table("attention_event")
