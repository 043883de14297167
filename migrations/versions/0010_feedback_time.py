"""submission.feedback_continued_at, submission.feedback_seconds: time spent on the replay.

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-16 10:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import app.db

revision: str = "0010"
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Nullable columns: every earlier submission had no replay, so null is its true value.
    # SQLite adds them in place; nothing needs the table rebuilt.
    with op.batch_alter_table("submission", schema=None, recreate="never") as batch_op:
        batch_op.add_column(
            sa.Column("feedback_continued_at", app.db.UTCDateTime(timezone=True), nullable=True)
        )
        batch_op.add_column(sa.Column("feedback_seconds", sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("submission", schema=None, recreate="never") as batch_op:
        batch_op.drop_column("feedback_seconds")
        batch_op.drop_column("feedback_continued_at")
