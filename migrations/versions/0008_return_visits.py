"""return_visit, submission.session: studies over several visits.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-16 05:30:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import app.db

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Every submission made so far was made in a study of one sitting: session 1.
    with op.batch_alter_table("submission", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("session", sa.Integer(), server_default="1", nullable=False)
        )
    op.create_table(
        "return_visit",
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("session", sa.Integer(), autoincrement=False, nullable=False),
        sa.Column("return_key", sa.String(length=64), nullable=False),
        sa.Column("opens_at", app.db.UTCDateTime(timezone=True), nullable=False),
        sa.Column("closes_at", app.db.UTCDateTime(timezone=True), nullable=False),
        sa.Column("returned_at", app.db.UTCDateTime(timezone=True), nullable=True),
        sa.Column("late", sa.Boolean(), nullable=True),
        sa.Column("closed_at", app.db.UTCDateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participant.id"],
            name=op.f("fk_return_visit_participant_id_participant"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("participant_id", "session", name=op.f("pk_return_visit")),
        sa.UniqueConstraint("return_key", name=op.f("uq_return_visit_return_key")),
    )


def downgrade() -> None:
    op.drop_table("return_visit")
    with op.batch_alter_table("submission", schema=None) as batch_op:
        batch_op.drop_column("session")
