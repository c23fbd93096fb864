"""Any gymnasium env in a condition: the env column takes a gymnasium id ("module:EnvId", up to
200 characters), and the condition keeps the file's env_kwargs and env_study tables.

Revision ID: 0017
Revises: 0016
Create Date: 2026-12-17 13:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0017"
down_revision = "0016"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("condition", schema=None) as batch_op:
        batch_op.alter_column(
            "env", existing_type=sa.String(40), type_=sa.String(200), existing_nullable=False
        )
        batch_op.add_column(sa.Column("env_kwargs", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("env_study", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("condition", schema=None) as batch_op:
        batch_op.drop_column("env_study")
        batch_op.drop_column("env_kwargs")
        batch_op.alter_column(
            "env", existing_type=sa.String(200), type_=sa.String(40), existing_nullable=False
        )
