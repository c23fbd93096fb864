"""Participant tokens are stored as their SHA-256, like the dashboard's session cookies.

The column keeps its name (``participant.token``, 64 characters, unique); every token stored
before, 43 characters of ``secrets.token_urlsafe(32)``, is replaced by the hex digest of its
text, which is what the server now looks a browser's token up by. A hash is never 43
characters long, so a database upgraded halfway is converted the rest of the way.

There is no way back: a downgrade leaves the hashes, which the older server cannot match with
any browser's token (its participants would have to join again).

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-17 10:30:00.000000
"""

from __future__ import annotations

import hashlib

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None

HASH_LENGTH = 64


def upgrade() -> None:
    connection = op.get_bind()
    participant = sa.table("participant", sa.column("id", sa.Integer), sa.column("token"))
    plain = connection.execute(
        sa.select(participant.c.id, participant.c.token).where(
            sa.func.length(participant.c.token) != HASH_LENGTH
        )
    ).all()
    for row_id, token in plain:
        connection.execute(
            participant.update()
            .where(participant.c.id == row_id)
            .values(token=hashlib.sha256(token.encode()).hexdigest())
        )


def downgrade() -> None:
    pass  # a hash cannot be turned back into its token (see above)
