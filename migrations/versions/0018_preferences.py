"""Preference queries: each query, its two clips and its answer; longer interaction names.

Revision ID: 0018
Revises: 0017
Create Date: 2026-12-17 15:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0018"
down_revision = "0017"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("condition", schema=None) as batch_op:
        batch_op.alter_column(
            "interaction", existing_type=sa.String(length=16), type_=sa.String(length=40)
        )
    op.create_table(
        "preference_query",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("episode_id", sa.Integer(), nullable=True),
        sa.Column("query", sa.Integer(), nullable=False),
        sa.Column("left_episode", sa.Integer(), nullable=False),
        sa.Column("left_first", sa.Integer(), nullable=False),
        sa.Column("left_last", sa.Integer(), nullable=False),
        sa.Column("right_episode", sa.Integer(), nullable=False),
        sa.Column("right_first", sa.Integer(), nullable=False),
        sa.Column("right_last", sa.Integer(), nullable=False),
        sa.Column("left_frames", sa.JSON(), nullable=False),
        sa.Column("right_frames", sa.JSON(), nullable=False),
        sa.Column("t_asked", sa.Double(), nullable=False),
        sa.Column("answer", sa.String(length=16), nullable=True),
        sa.Column("client_id", sa.String(length=64), nullable=True),
        sa.Column("answer_episode_id", sa.Integer(), nullable=True),
        sa.Column("t_browser", sa.Double(), nullable=True),
        sa.Column("t_server", sa.Double(), nullable=True),
        sa.Column("t_received", sa.Double(), nullable=True),
        sa.Column("clock_offset", sa.Double(), nullable=True),
        sa.Column("response_s", sa.Double(), nullable=True),
        sa.ForeignKeyConstraint(["run_id"], ["training_run.id"], ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["episode_id"], ["episode.id"], ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["answer_episode_id"], ["episode.id"], ondelete="SET NULL"),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("run_id", "query"),
    )


def downgrade() -> None:
    op.drop_table("preference_query")
    with op.batch_alter_table("condition", schema=None) as batch_op:
        batch_op.alter_column(
            "interaction", existing_type=sa.String(length=40), type_=sa.String(length=16)
        )
