"""admin_session_end: experimenter sessions signed out before their cookies expire.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15 22:15:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import app.db

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "admin_session_end",
        sa.Column("session_id_hash", sa.String(length=64), nullable=False),
        sa.Column("ended_at", app.db.UTCDateTime(timezone=True), nullable=False),
        sa.Column("expires_at", app.db.UTCDateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("session_id_hash", name=op.f("pk_admin_session_end")),
    )
    with op.batch_alter_table("admin_session_end", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_admin_session_end_expires_at"), ["expires_at"], unique=False
        )


def downgrade() -> None:
    with op.batch_alter_table("admin_session_end", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_admin_session_end_expires_at"))
    op.drop_table("admin_session_end")
