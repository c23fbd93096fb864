"""Study titles and descriptions for participants, per language: the title their pages show in
place of the researcher's name, and the description under it on the study link's first page.

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-18 12:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0013"
down_revision = "0012"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(sa.Column("title", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("description_texts", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("description_texts")
        batch_op.drop_column("title")
