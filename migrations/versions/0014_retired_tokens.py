"""retired_token: the tokens a return link in another browser replaced.

Revision ID: 0014
Revises: 0013
Create Date: 2026-12-21 20:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import app.db

revision: str = "0014"
down_revision: str | None = "0013"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # The tokens replaced before this revision are gone: their browsers stay as they were
    # (a new consent page), which is all this table changes.
    op.create_table(
        "retired_token",
        sa.Column("token_hash", sa.String(length=64), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("retired_at", app.db.UTCDateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participant.id"],
            name=op.f("fk_retired_token_participant_id_participant"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("token_hash", name=op.f("pk_retired_token")),
    )
    with op.batch_alter_table("retired_token", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_retired_token_participant_id"), ["participant_id"], unique=False
        )


def downgrade() -> None:
    with op.batch_alter_table("retired_token", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_retired_token_participant_id"))
    op.drop_table("retired_token")
